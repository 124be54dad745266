"""Feedback design, compensators, the predictive controller and the synchronizing controller.

- :mod:`~fracsync.control.design`: companion matrix (8), Matignon's check, Lyapunov ``P`` (37);
- :mod:`~fracsync.control.compensators`: ``u_c`` of eq. (44) and smooth variants;
- :mod:`~fracsync.control.predictor`: the predictive term ``u_p``, one module per kind:
  :mod:`~fracsync.control.predictor.printed` (the NMPC of Section 4, eqs. 18-35, as printed)
  and :mod:`~fracsync.control.predictor.working` (an identifiable error model, a skill gate);
- :mod:`~fracsync.control.config`: :class:`ControllerConfig`, the law's configuration as a
  tree of one part per term of eq. (6) (feedback, estimator, compensator, predictor);
- :mod:`~fracsync.control.estimators`: the time-delay estimate of ``f + d``;
- :mod:`~fracsync.control.parts`: the builders of the law's networks and working NMPC;
- :mod:`~fracsync.control.synchronizing`: the law (6) with (40), (44) and ``u_p``;
- :mod:`~fracsync.control.compat`: whether a master, a slave and a config fit together;
- :mod:`~fracsync.control.channels`: :class:`ChannelBank` (one law per channel, called as one
  controller) and :func:`make_channel_bank` (builds one for a ``"channels"`` pair, Example 2);
- :mod:`~fracsync.control.ideal`: the reference controllers (the exact ``f``, the oracle
  ``u_p``);
- :mod:`~fracsync.control.baselines`: the baselines the paper compares against, and a PID.

``__all__`` lists what a user of the controller needs. The predictive controller's pieces
(``PsiInputs``, ``dynamic_matrix``, ``predictive_increments``, ``PredictionInfo``) and the
pair check ``check_compatible`` stay importable from here and from their modules, but are
internals.
"""

from .channels import ChannelBank
from .channels import channel_bank as channel_bank  # the factory's former name
from .channels import channel_bank as make_channel_bank
from .compat import check_compatible as check_compatible
from .compensators import SignCompensator, SmoothCompensator, boundary_layer
from .config import (
    CompensatorConfig,
    CompositeConfig,
    ConfigFieldError,
    ControllerConfig,
    EstimatorConfig,
    FeedbackConfig,
    NetworkSpec,
    PredictorConfig,
    PrintedPredictorConfig,
    TDEConfig,
    WorkingPredictorConfig,
)
from .design import check_matignon, companion_matrix, input_vector, lyapunov_P, matignon_margin
from .estimators import TimeDelayEstimator
from .ideal import IdealEstimator, OracleResidual
from .parts import build_f_network, build_psi_network
from .predictor.printed import Learner, PredictiveController, RegressorModel
from .predictor.printed import PredictionInfo as PredictionInfo
from .predictor.printed import PsiInputs as PsiInputs
from .predictor.printed import dynamic_matrix as dynamic_matrix
from .predictor.printed import predictive_increments as predictive_increments
from .predictor.working import CompensatorModel, WorkingInfo, WorkingPredictiveController
from .synchronizing import ControlOutput, SynchronizingController

__all__ = [
    "ChannelBank",
    "CompensatorConfig",
    "CompensatorModel",
    "CompositeConfig",
    "ConfigFieldError",
    "ControlOutput",
    "ControllerConfig",
    "EstimatorConfig",
    "FeedbackConfig",
    "IdealEstimator",
    "Learner",
    "NetworkSpec",
    "OracleResidual",
    "PredictiveController",
    "PredictorConfig",
    "PrintedPredictorConfig",
    "RegressorModel",
    "SignCompensator",
    "SmoothCompensator",
    "SynchronizingController",
    "TDEConfig",
    "TimeDelayEstimator",
    "WorkingInfo",
    "WorkingPredictiveController",
    "WorkingPredictorConfig",
    "boundary_layer",
    "build_f_network",
    "build_psi_network",
    "check_matignon",
    "companion_matrix",
    "input_vector",
    "lyapunov_P",
    "make_channel_bank",
    "matignon_margin",
]
