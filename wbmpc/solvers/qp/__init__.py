"""The SQP's LQ subproblem as a QP: transcriptions (sparse, condensed) and the QP backends."""

from .backends import (BACKEND_INFO, SETTING_NAMES, PiqpNativeBackend, ProxqpNativeBackend,
                       QPBackend, QpsolversBackend, QPResult, QPSettings, backend_settings)
from .transcription import CondensedTranscription, QPData, SparseTranscription, validate_qp

__all__ = ["QPSettings", "QPResult", "QPBackend", "QpsolversBackend", "ProxqpNativeBackend",
           "PiqpNativeBackend", "SETTING_NAMES", "BACKEND_INFO", "backend_settings",
           "QPData", "SparseTranscription", "CondensedTranscription", "validate_qp"]
