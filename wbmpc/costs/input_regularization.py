"""The quadratic input cost u^T R u of paper eq. (4)."""

from __future__ import annotations

import numpy as np

from .cost import InputCost

__all__ = ["InputRegularization"]


class InputRegularization(InputCost):
    """``weight * u^T R u`` with ``R = diag(r)``; r in [1/(m/s)^2, 1/(rad/s)^2]. Paper: R = I."""

    name = "input_regularization"

    def __init__(self, weight: float, diagonal: np.ndarray):
        super().__init__(weight)
        self.diagonal = np.asarray(diagonal, dtype=float)
        if np.any(self.diagonal < 0):
            raise ValueError("input cost diagonal must be >= 0")

    def evaluate(self, U, grad=None, hess=None):
        wr = self.weight * self.diagonal
        values = np.einsum("ki,i,ki->k", U, wr, U)
        if grad is not None:
            grad += 2.0 * wr * U
            idx = np.arange(U.shape[1])
            hess[:, idx, idx] += 2.0 * wr
        return values
