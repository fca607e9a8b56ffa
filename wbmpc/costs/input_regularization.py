"""The quadratic input cost u^T R u of paper eq. (4)."""

from __future__ import annotations

import numpy as np

from ..jit import kernel
from .cost import InputCost

__all__ = ["InputRegularization", "quadratic_kernel"]


@kernel
def quadratic_kernel(U, wr, derivatives, grad, hess, values):
    """The input kernel of :class:`InputRegularization` (the signature of
    :mod:`wbmpc.costs.cost`): ``data = wr = weight * r``, the weighted diagonal of R."""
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
    kernel = quadratic_kernel

    def __init__(self, weight: float, diagonal: np.ndarray):
        super().__init__(weight)
        self.diagonal = np.asarray(diagonal, dtype=float).ravel()
        if not np.all(np.isfinite(self.diagonal)) or np.any(self.diagonal < 0):
            raise ValueError(f"{self.name}: the diagonal of R must be finite and >= 0, got "
                             f"{self.diagonal.tolist()}")

    def evaluate(self, U, grad=None, hess=None):
        wr = self.weight * self.diagonal
        values = np.einsum("ki,i,ki->k", U, wr, U)
        if grad is not None:
            grad += 2.0 * wr * U
            idx = np.arange(U.shape[1])
            hess[:, idx, idx] += 2.0 * wr
        return values

    def kernel_data(self, size: int) -> np.ndarray:
        return self.weight * self.diagonal

    def check_dimensions(self, nu: int) -> None:
        if len(self.diagonal) != nu:
            raise ValueError(f"{self.name}: the diagonal of R has {len(self.diagonal)} values "
                             f"for {nu} inputs [v, omega, qdot_arm ({nu - 2})]")
