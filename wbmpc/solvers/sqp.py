"""Multiple-shooting Gauss-Newton SQP with a merit line search (or real-time iterations).

Each iteration linearises the OCP at the current guess (:meth:`OptimalControlProblem.linearize`),
solves the LQ subproblem exactly with the built-in Riccati recursion,
and steps ``X_k <- X_k (+) alpha dX_k``, ``U_k <- U_k + alpha dU_k``. With the line search,
alpha halves until the l1 merit ``phi = J + nu * sum_k |c_k|_1`` decreases sufficiently
(Armijo on its directional derivative ``q^T dX + r^T dU - nu |c|_1``); ``nu`` is kept above the
largest dynamics multiplier ``lambda_{k+1} = P_{k+1} dX_{k+1} + p_{k+1}``. With
``max_iterations=1`` and no line search this is the real-time iteration of Diehl et al.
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
from ..model.lie import normalize_base_quaternion
from ..model.lie_kernels import retract_kernel
from .ocp_solver import OCPSolver, SolverSettings, SolveTimes
from .riccati import LQSolution, RiccatiSolver

__all__ = ["SQPSolver", "SQPKernels", "sqp_kernels"]


@kernel
def _take_step(X, U, dX, dU, K, X_new, U_new, gains):
    """The full step of a compiled iteration in one pass: ``X_new = X (+) dX`` (quaternions
    renormalised), ``U_new = U + dU``, ``gains = K``; returns :func:`_step_summary` of it."""
    retract_kernel(X, dX, 1.0, X_new)
    for k in range(U.shape[0]):
        for i in range(U.shape[1]):
            U_new[k, i] = U[k, i] + dU[k, i]
            for j in range(K.shape[2]):
                gains[k, i, j] = K[k, i, j]
    return _step_summary(dX, dU, X_new, U_new)


@kernel
def _step_summary(dX, dU, X, U):
    """``(max|dU|, max|dX|, all of X and U finite)`` in one pass."""
    du = 0.0
    for v in dU.ravel():
        du = max(du, abs(v))
    dx = 0.0
    for v in dX.ravel():
        dx = max(dx, abs(v))
    finite = True
    for v in X.ravel():
        finite = finite and math.isfinite(v)
    for v in U.ravel():
        finite = finite and math.isfinite(v)
    return du, dx, finite


def _reference_step_summary(dX, dU, X, U):
    """The reference implementation of :func:`_step_summary`."""
    return (float(np.abs(dU).max(initial=0.0)), float(np.abs(dX).max(initial=0.0)),
            bool(np.all(np.isfinite(U)) and np.all(np.isfinite(X))))


def _reference_retract(model: pin.Model, X, dX, alpha, out):
    """The reference implementation of :func:`~wbmpc.model.lie_kernels.retract_kernel`:
    ``out[k] = X[k] (+) alpha dX[k]``, quaternions renormalised (pinocchio)."""
    for k in range(len(X)):
        out[k] = normalize_base_quaternion(pin.integrate(model, X[k], alpha * dX[k]))


def _reference_take_step(model: pin.Model, X, U, dX, dU, K, X_new, U_new, gains):
    """The reference implementation of :func:`_take_step`."""
    _reference_retract(model, X, dX, 1.0, X_new)
    U_new[:] = U + dU
    gains[:] = K
    return _reference_step_summary(dX, dU, X_new, U_new)


class SQPKernels(NamedTuple):
    """The SQP's array operations, one signature for both implementations:
    ``retract(X, dX, alpha, out)``, ``take_step(X, U, dX, dU, K, X_new, U_new, gains) ->
    summary`` and ``step_summary(dX, dU, X, U) -> (max|dU|, max|dX|, finite)``."""

    retract: Callable
    take_step: Callable
    step_summary: Callable


def sqp_kernels(model: pin.Model) -> SQPKernels:
    """The :class:`SQPKernels` chosen by :func:`wbmpc.jit.implementation`."""
    return choose(SQPKernels(retract_kernel, _take_step, _step_summary),
                  SQPKernels(partial(_reference_retract, model), partial(_reference_take_step, model),
                             _reference_step_summary))


class SQPSolver(OCPSolver):
    """Gauss-Newton SQP whose LQ subproblems are solved by the Riccati recursion.

    A subclass that solves the LQ subproblem otherwise overrides :meth:`solve_lq` (the QP
    backends do, :class:`~wbmpc.solvers.qp_sqp.QPSQPSolver`).

    Attributes:
        riccati: The Riccati recursion (the LQ solve, and the affine policy's gains).
    """

    name = "riccati"
    description = "Gauss-Newton SQP, LQ subproblems by the built-in Riccati recursion"

    def __init__(self, ocp, settings: SolverSettings = SolverSettings()):
        super().__init__(ocp, settings)
        self.riccati = RiccatiSolver(ocp.horizon_steps, ocp.nx, ocp.nu)
        self._kernels = sqp_kernels(ocp.robot.model)
        self._merit_weight = 1.0

    def solve_lq(self, lq) -> LQSolution:
        """Solve the LQ subproblem ``lq`` (:class:`~wbmpc.control.LQProblem`): the steps and
        the feedback gains. Raises :class:`~wbmpc.errors.NoSolutionError` if it cannot."""
        return self.riccati.solve(lq)

    def _retract(self, X, dX, alpha):
        out = np.empty_like(X)
        self._kernels.retract(X, dX, alpha, out)
        return out

    def _full_step(self, X, U, sol, gains):
        """``(X (+) dX, U + dU, step summary)``, the gains copied into ``gains``."""
        X_new, U_new = np.empty_like(X), np.empty_like(U)
        return X_new, U_new, self._kernels.take_step(X, U, sol.dX, sol.dU, sol.K, X_new, U_new, gains)

    def _step_summary(self, sol, X_new, U_new):
        """``(max|dU|, max|dX|, all of X_new and U_new finite)``."""
        return self._kernels.step_summary(sol.dX, sol.dU, X_new, U_new)

    def solve(self, x0, X, U):
        ocp, settings = self.ocp, self.settings
        X = np.array(X, dtype=float)
        U = np.array(U, dtype=float)
        times = SolveTimes()
        status, step_norm, cost, defect = "max_iterations", float("nan"), float("nan"), float("nan")
        gains = np.zeros((ocp.horizon_steps, ocp.nu, ocp.nx))
        iterations = 0
        for iterations in range(1, settings.max_iterations + 1):
            tic = time.perf_counter()
            lq = ocp.linearize(X, U, x0)
            toc = time.perf_counter()
            times.linearize_s += toc - tic
            try:
                sol = self.solve_lq(lq)
            except NoSolutionError as err:
                elapsed = time.perf_counter() - toc
                times.solve_s += elapsed
                self._add_lq_times(times, elapsed)
                return self.make_plan(X, U, gains, err.status, iterations, times,
                                  cost=lq.cost, defect_norm=lq.defect_norm, **self._lq_diagnostics())
            self._add_lq_times(times, time.perf_counter() - toc)
            cost, defect = lq.cost, lq.defect_norm
            alpha = 1.0
            if settings.line_search:
                gains[:] = sol.K
                alpha, X_new, U_new, cost, defect = self._line_search(lq, sol, X, U)
                du, dx, finite = self._step_summary(sol, X_new, U_new)
            else:
                X_new, U_new, (du, dx, finite) = self._full_step(X, U, sol, gains)
            step_norm, dx_norm = alpha * du, alpha * dx
            X, U = X_new, U_new
            times.solve_s += time.perf_counter() - toc
            if not finite:
                return self.make_plan(X, U, gains, "non_finite", iterations, times)
            if max(step_norm, dx_norm) < settings.tolerance and lq.defect_norm < settings.tolerance:
                status = "solved"
                break
        return self.make_plan(X, U, gains, status, iterations, times,
                          cost=cost, defect_norm=defect, step_norm=step_norm, **self._lq_diagnostics())

    def _add_lq_times(self, times: SolveTimes, elapsed: float) -> None:
        """Book one LQ solve of ``elapsed`` seconds: all of it the LQ solve (Riccati); a QP
        solver books its parts (see :class:`~wbmpc.solvers.qp_sqp.LQTimes`)."""
        parts = getattr(self, "lq_times", None)
        if parts is None:
            times.qp_s += elapsed
            return
        times.qp_s += parts.qp_s
        times.gains_s += parts.gains_s
        times.transcription_s += parts.transcription_s

    def _lq_diagnostics(self) -> dict:
        """The plan fields of the last QP solve (none for the Riccati solver)."""
        d = getattr(self, "diagnostics", None)
        if d is None:
            return {}
        return {"qp_iterations": d.iterations, "primal_residual": d.primal_residual,
                "duality_gap": d.duality_gap, "bound_violation": d.bound_violation,
                "active_inputs": d.active_inputs, "active_joints": d.active_joints,
                "active_constraints": d.active_constraints, "max_slack": d.max_slack,
                "binding_constraint": d.binding_constraint}

    def _line_search(self, lq, sol, X, U):
        ocp, settings = self.ocp, self.settings
        lam = np.einsum("kij,kj->ki", self.riccati.P[1:], sol.dX[1:]) + self.riccati.p[1:]
        self._merit_weight = max(self._merit_weight, 1.5 * float(np.abs(lam).max(initial=0.0)))
        nu = self._merit_weight
        infeas0 = float(np.abs(lq.c).sum())
        merit0 = lq.cost + nu * infeas0
        slope = float(np.einsum("ki,ki->", lq.q, sol.dX) + np.einsum("ki,ki->", lq.r, sol.dU)) - nu * infeas0
        alpha = 1.0
        for _ in range(settings.max_line_search_steps):
            X_try = self._retract(X, sol.dX, alpha)
            U_try = U + alpha * sol.dU
            cost = ocp.cost(X_try, U_try)
            defects = ocp.defects(X_try, U_try)
            merit = cost + nu * float(np.abs(defects).sum())
            if merit <= merit0 + settings.armijo * alpha * min(slope, 0.0):
                return alpha, X_try, U_try, cost, float(np.abs(defects).max())
            alpha *= 0.5
        # no sufficient decrease: keep the smallest step (a tiny move along a descent direction)
        return alpha, X_try, U_try, cost, float(np.abs(defects).max())
