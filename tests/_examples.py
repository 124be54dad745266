"""The shipped examples with the paper's estimator (eq. 40), for tests whose subject is it.

Examples 1 and 2 ship the time-delay estimate of ``f + d``; a test of the network, its
adaptive law or their compiled kernels runs on the example with
:func:`fracsync.experiments.config.network_preset` applied (the network and, for Example 1,
the weight ``H = diag(1000, 1)`` it was tuned with), which is the shipped configuration of
the releases before the switch, field for field.
"""

from __future__ import annotations

from typing import Any

from fracsync.experiments.config import example_config, network_preset
from fracsync.experiments.registry import merge_config


def network_example(name: str) -> dict[str, Any]:
    """The full config of the shipped example ``name`` on the paper's estimator."""
    return merge_config(example_config(name), network_preset(name))
