"""Feedback design, compensators, the predictive controller and the synchronizing controller.

- :mod:`~fracsync.control.design`: companion matrix (8), Matignon's check, Lyapunov ``P`` (37);
- :mod:`~fracsync.control.compensators`: ``u_c`` of eq. (44) and smooth variants;
- :mod:`~fracsync.control.predictive`: the NMPC ``u_p`` of Section 4 (eqs. 18-35) as printed;
- :mod:`~fracsync.control.working`: the working ``u_p`` (an identifiable error model, a
  skill gate);
- :mod:`~fracsync.control.synchronizing`: the law (6) with (40), (44) and ``u_p``.
"""

from .compensators import SignCompensator, SmoothCompensator
from .design import check_matignon, companion_matrix, input_vector, lyapunov_P, matignon_margin
from .predictive import (
    Learner,
    PredictionInfo,
    PredictiveController,
    PsiInputs,
    RegressorModel,
    dynamic_matrix,
    predictive_increments,
)
from .synchronizing import (
    ChannelBank,
    ControllerConfig,
    ControlOutput,
    IdealEstimator,
    OracleResidual,
    SynchronizingController,
    build_f_network,
    build_psi_network,
    channel_bank,
    check_compatible,
)
from .working import CompensatorModel, WorkingInfo, WorkingPredictiveController

__all__ = [
    "ChannelBank",
    "CompensatorModel",
    "ControlOutput",
    "ControllerConfig",
    "IdealEstimator",
    "Learner",
    "OracleResidual",
    "PredictionInfo",
    "PredictiveController",
    "PsiInputs",
    "RegressorModel",
    "SignCompensator",
    "SmoothCompensator",
    "SynchronizingController",
    "WorkingInfo",
    "WorkingPredictiveController",
    "build_f_network",
    "build_psi_network",
    "channel_bank",
    "check_compatible",
    "check_matignon",
    "companion_matrix",
    "dynamic_matrix",
    "input_vector",
    "lyapunov_P",
    "matignon_margin",
    "predictive_increments",
]
