"""Gauss-Newton SQP whose LQ subproblems go to a QP backend (qpsolvers or a native API).

Same iteration as :class:`~wbmpc.solvers.sqp.SQPSolver` (linearise, solve, retract, optional
merit line search); only the subproblem solve differs:

1. refresh the QP transcription in place from the LQ data (sparse or condensed form) and
   validate it (shapes, finiteness, bound order) before the backend sees it; a stage-wise
   backend (HPIPM) takes the validated LQ itself;
2. solve it with the backend; a failed, raising, over-time or non-finite solve raises
   :class:`~wbmpc.errors.NoSolutionError` with the backend's status, so the MPC keeps its
   previous plan and counts the failure;
3. feedback gains for the 250 Hz affine policy from the QP's own solution: a Riccati pass on
   the same LQ data, and where hard bounds are active at the solution, the gains of the LQ with
   those bounds as equalities (:mod:`~wbmpc.solvers.active_set`). Without active bounds the
   QP's solution *is* the Riccati solution and these are its exact gains.

Each step is timed apart (:class:`LQTimes`): ``qp_s`` is the backend call alone. Each solve
also leaves :class:`QPDiagnostics` (iterations, primal residual, duality gap, the plan's bound
violation, active bounds), which the plans carry to the reports.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..errors import NoSolutionError
from .active_set import active_set_kernels
from .ocp_solver import SolverSettings
from .qp.backend import QPBackend, QPResult, duality_gap, primal_residual
from .qp.transcription import (CondensedTranscription, SparseTranscription,
                               StagewiseTranscription, validate_qp)
from .riccati import LQSolution
from .sqp import SQPSolver

__all__ = ["QPSQPSolver", "LQTimes", "QPDiagnostics"]


@dataclass
class LQTimes:
    """Wall time [s] of one LQ solve by a QP backend, by part."""

    transcription_s: float = 0.0  # refreshing and validating the QP
    qp_s: float = 0.0  # the backend call
    gains_s: float = 0.0  # the Riccati pass and the active-set gains


@dataclass
class QPDiagnostics:
    """What one QP solve returned, beyond its solution.

    Attributes:
        iterations: The backend's iterations (-1 where it does not say).
        primal_residual: ``max(|A z - b|, [G z - h]^+, bounds)`` at its solution.
        duality_gap: qpsolvers' duality gap at its primal-dual pair (nan without duals).
        bound_violation: How far the plan's steps lie outside the hard bounds (>= 0) [input /
            tangent units].
        active_inputs, active_joints: Input bounds and joint position bounds active at the
            solution.
    """

    iterations: int = -1
    primal_residual: float = float("nan")
    duality_gap: float = float("nan")
    bound_violation: float = 0.0
    active_inputs: int = 0
    active_joints: int = 0


class QPSQPSolver(SQPSolver):
    """SQP with a QP backend for the subproblems.

    Attributes:
        backend: The QP backend.
        transcription: The QP form it is given (built once, refreshed in place).
        last_result: The last :class:`~wbmpc.solvers.qp.backend.QPResult`.
        lq_times: :class:`LQTimes` of the last LQ solve.
        diagnostics: :class:`QPDiagnostics` of the last LQ solve.
    """

    supports_inequalities = True

    def __init__(self, ocp, settings: SolverSettings, backend: QPBackend):
        self.name = backend.name
        super().__init__(ocp, settings)
        self.backend = backend
        hb = ocp.hard_bounds
        self.n_bounded_joints = n_joints = len(hb.joint_lower) if hb.has_joints else 0
        N, nx, nu = ocp.horizon_steps, ocp.nx, ocp.nu
        if hasattr(backend, "configure"):
            backend.configure(N, nx, nu)
        if backend.form == "sparse":
            self.transcription = SparseTranscription(
                N, nx, nu, hb.has_inputs, n_joints,
                upper_triangular_cost=backend.upper_triangular_cost,
                bounds_as_box=backend.bounds_as_box)
        elif backend.form == "condensed":
            self.transcription = CondensedTranscription(N, nx, nu, hb.has_inputs, n_joints)
        elif backend.form == "stagewise":
            self.transcription = StagewiseTranscription(N, nx, nu, hb.has_inputs, n_joints)
        else:
            raise ValueError(f"unknown QP form {backend.form!r}; valid forms: sparse, condensed, "
                             "stagewise")
        self.last_result: QPResult | None = None
        self._active_set = active_set_kernels()
        self._active_inputs = np.zeros((N, nu), dtype=bool)
        self._active_joints = np.zeros((N, n_joints), dtype=bool)
        self.lq_times = LQTimes()
        self.diagnostics = QPDiagnostics()

    def solve_lq(self, lq) -> LQSolution:
        tic = time.perf_counter()
        qp = self.transcription.update(lq)
        stagewise = self.transcription.form == "stagewise"
        if not stagewise:
            validate_qp(qp)
        toc = time.perf_counter()
        result = self.backend.solve(qp)
        done = time.perf_counter()
        self.last_result = result
        self.lq_times = LQTimes(transcription_s=toc - tic, qp_s=done - toc)
        if not result.ok:
            self.diagnostics = QPDiagnostics(iterations=-1 if result.iterations is None else result.iterations)
            raise NoSolutionError(f"{self.name}: {result.status}: {result.message}", result.status)
        dX, dU = self.transcription.unpack(result.x)
        self.riccati.backward(lq)
        inputs, joints = self._active_inputs, self._active_joints
        violation = self._active_set.bounds(lq, dX, dU, self.n_bounded_joints, inputs, joints)
        n_active = int(inputs.sum() + joints.sum())
        gains = self.riccati.K
        if n_active:
            gains = self._active_set.gains(lq, self.riccati.P, self.riccati.K, inputs, joints)
        self.lq_times.gains_s = time.perf_counter() - done
        if stagewise:
            residual = self.transcription.primal_residual(result.x)
            gap = self.transcription.duality_gap(result.x, result.y, result.z_box)
        else:
            residual = primal_residual(qp, result.x)
            gap = duality_gap(qp, result, self.transcription.form == "sparse"
                              and self.backend.upper_triangular_cost)
        self.diagnostics = QPDiagnostics(
            iterations=-1 if result.iterations is None else int(result.iterations),
            primal_residual=residual, duality_gap=gap,
            bound_violation=violation, active_inputs=int(inputs.sum()),
            active_joints=int(joints.sum()))
        return LQSolution(dX, dU, gains, self.riccati.kff)
