"""The footprint-of-uncertainty figure."""

from __future__ import annotations

import numpy as np
import pytest

from fracsync.fuzzy import RNT1FNN, RNT2FNN

plt = pytest.importorskip("matplotlib.pyplot")
from fracsync.viz.fuzzy import plot_footprint  # noqa: E402


def test_footprint_draws_upper_and_lower_of_every_mf(tmp_path):
    net = RNT2FNN([[-10, 0, 10], [-10, 0, 10]], (5.0, 10.0), input_sigma=(0.01, 0.1))
    fig = plot_footprint(net, effective=True)
    assert len(fig.axes) == 2
    ax = fig.axes[0]
    # 3 MFs x (upper, lower, two effective) lines; the shaded band is the FOU.
    assert len(ax.lines) == 12
    upper = ax.lines[0].get_ydata()
    lower = ax.lines[1].get_ydata()
    assert np.all(lower <= upper) and np.any(lower < upper)
    fig.savefig(tmp_path / "fou.png")
    plt.close(fig)


def test_footprint_on_given_axes_and_bad_arguments():
    net = RNT1FNN([[0.0, 1.0], [0.0, 1.0]], 0.4)
    fig, ax = plt.subplots()
    assert plot_footprint(net, ax, inputs=[1], x_range=(-1, 2)) is fig
    assert len(ax.lines) == 4
    with pytest.raises(ValueError, match="inputs"):
        plot_footprint(net, inputs=[2])
    with pytest.raises(ValueError, match="ax"):
        plot_footprint(net, ax)
    plt.close("all")


def test_missing_matplotlib_says_how_to_install_it(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "matplotlib", None)
    monkeypatch.setitem(sys.modules, "matplotlib.pyplot", None)
    with pytest.raises(ImportError, match="pip install matplotlib"):
        plot_footprint(RNT1FNN([[0.0, 1.0]], 0.4))


def test_fuzzy_imports_neither_viz_nor_matplotlib():
    import subprocess
    import sys

    code = (
        "import sys, fracsync.fuzzy; "
        "bad = [m for m in sys.modules if m.startswith(('matplotlib', 'fracsync.viz', "
        "'fracsync.control', 'fracsync.sim', 'fracsync.systems'))]; "
        "assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
