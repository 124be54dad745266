"""Failures during a run are reported with the step, the part and the place, and keep what
was computed; requests that cannot fit in memory are refused before anything is allocated."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from fracsync import SimulationDiverged, SimulationError, solve
from fracsync.cli import main
from fracsync.sim import CallableReference, simulate

reliability = pytest.mark.reliability


def _plant(rhs: Any) -> Any:
    return SimpleNamespace(order=0.9, x0=[1.0, 0.0], delays=[], rhs=rhs)


_REF = CallableReference(lambda t: np.zeros_like(t))


def _zero(t: float, x: Any, y: Any, dqy: Any) -> tuple[Any, dict[str, Any]]:
    return np.zeros(2), {}


@reliability(
    tried="a user's rhs with a bug (a shape error in numpy) partway through a run",
    happens="SimulationError naming the part, the step and the user's file:line; the partial "
    "result kept; the original exception chained",
)
def test_a_bug_in_a_users_rhs_is_located() -> None:
    def rhs(t: float, x: Any, xd: Any, u: Any) -> Any:
        if t > 0.05:
            return x + np.ones(3)  # the bug: a (2,) + (3,) broadcast
        return -x + u

    with pytest.raises(SimulationError) as info:
        simulate(_plant(rhs), _zero, reference=_REF, t_final=1.0, dt=1e-2)
    exc = info.value
    assert exc.part == "plant" and "the plant's rhs raised ValueError" in str(exc)
    assert exc.where.startswith(__file__) and ":" in exc.where and exc.where.endswith(" in rhs")
    assert __file__ in str(exc)  # the message points at the user's line
    assert isinstance(exc.__cause__, ValueError)
    assert exc.partial is not None and 4 <= len(exc.partial) <= exc.step + 1


@reliability(
    tried="a controller raising KeyError (or MemoryError) at a sample",
    happens="SimulationError naming the controller and the step; the partial result kept",
)
@pytest.mark.parametrize("error", [KeyError("gain"), MemoryError()])
def test_a_controller_that_raises(error: BaseException) -> None:
    def ctrl(t: float, x: Any, y: Any, dqy: Any) -> tuple[Any, dict[str, Any]]:
        if t > 0.1:
            raise error
        return np.zeros(2), {}

    with pytest.raises(SimulationError, match="the controller raised") as info:
        simulate(_plant(lambda t, x, xd, u: -x + u), ctrl, reference=_REF, t_final=1.0, dt=1e-2)
    assert info.value.part == "controller" and len(info.value.partial) == info.value.step


@reliability(
    tried="a controller that meets a non-finite value and raises FloatingPointError (an "
    "ArithmeticError), or an overflow in a plant",
    happens="SimulationDiverged (exit 3, a sweep records diverged), not a bad-input error",
)
def test_arithmetic_errors_are_divergence() -> None:
    def ctrl(t: float, x: Any, y: Any, dqy: Any) -> tuple[Any, dict[str, Any]]:
        if t > 0.1:
            raise FloatingPointError("the regressor is not finite")
        return np.zeros(2), {}

    with pytest.raises(SimulationDiverged, match="controller raised FloatingPointError") as info:
        simulate(_plant(lambda t, x, xd, u: -x + u), ctrl, reference=_REF, t_final=1.0, dt=1e-2)
    assert info.value.part == "controller" and info.value.partial is not None

    def overflowing(t: float, x: Any, xd: Any, u: Any) -> Any:
        return np.array([math.exp(1e3 * t + 700.0), 0.0])  # OverflowError from math.exp

    with pytest.raises(SimulationDiverged, match="plant's rhs raised OverflowError"):
        simulate(_plant(overflowing), _zero, reference=_REF, t_final=1.0, dt=1e-2)


@reliability(
    tried="Ctrl-C (KeyboardInterrupt) in the middle of a simulation",
    happens="the KeyboardInterrupt goes on, carrying the partial result (fracsync run saves it "
    "as partial.npz, exit 130)",
)
def test_an_interrupt_carries_the_partial_result() -> None:
    def ctrl(t: float, x: Any, y: Any, dqy: Any) -> tuple[Any, dict[str, Any]]:
        if t > 0.2:
            raise KeyboardInterrupt
        return np.zeros(2), {}

    with pytest.raises(KeyboardInterrupt) as info:
        simulate(_plant(lambda t, x, xd, u: -x + u), ctrl, reference=_REF, t_final=1.0, dt=1e-2)
    assert len(info.value.partial) == info.value.step  # type: ignore[attr-defined]


@reliability(
    tried="fracsync run of a config whose plant (user code) raises",
    happens="exit 1, the message and the user's frames only, partial.npz and config.toml saved",
)
def test_run_saves_what_was_computed_when_user_code_raises(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "buggy.py").write_text(
        "import numpy as np\n"
        "from fracsync.systems import DuffingSlave\n\n"
        "class Buggy(DuffingSlave):\n"
        "    def rhs(self, t, x, xd, u):\n"
        "        if t > 0.02:\n"
        "            raise KeyError('k1')\n"
        "        return super().rhs(t, x, xd, u)\n"
    )
    (tmp_path / "my.toml").write_text(
        '[run]\nt_final = 0.05\nsettle_time = 0.01\n[plant]\nsystem = "buggy:Buggy"\n'
    )
    out = tmp_path / "out"
    assert main(["run", str(tmp_path / "my.toml"), "--out", str(out), "--no-figures"]) == 1
    err = capsys.readouterr().err
    assert "the plant's rhs raised KeyError: 'k1'" in err and "buggy.py" in err
    assert "fracsync's own frames left out" in err and "/fracsync/sim/" not in err
    assert {"partial.npz", "partial.json", "config.toml"} <= {p.name for p in out.iterdir()}


@reliability(
    tried="solve with t_final = 1e9 (10^12 steps)",
    happens="MemoryError before allocating: the estimate, what it is made of, and how to need "
    'less (memory="fast", keep_every) or allow it (FRACSYNC_MAX_BYTES)',
)
def test_a_huge_horizon_is_refused_before_allocation() -> None:
    with pytest.raises(MemoryError, match=r"needs about .* TiB .* memory=\"fast\" .*keep_every"):
        solve(lambda t, y, yd: -y, 0.8, [1.0], t_final=1e9, dt=1e-3)
    with pytest.raises(MemoryError, match=r"logs .* a shorter t_final"):
        simulate(_plant(lambda t, x, xd, u: -x), _zero, reference=_REF, t_final=1e9, dt=1e-3)


@reliability(
    tried="a delay of 10^7 s in a 10-step solve",
    happens="runs, allocating for the 10 steps (the delay reads the history), not 74.5 GiB",
)
def test_a_delay_longer_than_the_run_allocates_for_the_run() -> None:
    import tracemalloc

    tracemalloc.start()
    sol = solve(lambda t, y, yd: -yd[0], 0.8, [1.0], t_final=0.01, dt=1e-3, delays=[1e7])
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert sol.y.shape == (11, 1) and peak < 50e6
    # the history (constant 1) is what the delayed term reads: D^q y = -1
    exact = solve(lambda t, y, yd: -np.ones(1), 0.8, [1.0], t_final=0.01, dt=1e-3)
    np.testing.assert_array_equal(sol.y, exact.y)


@reliability(
    tried="run.t_final = 1e9 in a config given to fracsync run, a compare spec's base, or a "
    "sweep spec's [base] or [grid]",
    happens="refused while the spec is checked (exit 2, naming the file, the key and the value), "
    "before any run",
)
def test_an_oversized_config_is_refused_when_checked(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "big.toml").write_text("[run]\nt_final = 1e9\n")
    assert main(["run", str(tmp_path / "big.toml"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "key 'run.t_final'" in err and "needs about" in err
    assert not (tmp_path / "o").exists()
    compare = tmp_path / "compare.toml"
    compare.write_text(
        'base = "big.toml"\nroot_seed = 0\n[variants.a]\n[population]\nn = 2\n'
        '[[comparisons]]\na = "a"\nb = "a"\n'
    )
    assert main(["compare", str(compare), "--out", str(tmp_path / "c"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "compare.toml" in err and "run.t_final" in err and "needs about" in err
    for table in ("[base.run]\nt_final = 1e9\n", "[grid.run]\nt_final = [1.0, 1e9]\n"):
        sweep = tmp_path / "sweep.toml"
        sweep.write_text(f'experiment = "example1"\nroot_seed = 0\n{table}')
        assert main(["sweep", str(sweep), "--out", str(tmp_path / "s"), "--quiet"]) == 2
        err = capsys.readouterr().err
        key = "base.run.t_final" if "base" in table else "grid.run.t_final"
        assert f"sweep.toml: key '{key}': value 1000000000.0: this request needs about" in err
    assert not (tmp_path / "c").exists() and not (tmp_path / "s").exists()


def test_the_memory_budget_can_be_lifted_or_lowered(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("FRACSYNC_MAX_BYTES", "1000")
    with pytest.raises(MemoryError, match="more than the 1000 B allowed"):
        solve(lambda t, y, yd: -y, 0.8, [1.0], t_final=1.0, dt=1e-3)
    monkeypatch.setenv("FRACSYNC_MAX_BYTES", "lots")
    with pytest.raises(ValueError, match="FRACSYNC_MAX_BYTES must be a number"):
        solve(lambda t, y, yd: -y, 0.8, [1.0], t_final=1.0, dt=1e-3)
    monkeypatch.setenv("FRACSYNC_MAX_BYTES", "inf")
    assert solve(lambda t, y, yd: -y, 0.8, [1.0], t_final=0.01, dt=1e-3).y.shape == (11, 1)
