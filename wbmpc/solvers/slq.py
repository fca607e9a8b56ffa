"""Sequential linear-quadratic (SLQ / iLQR) solver, the paper's choice (OCS2).

Single shooting: the guess is always a rollout of the model from x0. Each iteration
linearises around it (defects are zero), runs the Riccati backward pass, and rolls out the
nonlinear model under the affine update ``u_k = U_k + alpha k_k + K_k (x_k (-) X_k)``;
alpha halves until the cost decreases (Armijo on the predicted decrease ``alpha * sum q_u^T k``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from functools import partial
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ..errors import NoSolutionError
from ..jit import choose, kernel
from ..model.kinematic_model import step_kernel
from ..model.lie_kernels import config_difference
from .ocp_solver import OCPSolver, SolverSettings, SolveTimes
from .riccati import RiccatiSolver

__all__ = ["SLQSolver", "SLQKernels"]


@kernel
def _rollout_policy_kernel(x0, X, U, K, kff, alpha, dt, world, X_new, U_new):
    """Compiled :meth:`SLQSolver._rollout_policy`."""
    d = np.empty(X.shape[1] - 1)
    for i in range(x0.shape[0]):
        X_new[0, i] = x0[i]
    for k in range(U.shape[0]):
        config_difference(X[k], X_new[k], d)
        for i in range(U.shape[1]):
            acc = U[k, i] + alpha * kff[k, i]
            for j in range(d.shape[0]):
                acc += K[k, i, j] * d[j]
            U_new[k, i] = acc
        step_kernel(X_new[k], U_new[k], dt, world, X_new[k + 1])


@kernel
def _predicted_slope(r, B, p, kff):
    """``sum_k (r_k + B_k^T p_{k+1})^T k_k``: the cost's first-order change along the
    feedforward (the loops of the reference's two einsums, summed in their order)."""
    slope = 0.0
    for k in range(r.shape[0]):
        for j in range(r.shape[1]):
            acc = 0.0
            for i in range(B.shape[1]):
                acc += B[k, i, j] * p[k + 1, i]
            slope += (r[k, j] + acc) * kff[k, j]
    return slope


@kernel
def _accepted_step(U_try, U, X_try):
    """``(max |U_try - U|, all of X_try and U_try finite)`` in one pass."""
    step = 0.0
    finite = True
    for k in range(U.shape[0]):
        for i in range(U.shape[1]):
            step = max(step, abs(U_try[k, i] - U[k, i]))
            finite = finite and math.isfinite(U_try[k, i])
    for v in X_try.ravel():
        finite = finite and math.isfinite(v)
    return step, finite


def _reference_rollout_policy(model: pin.Model, step, x0, X, U, K, kff, alpha, dt, world, X_new,
                              U_new):
    """The reference implementation of :func:`_rollout_policy_kernel` (pinocchio; ``step``:
    the model's step kernel)."""
    X_new[0] = x0
    for k in range(U.shape[0]):
        U_new[k] = U[k] + alpha * kff[k] + K[k] @ pin.difference(model, X[k], X_new[k])
        step(X_new[k], U_new[k], dt, world, X_new[k + 1])


def _reference_predicted_slope(r, B, p, kff):
    """The reference implementation of :func:`_predicted_slope`."""
    qu = r + np.einsum("kij,ki->kj", B, p[1:])
    return float(np.einsum("ki,ki->", qu, kff))


def _reference_accepted_step(U_try, U, X_try):
    """The reference implementation of :func:`_accepted_step`."""
    return (float(np.abs(U_try - U).max(initial=0.0)),
            bool(np.all(np.isfinite(U_try)) and np.all(np.isfinite(X_try))))


class SLQKernels(NamedTuple):
    """The SLQ's array operations, one signature for both implementations:
    ``rollout_policy(x0, X, U, K, kff, alpha, dt, world, X_new, U_new)``,
    ``predicted_slope(r, B, p, kff) -> float`` and
    ``accepted_step(U_try, U, X_try) -> (max |U_try - U|, finite)``."""

    rollout_policy: Callable
    predicted_slope: Callable
    accepted_step: Callable


class SLQSolver(OCPSolver):
    """SLQ with a backtracking line search on the nonlinear rollout."""

    name = "slq"
    description = "the paper's SLQ (single shooting, Riccati backward pass, rollout line search)"

    def __init__(self, ocp, settings: SolverSettings = SolverSettings()):
        super().__init__(ocp, settings)
        self.riccati = RiccatiSolver(ocp.horizon_steps, ocp.nx, ocp.nu)
        model = ocp.robot.model
        self._kernels = choose(
            SLQKernels(_rollout_policy_kernel, _predicted_slope, _accepted_step),
            SLQKernels(partial(_reference_rollout_policy, model, ocp.model.kernels.step),
                       _reference_predicted_slope, _reference_accepted_step))

    def _rollout_policy(self, x0, X, U, K, kff, alpha):
        ocp = self.ocp
        X_new = np.empty_like(X)
        U_new = np.empty_like(U)
        self._kernels.rollout_policy(np.asarray(x0, float), X, U, K, kff, alpha, ocp.dt,
                                     ocp.model.world, X_new, U_new)
        return X_new, U_new

    def solve(self, x0, X, U):
        ocp, settings = self.ocp, self.settings
        U = np.array(U, dtype=float)
        tic = time.perf_counter()
        X = ocp.rollout(x0, U)
        times = SolveTimes(solve_s=time.perf_counter() - tic)
        status, step_norm, cost = "max_iterations", float("nan"), float("nan")
        gains = np.zeros((ocp.horizon_steps, ocp.nu, ocp.nx))
        iterations = 0
        for iterations in range(1, settings.max_iterations + 1):
            tic = time.perf_counter()
            lq = ocp.linearize(X, U, x0)
            toc = time.perf_counter()
            times.linearize_s += toc - tic
            try:
                self.riccati.backward(lq)
            except NoSolutionError as err:
                elapsed = time.perf_counter() - toc
                times.solve_s += elapsed
                times.qp_s += elapsed
                return self.make_plan(X, U, gains, err.status, iterations, times, cost=lq.cost)
            times.qp_s += time.perf_counter() - toc
            K, kff = self.riccati.K, self.riccati.kff
            gains[:] = K
            # predicted first-order decrease of the cost along the feedforward
            slope = self._kernels.predicted_slope(lq.r, lq.B, self.riccati.p, kff)
            alpha, accepted = 1.0, False
            for _ in range(settings.max_line_search_steps):
                X_try, U_try = self._rollout_policy(x0, X, U, K, kff, alpha)
                cost = ocp.cost(X_try, U_try)
                if cost <= lq.cost + settings.armijo * alpha * min(slope, 0.0):
                    accepted = True
                    break
                alpha *= 0.5
            if accepted:
                step_norm, finite = self._kernels.accepted_step(U_try, U, X_try)
                X, U = X_try, U_try
            else:
                cost, step_norm = lq.cost, 0.0
                finite = bool(np.all(np.isfinite(U)) and np.all(np.isfinite(X)))
            times.solve_s += time.perf_counter() - toc
            if not finite:
                return self.make_plan(X, U, gains, "non_finite", iterations, times)
            if step_norm < settings.tolerance:
                status = "solved"
                break
        return self.make_plan(X, U, gains, status, iterations, times,
                              cost=cost, defect_norm=0.0, step_norm=step_norm)
