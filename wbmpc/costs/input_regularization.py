"""The quadratic input cost u^T R u of paper eq. (4)."""

from __future__ import annotations

import numpy as np

from ..jit import kernel
from .barrier import NO_ARRAY_1, NO_ARRAY_2
from .cost import InputCost

__all__ = ["InputRegularization"]


@kernel
def _quadratic_kernel(U, wr, derivatives, grad, hess, values):
    for k in range(U.shape[0]):
        acc = 0.0
        for i in range(U.shape[1]):
            acc += U[k, i] * wr[i] * U[k, i]
            if derivatives:
                grad[k, i] += 2.0 * wr[i] * U[k, i]
                hess[k, i, i] += 2.0 * wr[i]
        values[k] = acc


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

    def evaluate_compiled(self, U, grad=None, hess=None):
        values = np.empty(len(U))
        derivatives = grad is not None
        _quadratic_kernel(U, self.weight * self.diagonal, derivatives,
                          grad if derivatives else NO_ARRAY_1, hess if derivatives else NO_ARRAY_2,
                          values)
        return values
