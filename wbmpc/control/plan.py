"""The result of one MPC solve: an optimal trajectory with its affine feedback."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Plan"]


@dataclass
class Plan:
    """State/input trajectories, feedback gains and solver diagnostics.

    Attributes:
        t0: Time of the first node [s].
        dt: Stage duration [s].
        states: (N+1, nq) configurations.
        inputs: (N, nu) zero-order-hold inputs.
        gains: (N, nu, nx) feedback gains K_k of ``u = u_k + K_k (x (-) x_k)``.
        status: ``"solved"`` (converged), ``"max_iterations"`` (iteration budget used, the
            normal case of a real-time iteration) or a failure status.
        iterations: Number of (SQP / SLQ) iterations taken.
        cost: Nonlinear cost at the returned trajectory.
        defect_norm: Max-norm of the shooting defects at the returned trajectory.
        step_norm: Max-norm of the last accepted input step.
        linearize_s, solve_s: Wall time [s] spent building LQ subproblems and solving them
            (including line searches and rollouts).
        qp_s: Part of ``solve_s`` [s] spent solving the LQ subproblems themselves: the
            Riccati pass of the built-in solvers; for a QP backend, the backend call alone.
        gains_s: For a QP backend, the part of ``solve_s`` [s] spent on the policy's gains
            (Riccati pass and active-set gains).
        transcription_s: For a QP backend, the part [s] spent refreshing and validating the QP.
        qp_iterations: The QP backend's iterations in the last QP solve (-1: not reported).
        primal_residual, duality_gap: Of the last QP solution (nan: not a QP backend, or no
            multipliers).
        bound_violation: How far the last QP's steps lie outside the hard bounds (>= 0).
        active_inputs, active_joints: Input and joint position bounds active at the last QP
            solution.
        active_constraints: Hard state-constraint rows (collision clearances) active at the
            last QP solution.
        max_slack: The largest slack of those rows [m] (> 0: the QP could not keep a clearance).
        binding_constraint: What the binding row keeps apart, e.g. ``"FOREARM / board"``
            ('' when no row is active).
        backend: Name of the solver / LQ backend that produced the plan.
    """

    t0: float
    dt: float
    states: np.ndarray
    inputs: np.ndarray
    gains: np.ndarray
    status: str = "solved"
    iterations: int = 0
    cost: float = float("nan")
    defect_norm: float = 0.0
    step_norm: float = float("nan")
    linearize_s: float = 0.0
    solve_s: float = 0.0
    qp_s: float = 0.0
    gains_s: float = 0.0
    transcription_s: float = 0.0
    qp_iterations: int = -1
    primal_residual: float = float("nan")
    duality_gap: float = float("nan")
    bound_violation: float = 0.0
    active_inputs: int = 0
    active_joints: int = 0
    active_constraints: int = 0
    max_slack: float = 0.0
    binding_constraint: str = ""
    backend: str = ""

    @property
    def horizon_steps(self) -> int:
        return self.inputs.shape[0]

    @property
    def ok(self) -> bool:
        return self.status in ("solved", "max_iterations")

    def stage_index(self, t: float) -> int:
        """Stage holding time t [s], clipped to the horizon."""
        k = int(np.floor((t - self.t0) / self.dt + 1e-9))
        return min(max(k, 0), self.horizon_steps - 1)
