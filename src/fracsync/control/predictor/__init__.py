"""The predictive term ``u_p`` of the law (6), one module per ``controller.predictor.kind``.

- :mod:`~fracsync.control.predictor.working` (``"working"``, the default): a first-order
  model of the error increments under the whole input, learnt by RLS, Bryson weights and a
  skill gate (:class:`WorkingPredictiveController`);
- :mod:`~fracsync.control.predictor.printed` (``"printed"``): the error model ``psi`` and the
  NMPC of Section 4 as printed (eqs. 9, 18-35; :class:`PredictiveController`).
"""

from .printed import (
    Learner,
    PredictionInfo,
    PredictiveController,
    PsiInputs,
    RegressorModel,
    dynamic_matrix,
    predictive_increments,
)
from .working import CompensatorModel, WorkingInfo, WorkingPredictiveController

__all__ = [
    "CompensatorModel",
    "Learner",
    "PredictionInfo",
    "PredictiveController",
    "PsiInputs",
    "RegressorModel",
    "WorkingInfo",
    "WorkingPredictiveController",
    "dynamic_matrix",
    "predictive_increments",
]
