"""The C^2 relaxed logarithmic barrier of Feller & Ebenbauer (paper eq. 2)."""

from __future__ import annotations

import math

import numpy as np

from ..jit import helper

__all__ = ["RelaxedBarrier", "barrier_kernel"]

@helper
def barrier_kernel(h, delta, log_delta):
    """``(B(h), B'(h), B''(h))`` of the relaxed barrier at a scalar h (see :class:`RelaxedBarrier`)."""
    if h > delta:
        return -math.log(h), -1.0 / h, 1.0 / (h * h)
    r = (h - 2.0 * delta) / delta
    return -log_delta + 0.5 * r * r - 0.5, (h - 2.0 * delta) / (delta * delta), 1.0 / (delta * delta)


class RelaxedBarrier:
    r"""Relaxed barrier for a soft inequality ``h >= 0``.

    .. math::

        B(h) = -\ln h                                   \quad h > \delta \\
        B(h) = -\ln\delta + \tfrac12((h - 2\delta)/\delta)^2 - \tfrac12 \quad h \le \delta

    Value, first and second derivative are continuous at ``h = delta``; below it
    ``B'(h) = (h - 2 delta) / delta^2`` and ``B''(h) = 1 / delta^2``. It is finite for
    infeasible ``h``, which keeps Gauss-Newton steps well defined.

    Attributes:
        delta: Relaxation threshold (> 0), in the units of ``h``.
        log_delta: ``ln(delta)``, the kernels' constant.
    """

    def __init__(self, delta: float):
        if not (delta > 0 and math.isfinite(delta)):
            raise ValueError(f"barrier delta must be positive and finite, got {delta}")
        self.delta = float(delta)
        self.log_delta = math.log(self.delta)

    def __repr__(self) -> str:
        return f"RelaxedBarrier(delta={self.delta:g})"

    def value(self, h: np.ndarray) -> np.ndarray:
        d = self.delta
        safe = np.maximum(h, d)
        return np.where(h > d, -np.log(safe), -self.log_delta + 0.5 * ((h - 2 * d) / d) ** 2 - 0.5)

    def first_derivative(self, h: np.ndarray) -> np.ndarray:
        d = self.delta
        return np.where(h > d, -1.0 / np.maximum(h, d), (h - 2 * d) / (d * d))

    def second_derivative(self, h: np.ndarray) -> np.ndarray:
        d = self.delta
        return np.where(h > d, 1.0 / np.maximum(h, d) ** 2, 1.0 / (d * d))
