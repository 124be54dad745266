"""Chaotic masking on a synchronised pair: a text sent on the master's signal, read back from
the synchronisation error. A demonstration of synchronisation, not of cryptographic security.

Run: ``python examples/masking.py [--out DIR] [--text "..."] [--seeds 3]``.

The scheme (Cuomo & Oppenheim's chaotic masking, with the paper's controller as receiver):

* **Transmitter**: Example 1's Duffing-Holmes master ``y(t)``. The message's bits, Manchester
  coded (a ``1`` is ``+A`` then ``-A`` over one bit time ``T_b``, a ``0`` the reverse: no DC
  for the controller to follow), are added to its first state: the channel carries
  ``s = (y_1 + m, y_2)``, plus white Gaussian channel noise of standard deviation ``sigma``
  on each component.
* **Receiver**: Example 1's slave under :func:`fracsync.load_controller`'s controller, which
  sees only the received ``s`` (and its own state ``x``): it synchronises ``x`` to ``s``,
  estimating ``D^q s`` online. The message enters the error dynamics through ``D^q m``, which
  the receiver does not know (a chain's ``D^q s_1`` is taken to be ``s_2``); bits much faster
  than the loop's bandwidth (``K = [900, 30]``: about 30 rad/s; here 20 ms bits, 10 ms chips)
  are not followed, so the synchronisation error is the message, ``m_hat = s_1 - x_1``.
* **Decision**: per bit, the mean of ``m_hat`` over the first chip minus that over the second:
  positive is a ``1``.

The message starts after the pair has synchronised (``--settle``, 2 s). The run prints the bit
error rate (BER) against the channel noise and writes ``masking.png`` (the BER curve, the
transmitted signal and the recovered message) into ``--out``.

Why this is not security: the message rides on a known chaotic carrier that is slow beside
the bit rate, so an eavesdropper who merely high-passes the transmitted ``s_1`` (minus its
moving average over five bits) and takes the same chip-mean difference, with no receiver and
no model, reads the message too; the script prints that eavesdropper's BER beside the
receiver's. Chaotic masking of this kind is known to be
breakable (e.g. Short 1994; Perez & Cerdeira 1995); use real cryptography to keep a secret.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

DT = 1e-3


def text_bits(text: str) -> np.ndarray:
    """The UTF-8 bytes of ``text`` as bits, most significant first."""
    return np.unpackbits(np.frombuffer(text.encode("utf-8"), dtype=np.uint8))


def bits_text(bits: np.ndarray) -> str:
    """The text of ``bits`` (undecodable bytes shown as U+FFFD)."""
    return np.packbits(np.asarray(bits, dtype=np.uint8)).tobytes().decode("utf-8", "replace")


def manchester(bits: np.ndarray, amplitude: float, per_bit: int, start: int, n: int) -> np.ndarray:
    """The message signal, ``n`` samples: bit ``i`` on samples ``start + i * per_bit ...``."""
    m = np.zeros(n)
    half = per_bit // 2
    for i, b in enumerate(bits):
        s = start + i * per_bit
        sign = 1.0 if b else -1.0
        m[s : s + half] = sign * amplitude
        m[s + half : s + per_bit] = -sign * amplitude
    return m


def decide(signal: np.ndarray, n_bits: int, per_bit: int, start: int) -> np.ndarray:
    """Manchester decisions: the first chip's mean minus the second's, positive is a 1."""
    half = per_bit // 2
    idx = start + np.arange(n_bits) * per_bit
    first = np.array([signal[s : s + half].mean() for s in idx])
    second = np.array([signal[s + half : s + per_bit].mean() for s in idx])
    return (first - second > 0).astype(np.uint8)


def highpass(signal: np.ndarray, width: int) -> np.ndarray:
    """``signal`` minus its centred moving average over ``width`` samples (odd, edges padded):
    what an eavesdropper needs to strip a slow carrier, no model of it."""
    w = width | 1
    padded = np.pad(signal, w // 2, mode="edge")
    return signal - np.convolve(padded, np.ones(w) / w, mode="valid")


@dataclass(frozen=True)
class Link:
    """One transmission: what was sent, received and decided."""

    t: np.ndarray
    s: np.ndarray  # the transmitted (received) signal, (n, 2)
    message: np.ndarray  # m, (n,)
    recovered: np.ndarray  # m_hat = s_1 - x_1, (n,)
    bits: np.ndarray
    decided: np.ndarray
    eavesdropped: np.ndarray  # the same decision on s_1 alone, high-passed

    @property
    def errors(self) -> int:
        return int(np.count_nonzero(self.decided != self.bits))

    @property
    def eavesdropper_errors(self) -> int:
        return int(np.count_nonzero(self.eavesdropped != self.bits))


class _Receiver:
    """The slave's controller seeing the channel's signal instead of the master's state."""

    def __init__(self, ctrl: Any, channel: np.ndarray) -> None:
        self.ctrl, self.channel = ctrl, channel
        self.s = np.zeros(channel.shape[1])

    def reset(self) -> None:
        self.ctrl.reset()

    def __call__(self, t: float, x: Any, y: Any, dqy: Any) -> tuple[Any, dict[str, Any]]:
        np.add(y, self.channel[round(t / DT)], out=self.s)  # what arrives: y + m + noise
        return self.ctrl.step(t, x, self.s), {"s": self.s}


def transmit(
    bits: np.ndarray,
    *,
    amplitude: float = 0.05,
    bit_time: float = 0.02,
    sigma: float = 0.0,
    seed: int = 0,
    settle: float = 2.0,
    ctrl: Any = None,
) -> Link:
    """Send ``bits`` over the masked channel with noise ``sigma`` and receive them."""
    import fracsync
    from fracsync.experiments.closedloop import build_closed_loop, resolve_config
    from fracsync.sim import simulate

    per_bit = round(bit_time / DT)
    start = round(settle / DT)
    n = start + len(bits) * per_bit + 1
    config = {"experiment": "example1", "run": {"t_final": (n - 1) * DT, "dt": DT}}
    cl = build_closed_loop(resolve_config(config))
    ctrl = fracsync.load_controller(config) if ctrl is None else ctrl
    m = manchester(bits, amplitude, per_bit, start, n)
    channel = sigma * np.random.default_rng(seed).standard_normal((n, 2))
    channel[:, 0] += m
    res = simulate(
        cl.plant, _Receiver(ctrl, channel), master=cl.master, t_final=(n - 1) * DT, dt=DT,
        memory="fast",
    )  # fmt: skip
    s = res.parts["s"]
    recovered = s[:, 0] - res.x[:, 0]
    return Link(
        t=res.t,
        s=s,
        message=m,
        recovered=recovered,
        bits=bits,
        decided=decide(recovered, len(bits), per_bit, start),
        eavesdropped=decide(highpass(s[:, 0], 5 * per_bit), len(bits), per_bit, start),
    )


def ber_curve(
    bits: np.ndarray, sigmas: list[float], seeds: int, **kw: Any
) -> list[tuple[float, int, int, int]]:
    """``(sigma, bits sent, receiver's errors, eavesdropper's errors)`` per noise level."""
    import fracsync

    ctrl = fracsync.load_controller("example1")  # one controller, reset by every run
    rows = []
    for sigma in sigmas:
        sent = err = eve = 0
        for seed in range(seeds if sigma > 0 else 1):
            link = transmit(bits, sigma=sigma, seed=seed, ctrl=ctrl, **kw)
            sent, err, eve = sent + len(bits), err + link.errors, eve + link.eavesdropper_errors
        rows.append((sigma, sent, err, eve))
    return rows


def figure(link: Link, rows: list[tuple[float, int, int, int]], path: Path) -> Path:
    """The BER curve, the transmitted signal and the recovered message."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(7.5, 8.5), constrained_layout=True)
    ax = axes[0]
    sig = np.array([r[0] for r in rows])
    floor = 0.5 / max(r[1] for r in rows)  # zero errors drawn at half a bit's share
    ber = np.array([max(r[2] / r[1], floor) for r in rows])
    eve = np.array([max(r[3] / r[1], floor) for r in rows])
    x = np.where(sig > 0, sig, sig[sig > 0].min() / 3 if np.any(sig > 0) else 1e-3)
    ax.semilogy(x, ber, "o-", label="receiver (synchronisation error)")
    ax.semilogy(x, eve, "s--", label="eavesdropper (s1 alone, high-passed)")
    ax.axhline(floor, color="0.7", lw=0.8)
    ax.text(x[0], floor * 1.15, "no error (drawn at half a bit's share)", fontsize=7, color="0.4")
    ax.set_xscale("log")
    ax.set_xlabel("channel noise sigma (leftmost point: no noise)")
    ax.set_ylabel("bit error rate")
    ax.legend(fontsize=8)
    ax.set_title("Chaotic masking on Example 1's pair: BER against channel noise")
    show = (link.t >= link.t[np.flatnonzero(link.message)[0]] - 0.05) & (
        link.t <= link.t[np.flatnonzero(link.message)[0]] + 0.4
    )
    axes[1].plot(link.t[show], link.s[show, 0], label="transmitted s1 = y1 + m")
    axes[1].set_ylabel("s1")
    axes[1].legend(fontsize=8)
    axes[2].plot(link.t[show], link.message[show], label="message m", lw=2, color="0.6")
    axes[2].plot(link.t[show], link.recovered[show], label="recovered s1 - x1", lw=0.9)
    axes[2].set_xlabel("t [s]")
    axes[2].legend(fontsize=8)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--text", default="synchronisation is not secrecy")
    ap.add_argument("--amplitude", type=float, default=0.05, help="A, the chips' height")
    ap.add_argument("--bit-time", type=float, default=0.02, help="T_b in seconds")
    ap.add_argument("--seeds", type=int, default=3, help="noise draws per noisy level")
    ap.add_argument("--sigmas", default="0,0.01,0.03,0.05,0.1,0.2,0.3", help="channel noise levels")
    ap.add_argument("--out", default=".", help="folder of masking.png (default: here)")
    args = ap.parse_args(argv)
    sigmas = [float(v) for v in args.sigmas.split(",")]
    if any(not (math.isfinite(s) and s >= 0) for s in sigmas):
        ap.error("--sigmas must be numbers >= 0")
    bits = text_bits(args.text)
    kw = {"amplitude": args.amplitude, "bit_time": args.bit_time}
    clean = transmit(bits, **kw)
    rows = ber_curve(bits, sigmas, args.seeds, **kw)
    carrier = float(np.sqrt(np.mean(clean.s[clean.message != 0, 0] ** 2)))
    print(
        f"{len(bits)} bits at {1 / args.bit_time:g} bit/s, chips of +-{args.amplitude:g} on a "
        f"carrier of RMS {carrier:.3g} (message/carrier {args.amplitude / carrier:.1%})"
    )
    print(f"received without noise: {bits_text(clean.decided)!r} ({clean.errors} bit errors)")
    print("sigma    bits  receiver BER   eavesdropper BER")
    for sigma, sent, err, eve in rows:
        print(f"{sigma:<7g} {sent:>5}  {err / sent:>12.4f}   {eve / sent:>16.4f}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = figure(clean, rows, out / "masking.png")
    print(f"figure: {path}")
    print(
        "This shows synchronisation, not security: the eavesdropper's column reads the same "
        "message from the transmitted signal alone."
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
