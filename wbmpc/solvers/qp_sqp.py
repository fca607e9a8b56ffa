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

With hard state constraints (:mod:`wbmpc.control.constraints`) the QP carries their rows
and slacks; a row active at the solution with a zero slack is one more equality of the
active-set gains, and the diagnostics say how many rows were active, the largest slack [m]
and what the binding row keeps apart (the active row nearest in time, the one with the largest
slack where any is positive).

Each step is timed apart (:class:`LQTimes`): ``qp_s`` is the backend call alone. Each solve
also leaves :class:`QPDiagnostics` (iterations, primal residual, duality gap, the plan's bound
violation, active bounds), which the plans carry to the reports.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..control.constraints import INACTIVE
from ..errors import NoSolutionError, SolverUnavailableError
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
    active_constraints: int = 0
    max_slack: float = 0.0
    binding_constraint: str = ""


#: A state-constraint row is active when its linearised clearance is within this of zero [m].
CONSTRAINT_ACTIVE_TOLERANCE = 1e-6
#: A slack above this [m] is a constraint the QP could not satisfy.
SLACK_TOLERANCE = 1e-6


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
    supports_constraints = True

    def __init__(self, ocp, settings: SolverSettings, backend: QPBackend):
        self.name = backend.name
        super().__init__(ocp, settings)
        self.backend = backend
        hb = ocp.hard_bounds
        lq = ocp.lq
        self.n_bounded_joints = n_joints = 0 if lq.dq_lower is None else lq.dq_lower.shape[1]
        N, nx, nu = ocp.horizon_steps, ocp.nx, ocp.nu
        M = 0 if getattr(ocp, "constraints", None) is None else ocp.constraints.size
        if M and not getattr(backend, "state_constraints", True):
            raise SolverUnavailableError(
                f"QP backend {backend.name!r} does not take state constraints (hard collision "
                "constraints); see `wbmpc solvers` for the ones that do")
        self.n_constraint_rows = M
        if hasattr(backend, "configure"):
            backend.configure(N, nx, nu)
        if backend.form == "sparse":
            self.transcription = SparseTranscription(
                N, nx, nu, hb.has_inputs, n_joints,
                upper_triangular_cost=backend.upper_triangular_cost,
                bounds_as_box=backend.bounds_as_box, n_constraint_rows=M)
        elif backend.form == "condensed":
            self.transcription = CondensedTranscription(N, nx, nu, hb.has_inputs, n_joints, M)
        elif backend.form == "stagewise":
            self.transcription = StagewiseTranscription(N, nx, nu, hb.has_inputs, n_joints, M)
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
        trust = getattr(self.ocp, "trust_region_active", None)
        if trust is not None:  # a step at the trust region is free to move with the state
            joints &= ~trust[1:]
        n_active = int(inputs.sum() + joints.sum())
        gains = self.riccati.K
        rows, n_rows, max_slack, binding = {}, 0, 0.0, ""
        if self.n_constraint_rows:
            rows, n_rows, max_slack, binding, excess = self._constraint_rows(
                lq, dX, dU, self.transcription.slacks(result.x), self.ocp.constraints.node_rows)
            violation = max(violation, excess)
        if rows:
            gains = self._active_set.gains(lq, self.riccati.P, self.riccati.K, inputs, joints,
                                           state_rows=rows)
        elif n_active:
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
            active_joints=int(joints.sum()), active_constraints=n_rows, max_slack=max_slack,
            binding_constraint=binding)
        return LQSolution(dX, dU, gains, self.riccati.kff)

    @staticmethod
    def _constraint_rows(lq, dX: np.ndarray, dU: np.ndarray, slacks: np.ndarray, node_rows: int):
        """The state-constraint rows at a QP solution: ``(rows for the gains {k: (m, nx)}
        (node rows active with a zero slack, on node k + 1; the midpoint rows are left to the
        node rows around them), active rows, largest slack [m], binding row's label, largest
        violation of a row by the steps and slacks [m])``."""
        C, low = lq.C, lq.c_low
        value = np.einsum("kmi,ki->km", C, dX) + slacks - low  # >= 0 where the row holds
        value[:-1] += np.einsum("kmi,ki->km", lq.Cu[:-1], dU)
        used = low > -0.5 * INACTIVE  # the rows that carry a clearance
        active = used & (value <= CONSTRAINT_ACTIVE_TOLERANCE)
        excess = float(np.maximum(-value[used], 0.0).max(initial=0.0))
        max_slack = float(np.where(used, slacks, 0.0).max(initial=0.0))
        binding = ""
        if max_slack > SLACK_TOLERANCE:
            k, m = np.unravel_index(int(np.argmax(np.where(used, slacks, -1.0))), slacks.shape)
            binding = lq.constraint_labels[k][m]
        elif active.any():
            k, m = np.argwhere(active)[0]
            binding = lq.constraint_labels[k][m]
        hard = active & (slacks <= SLACK_TOLERANCE)
        hard[:, node_rows:] = False
        hard[0] = False
        rows = {int(k) - 1: C[k, hard[k]] for k in np.flatnonzero(hard.any(axis=1))}
        return rows, int(active.sum()), max_slack, binding, excess
