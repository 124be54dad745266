"""The names ``fracsync list`` shows: reproduce targets and built-in experiments (kept light).

A target is a sequence of *parts*: ``example1``, ``table1``, ``example2`` and ``example3``
are closed-loop runs and the files written from them (:mod:`.reproduce`); ``table2`` and
``noise`` are studies run through the sweep engine (:mod:`.studies`); ``claims`` runs the
comparisons behind every comparative sentence of the report (:mod:`.claims`).
"""

from __future__ import annotations

__all__ = ["BUILTIN_EXPERIMENTS", "STUDY_TARGETS", "TARGETS"]

#: The built-in experiments of the sweep engine and the module that registers each; a module
#: is imported on the first lookup of one of its names (listing them imports nothing).
BUILTIN_EXPERIMENTS: dict[str, str] = {
    "toy_relaxation": "fracsync.experiments.toy",
    "example1": "fracsync.experiments.closedloop",
    "example2": "fracsync.experiments.closedloop",
    "example3": "fracsync.experiments.closedloop",
    "table2": "fracsync.experiments.studies",
    "table2_master": "fracsync.experiments.studies",
    "noise_example1": "fracsync.experiments.studies",
}

#: What each target of ``fracsync reproduce`` is made of, in the order the parts are done.
TARGETS: dict[str, tuple[str, ...]] = {
    "example1": ("example1",),
    "table1": ("table1",),
    "example2": ("example2",),
    "example3": ("example3",),
    "table2": ("table2",),
    "noise": ("noise",),
    "claims": ("claims",),
    "all": ("example1", "table1", "example2", "example3", "claims", "table2"),
}

#: Parts run through the sweep engine rather than the run pool: the studies
#: (:mod:`.studies`) and the report's comparative claims (:mod:`.claims`).
STUDY_TARGETS: tuple[str, ...] = ("table2", "noise", "claims")
