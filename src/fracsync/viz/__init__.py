"""Matplotlib figures built from :class:`fracsync.sim.Result` objects.

matplotlib is a dependency of fracsync; every function still imports it lazily (the rest of
fracsync starts faster without it) and raises an ImportError that says how to install it.
"""

from .figures import (
    error_limits,
    plot_comparison,
    plot_control,
    plot_errors,
    plot_metric_vs,
    plot_synchronization,
    plot_tracking,
    save_figure,
)
from .fuzzy import plot_footprint

__all__ = [
    "error_limits",
    "plot_comparison",
    "plot_control",
    "plot_errors",
    "plot_footprint",
    "plot_metric_vs",
    "plot_synchronization",
    "plot_tracking",
    "save_figure",
]
