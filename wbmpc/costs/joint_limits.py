"""Relaxed-barrier joint position limits (C_joint_pos) and input limits (C_joint_vel)."""

from __future__ import annotations

import numpy as np

from ..jit import kernel
from .barrier import NO_ARRAY_1, NO_ARRAY_2, RelaxedBarrier, barrier_kernel
from .cost import InputCost, StateCost

__all__ = ["JointPositionLimits", "InputLimits"]


@kernel
def _box_barrier_kernel(Z, first, K, lower, upper, delta, log_delta, weight, derivatives,
                        grad, hess, offset, values):
    """Compiled :func:`_box_barrier` on ``Z[:K, first:]``, derivatives at columns ``offset..``."""
    n = lower.shape[0]
    for k in range(K):
        acc = 0.0
        for i in range(n):
            z = Z[k, first + i]
            b_lo, d1_lo, d2_lo = barrier_kernel(z - lower[i], delta, log_delta)
            b_up, d1_up, d2_up = barrier_kernel(upper[i] - z, delta, log_delta)
            acc += b_lo + b_up
            if derivatives:
                grad[k, offset + i] += weight * (d1_lo - d1_up)
                hess[k, offset + i, offset + i] += weight * (d2_lo + d2_up)
        values[k] = weight * acc


def _box_barrier(z, lower, upper, barrier, weight, grad, hess_diag):
    """``weight * sum_i B(z_i - lower_i) + B(upper_i - z_i)`` and derivatives wrt z."""
    h_low = z - lower
    h_up = upper - z
    values = weight * (barrier.value(h_low) + barrier.value(h_up)).sum(axis=1)
    if grad is not None:
        grad += weight * (barrier.first_derivative(h_low) - barrier.first_derivative(h_up))
        hess_diag += weight * (barrier.second_derivative(h_low) + barrier.second_derivative(h_up))
    return values


class JointPositionLimits(StateCost):
    r"""``weight * sum_j B(q_j - q_min_j - m) + B(q_max_j - m - q_j)`` over the arm joints.

    ``B`` is the relaxed barrier (argument in [rad]); ``m`` a margin [rad]. The Hessian is
    exact: ``weight * diag(B''(h_low) + B''(h_up))`` on the arm block.
    """

    name = "joint_position_limits"

    def __init__(self, weight: float, lower: np.ndarray, upper: np.ndarray,
                 barrier: RelaxedBarrier, margin: float = 0.0):
        super().__init__(weight)
        self.lower = np.asarray(lower, dtype=float) + margin
        self.upper = np.asarray(upper, dtype=float) - margin
        if np.any(self.lower >= self.upper):
            raise ValueError("joint limit margin leaves an empty range")
        self.barrier = barrier
        self.n = len(self.lower)

    def evaluate(self, Q, kin, times, grad=None, hess=None):
        K = len(times)
        z = Q[:K, -self.n:]
        if grad is None:
            return _box_barrier(z, self.lower, self.upper, self.barrier, self.weight, None, None)
        g = np.zeros((K, self.n))
        h = np.zeros((K, self.n))
        values = _box_barrier(z, self.lower, self.upper, self.barrier, self.weight, g, h)
        grad[:, -self.n:] += g
        idx = np.arange(grad.shape[1] - self.n, grad.shape[1])
        hess[:, idx, idx] += h
        return values

    def evaluate_compiled(self, Q, kin, times, grad=None, hess=None):
        K = len(times)
        values = np.empty(K)
        b = self.barrier
        derivatives = grad is not None
        offset = grad.shape[1] - self.n if derivatives else 0
        _box_barrier_kernel(Q, Q.shape[1] - self.n, K, self.lower, self.upper, b.delta, b._log_delta,
                            self.weight, derivatives, grad if derivatives else NO_ARRAY_1,
                            hess if derivatives else NO_ARRAY_2, offset, values)
        return values


class InputLimits(InputCost):
    r"""``weight * sum_i B(u_i - u_min_i) + B(u_max_i - u_i)``: velocity limits of base and arm."""

    name = "input_limits"

    def __init__(self, weight: float, lower: np.ndarray, upper: np.ndarray, barrier: RelaxedBarrier):
        super().__init__(weight)
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.barrier = barrier

    def evaluate(self, U, grad=None, hess=None):
        if grad is None:
            return _box_barrier(U, self.lower, self.upper, self.barrier, self.weight, None, None)
        K, nu = U.shape
        h = np.zeros((K, nu))
        values = _box_barrier(U, self.lower, self.upper, self.barrier, self.weight, grad, h)
        idx = np.arange(nu)
        hess[:, idx, idx] += h
        return values

    def evaluate_compiled(self, U, grad=None, hess=None):
        values = np.empty(len(U))
        b = self.barrier
        derivatives = grad is not None
        _box_barrier_kernel(U, 0, len(U), self.lower, self.upper, b.delta, b._log_delta, self.weight,
                            derivatives, grad if derivatives else NO_ARRAY_1,
                            hess if derivatives else NO_ARRAY_2, 0, values)
        return values
