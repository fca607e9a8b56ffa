"""Gauss-Newton SQP whose LQ subproblems go to a QP backend (qpsolvers or a native API).

Same iteration as :class:`~wbmpc.solvers.sqp.SQPSolver` (linearise, solve, retract, optional
merit line search); only the subproblem solve differs:

1. refresh the QP transcription in place from the LQ data (sparse or condensed form),
2. validate it (shapes, finiteness, bound order) before the backend sees it,
3. solve it with the backend; a failed, raising, over-time or non-finite solve raises
   :class:`~wbmpc.errors.NoSolutionError` with the backend's status, so the MPC keeps its
   previous plan and counts the failure,
4. feedback gains for the 250 Hz affine policy: a Riccati backward pass on the same LQ data.
   Without hard limits the QP's solution *is* the Riccati solution, so these are its exact
   gains; with hard limits they are the gains of the unconstrained LQ (the policy then clips
   its output to the hard input bounds).
"""

from __future__ import annotations

from ..errors import NoSolutionError
from .ocp_solver import SolverSettings
from .qp.backends import QPBackend, QPResult
from .qp.transcription import CondensedTranscription, SparseTranscription, validate_qp
from .riccati import LQSolution
from .sqp import SQPSolver

__all__ = ["QPSQPSolver"]


class QPSQPSolver(SQPSolver):
    """SQP with a QP backend for the subproblems.

    Attributes:
        backend: The QP backend.
        transcription: The QP form it is given (built once, refreshed in place).
        last_result: The last :class:`~wbmpc.solvers.qp.backends.QPResult`.
    """

    supports_inequalities = True

    def __init__(self, ocp, settings: SolverSettings, backend: QPBackend):
        self.name = backend.name
        super().__init__(ocp, settings)
        self.backend = backend
        hb = ocp.hard_bounds
        n_joints = len(hb.joint_lower) if hb.has_joints else 0
        N, nx, nu = ocp.horizon_steps, ocp.nx, ocp.nu
        if backend.form == "sparse":
            self.transcription = SparseTranscription(
                N, nx, nu, hb.has_inputs, n_joints,
                upper_triangular_cost=backend.upper_triangular_cost,
                bounds_as_box=backend.bounds_as_box)
        elif backend.form == "condensed":
            self.transcription = CondensedTranscription(N, nx, nu, hb.has_inputs, n_joints)
        else:
            raise ValueError(f"unknown QP form {backend.form!r}; valid forms: sparse, condensed")
        self.last_result: QPResult | None = None

    def _solve_lq(self, lq) -> LQSolution:
        self.riccati.backward(lq)
        qp = self.transcription.update(lq)
        validate_qp(qp)
        result = self.backend.solve(qp)
        self.last_result = result
        if not result.ok:
            raise NoSolutionError(f"{self.name}: {result.status}: {result.message}", result.status)
        dX, dU = self.transcription.unpack(result.x)
        return LQSolution(dX, dU, self.riccati.K, self.riccati.kff)
