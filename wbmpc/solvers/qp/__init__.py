"""The SQP's LQ subproblem as a QP: transcriptions (sparse, condensed, stage-wise), the backend
interface (:mod:`~wbmpc.solvers.qp.backend`) and one adapter per backend family."""

from .backend import QPBackend, QPResult, QPSettings, duality_gap, primal_residual
from .hpipm import HpipmBackend
from .hpipm_casadi import HpipmCasadiBackend
from .piqp_native import PiqpMultistageBackend, PiqpNativeBackend
from .proxqp_native import ProxqpNativeBackend
from .qpsolvers_backend import BACKEND_INFO, QpsolversBackend
from .settings import SETTING_NAMES, backend_settings
from .transcription import (CondensedTranscription, QPData, SparseTranscription,
                            StagewiseTranscription, validate_lq, validate_qp)

__all__ = ["QPSettings", "QPResult", "QPBackend", "primal_residual", "duality_gap",
           "QpsolversBackend", "ProxqpNativeBackend", "PiqpNativeBackend", "PiqpMultistageBackend",
           "HpipmBackend", "HpipmCasadiBackend", "SETTING_NAMES", "BACKEND_INFO",
           "backend_settings", "QPData", "SparseTranscription", "CondensedTranscription",
           "StagewiseTranscription", "validate_qp", "validate_lq"]
