"""Relaxed-barrier joint position limits (C_joint_pos) and input limits (C_joint_vel)."""

from __future__ import annotations

import numpy as np

from ..jit import helper, kernel
from .barrier import RelaxedBarrier, barrier_kernel
from .cost import InputCost, StateCost

__all__ = ["JointPositionLimits", "InputLimits", "joint_position_kernel", "input_box_kernel"]


@helper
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


@kernel
def joint_position_kernel(K, X, ee_position, ee_rotation, J_local, J_position, base_position,
                          base_rotation, data, derivatives, grad, hess, values):
    """The state kernel of :class:`JointPositionLimits` (the signature of
    :mod:`wbmpc.costs.cost`) on the last n configuration and tangent entries:
    ``data = [weight, delta, ln delta, lower (n), upper (n)]``."""
    n = (data.shape[0] - 3) // 2
    offset = grad.shape[1] - n if derivatives else 0
    _box_barrier_kernel(X, X.shape[1] - n, K, data[3:3 + n], data[3 + n:3 + 2 * n], data[1],
                        data[2], data[0], derivatives, grad, hess, offset, values)


@kernel
def input_box_kernel(U, data, derivatives, grad, hess, values):
    """The input kernel of :class:`InputLimits`: ``data = [weight, delta, ln delta, lower (nu),
    upper (nu)]``."""
    n = (data.shape[0] - 3) // 2
    # first and offset are variables, not literals: one specialisation with the state kernel
    first = 0
    _box_barrier_kernel(U, first, U.shape[0], data[3:3 + n], data[3 + n:3 + 2 * n], data[1],
                        data[2], data[0], derivatives, grad, hess, first, values)


def _box_data(weight: float, barrier: RelaxedBarrier, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    return np.concatenate([[weight, barrier.delta, barrier.log_delta], lower, upper])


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
    kernel = joint_position_kernel

    def __init__(self, weight: float, lower: np.ndarray, upper: np.ndarray,
                 barrier: RelaxedBarrier, margin: float = 0.0):
        super().__init__(weight)
        self.lower = np.asarray(lower, dtype=float).ravel() + margin
        self.upper = np.asarray(upper, dtype=float).ravel() - margin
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

    def kernel_data(self, size: int) -> np.ndarray:
        return _box_data(self.weight, self.barrier, self.lower, self.upper)

    def check_dimensions(self, nq: int, nx: int) -> None:
        if self.n != nq - 7:
            raise ValueError(f"{self.name}: {self.n} joint limits for {nq - 7} arm joints")


class InputLimits(InputCost):
    r"""``weight * sum_i B(u_i - u_min_i) + B(u_max_i - u_i)``: velocity limits of base and arm."""

    name = "input_limits"
    kernel = input_box_kernel

    def __init__(self, weight: float, lower: np.ndarray, upper: np.ndarray, barrier: RelaxedBarrier):
        super().__init__(weight)
        self.lower = np.asarray(lower, dtype=float).ravel()
        self.upper = np.asarray(upper, dtype=float).ravel()
        if self.lower.shape != self.upper.shape or not np.all(self.lower < self.upper):
            raise ValueError(f"{self.name}: lower {self.lower.tolist()} must be below upper "
                             f"{self.upper.tolist()}, entry by entry")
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

    def kernel_data(self, size: int) -> np.ndarray:
        return _box_data(self.weight, self.barrier, self.lower, self.upper)

    def check_dimensions(self, nu: int) -> None:
        if len(self.lower) != nu:
            raise ValueError(f"{self.name}: {len(self.lower)} limits for {nu} inputs "
                             f"[v, omega, qdot_arm ({nu - 2})]")
