"""The controller in a real-time loop at 1 kHz against a plant simulated in another process.

Run: ``python examples/realtime_loop.py [--config example1] [--seconds 2] [--rate 1000]``.

Two processes talk over a TCP socket on the loopback interface (127.0.0.1 only, an ephemeral
port): nothing leaves the machine.

* The **plant process** is the physics and the sampler: Example 1's master and slave, each a
  ``FractionalStepper`` (fast memory). On its own clock at ``--rate`` Hz it advances both over
  the interval that just ended, with the input the controller sent for it (zero-order hold),
  and sends the new measurement ``(k, t_k, x_k, y_k)``. An input that has not arrived by the
  next tick is a *deadline miss*: the plant holds the previous input over that interval, as an
  actuator would. When the plant process itself wakes more than a period late (the OS
  descheduled it), its clock slips by that much (an *overrun*; a sampler does not burst to
  catch up).
* The **controller process** (this one) is :func:`fracsync.load_controller`'s controller,
  driven by the samples as they arrive: ``u_k = ctrl.step(t_k, x_k, y_k)`` (it sees only the
  measurements; ``D^q y`` is estimated online), sent back at once.

With no deadline missed, the loop is the simulation's (``fracsync.simulate`` with the
controller seeing only ``(t, x, y)``): the synchronisation error is printed beside the
simulation's. The run is bounded: ``--seconds`` of samples, every socket operation with a
timeout, the plant process a daemon that stops with this one (and is stopped after the run if
it has not ended by itself). It reports the deadline misses, the controller's latency, the
jitter of the samples against the fixed-rate schedule and the synchronisation error.

This is a demonstration of the call protocol and of its timing on an ordinary desktop OS
(no real-time kernel, no CPU isolation): expect occasional misses on a busy machine.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import socket
import struct
import sys
import time
from typing import Any

import numpy as np

HOST = "127.0.0.1"
TIMEOUT = 10.0  # seconds: any socket operation of the run longer than this ends it
STARTUP = 300.0  # seconds for the plant process to start (a first run compiles its kernels)


def _recv_exact(sock: socket.socket, buf: bytearray) -> None:
    """Fill ``buf`` from ``sock`` (the messages have a fixed size)."""
    view, got = memoryview(buf), 0
    while got < len(buf):
        n = sock.recv_into(view[got:])
        if n == 0:
            raise ConnectionError("the other process closed the connection")
        got += n


def _sleep_until(target: float) -> float:
    """Sleep until ``perf_counter() >= target``; return how late the wake-up was (s)."""
    while True:
        now = time.perf_counter()
        left = target - now
        if left <= 0.0:
            return -left
        time.sleep(left if left > 2e-4 else 0.0)  # the last 0.2 ms: yield, do not oversleep


def plant_process(port: int, config: dict[str, Any], samples: int, rate: float) -> None:
    """The master and the slave on their own fixed-rate clock (see the module docstring)."""
    from fracsync.experiments.closedloop import build_closed_loop, resolve_config
    from fracsync.fde import FractionalStepper

    sock = socket.create_connection((HOST, port), timeout=TIMEOUT)
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    cl = build_closed_loop(resolve_config(config))
    dt = 1.0 / rate

    def stepper(system: Any) -> FractionalStepper:
        make = getattr(system, "compiled_rhs", None)
        rhs = make() if callable(make) else None
        return FractionalStepper(
            rhs or system.rhs,
            system.order,
            system.x0,
            dt=dt,
            delays=tuple(system.delays),
            history=getattr(system, "history", None),
            memory="fast",
            keep_every=0,
            capacity=samples + 1,
        )

    plant, master = stepper(cl.plant), stepper(cl.master)
    d, m = plant.y.shape[0], int(getattr(cl.plant, "n_inputs", 1))
    warm_plant, warm_master = stepper(cl.plant), stepper(cl.master)
    for _ in range(3):  # compile (or load) the steppers' kernels before the clock starts
        warm_plant.advance(np.zeros(m) if m > 1 else 0.0)
        warm_master.advance(None)
    meas = struct.Struct(f"<qd{2 * d}d")
    inp = struct.Struct(f"<q{m}d")
    ubuf = bytearray(inp.size)
    u = np.zeros(m)
    misses, overruns, late = 0, 0, np.zeros(samples)
    sock.sendall(b"R")  # ready: the steppers are built and compiled
    _recv_exact(sock, bytearray(1))  # go
    t0 = time.perf_counter() + 0.05
    sock.setblocking(False)
    pending = bytearray()
    for k in range(samples):
        late[k] = _sleep_until(t0 + k * dt)
        if late[k] > dt:  # this process was descheduled for over a period: its clock slips
            overruns += 1  # (a sampler does not burst to catch up)
            t0 += late[k]
        if k > 0:
            got = None
            try:  # every input that arrived; the last one counts
                while True:
                    chunk = sock.recv(65536)
                    if not chunk:
                        raise ConnectionError("the controller closed the connection")
                    pending += chunk
            except BlockingIOError:
                pass
            while len(pending) >= inp.size:
                ubuf[:] = pending[: inp.size]
                del pending[: inp.size]
                tag, *vals = inp.unpack(ubuf)
                got = tag
                u[:] = vals
            if got != k - 1:
                misses += 1  # the input of the last interval was late: the previous one held
            plant.advance(u if m > 1 else float(u[0]))
            master.advance(None)
        msg = meas.pack(k, k * dt, *plant.y.tolist(), *master.y.tolist())
        sock.setblocking(True)
        sock.sendall(msg)
        sock.setblocking(False)
    sock.setblocking(True)
    lat = late * 1e6
    summary = struct.pack("<2q3d", misses, overruns, *np.percentile(lat, [50, 99, 100]).tolist())
    sock.sendall(summary)
    sock.close()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--config",
        default="example1",
        choices=("example1", "example2"),
        help="a master-slave example",
    )
    ap.add_argument("--seconds", type=float, default=2.0, help="length of the run (default 2)")
    ap.add_argument("--rate", type=float, default=1000.0, help="sample rate in Hz (default 1000)")
    args = ap.parse_args()
    if not 0 < args.seconds <= 60:
        ap.error("--seconds must be in (0, 60]")

    import fracsync
    from fracsync.experiments.closedloop import build_closed_loop, resolve_config
    from fracsync.sim import simulate

    dt = 1.0 / args.rate
    samples = round(args.seconds * args.rate) + 1
    config = {"experiment": args.config, "run": {"dt": dt, "t_final": (samples - 1) * dt}}
    ctrl = fracsync.load_controller(config)  # compiled and warmed here, before the clock starts
    d, m = ctrl.dim, ctrl.n_inputs
    meas = struct.Struct(f"<qd{2 * d}d")
    inp = struct.Struct(f"<q{m}d")

    server = socket.create_server((HOST, 0))
    server.settimeout(TIMEOUT)
    port = server.getsockname()[1]
    ctx = mp.get_context("spawn")
    proc = ctx.Process(target=plant_process, args=(port, config, samples, args.rate), daemon=True)
    proc.start()
    try:
        server.settimeout(STARTUP)
        conn, _ = server.accept()
        conn.settimeout(STARTUP)  # the plant process builds and compiles its steppers first
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        _recv_exact(conn, bytearray(1))  # the plant is ready
        conn.settimeout(TIMEOUT)
        conn.sendall(b"G")
        mbuf = bytearray(meas.size)
        arrival, step_us, cycle_us = np.zeros(samples), np.zeros(samples), np.zeros(samples)
        X, Y = np.zeros((samples, d)), np.zeros((samples, d))
        perf = time.perf_counter
        for k in range(samples):
            _recv_exact(conn, mbuf)
            a = perf()
            tag, t, *vals = meas.unpack(mbuf)
            if tag != k:
                raise RuntimeError(f"sample {tag} arrived where {k} was expected")
            X[k], Y[k] = vals[:d], vals[d:]
            s0 = perf()
            u = ctrl.step(t, X[k], Y[k])
            s1 = perf()
            conn.sendall(inp.pack(k, *u.tolist()))
            arrival[k], step_us[k], cycle_us[k] = a, (s1 - s0) * 1e6, (perf() - a) * 1e6
        summary = bytearray(struct.calcsize("<2q3d"))
        _recv_exact(conn, summary)
        misses, overruns, wake50, wake99, wake_max = struct.unpack("<2q3d", summary)
        conn.close()
    finally:
        server.close()
        proc.join(timeout=TIMEOUT)
        if proc.is_alive():  # only our own child, by its handle
            proc.terminate()
            proc.join(timeout=5)

    jitter = (np.diff(arrival) - dt) * 1e6  # each sampling interval against the period
    half = samples // 2
    e1 = X[:, 0] - Y[:, 0]
    cl = build_closed_loop(resolve_config(config))
    sim_ctrl = fracsync.load_controller(config)
    opts = {k: v for k, v in cl.options.items() if k != "info"}
    sim = simulate(cl.plant, sim_ctrl.loop_controller(), master=cl.master, **opts)
    e1_sim = sim.x[:, 0] - sim.y[:, 0]

    def rms(v: np.ndarray) -> float:
        return float(np.sqrt(np.mean(v**2)))

    print(
        f"{samples} samples at {args.rate:g} Hz ({args.seconds:g} s), plant in process "
        f"{proc.pid} over {HOST}:{port}"
    )
    print(
        f"deadline misses: {misses} (an input not at the plant before its next sample); plant "
        f"overruns: {overruns} (the plant process itself descheduled for over a period)"
    )
    pct = np.percentile
    print(
        f"controller step: median {pct(step_us, 50):.1f} us, p99 {pct(step_us, 99):.1f} us, "
        f"max {step_us.max():.1f} us; sample in -> input out: median {pct(cycle_us, 50):.1f} "
        f"us, p99 {pct(cycle_us, 99):.1f} us, max {cycle_us.max():.1f} us"
    )
    print(
        f"jitter of the sampling interval at the controller against {dt * 1e6:.0f} us: std "
        f"{jitter.std():.1f} us, p99 |.| {pct(np.abs(jitter), 99):.1f} us, max |.| "
        f"{np.abs(jitter).max():.1f} us; the plant's wake-up lateness: median {wake50:.1f} us, "
        f"p99 {wake99:.1f} us, max {wake_max:.1f} us"
    )
    print(
        f"synchronisation error e1, second half: RMS {rms(e1[half:]):.3g}, max "
        f"{np.abs(e1[half:]).max():.3g} (the same loop in simulate: RMS {rms(e1_sim[half:]):.3g})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
