"""Receding-horizon loop: warm-started replanning of the whole-body OCP.

The controller does not know how the OCP is solved: it receives a :class:`PlanSolver`, anything
with ``solve(x0, X, U) -> Plan`` (every solver of :mod:`wbmpc.solvers` is one).
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

import numpy as np
import pinocchio as pin

from ..jit import kernel
from ..model.lie_kernels import config_interpolate
from .affine_policy import AffinePolicy
from .ocp import OptimalControlProblem
from .plan import Plan

__all__ = ["PlanSolver", "ModelPredictiveController"]


@kernel
def _shift_kernel(states, inputs, offset, X, U):
    """Compiled :meth:`ModelPredictiveController.shifted_guess` (``offset`` in stages)."""
    N, nq, nu = inputs.shape[0], states.shape[1], inputs.shape[1]
    scratch = np.empty(nq - 1)
    for k in range(N + 1):
        s = offset + k
        j = math.floor(s)
        if j >= N or j < 0:
            src = N if j >= N else 0
            for i in range(nq):
                X[k, i] = states[src, i]
        else:
            config_interpolate(states[j], states[j + 1], s - j, X[k], scratch)
    for k in range(N):
        src = min(max(int(math.floor(offset + k + 1e-9)), 0), N - 1)
        for i in range(nu):
            U[k, i] = inputs[src, i]


@runtime_checkable
class PlanSolver(Protocol):
    """What the MPC needs of a solver: improve a guess into a :class:`~wbmpc.control.plan.Plan`."""

    def solve(self, x0: np.ndarray, X: np.ndarray, U: np.ndarray) -> Plan:
        """Solve from initial state x0 (nq,), starting at the guess X (N+1, nq), U (N, nu)."""
        ...


class ModelPredictiveController:
    """Replans from the latest state, warm-started from the previous plan shifted in time.

    Attributes:
        ocp: The optimal control problem (its horizon is moved to each update's time).
        solver: Iterates on the OCP (one real-time iteration per update by default).
        initial_solver: Solver used for the very first plan (run to convergence).
        plan: The latest plan that succeeded.
        failures: Number of updates whose solve failed (the previous plan was kept).
    """

    def __init__(self, ocp: OptimalControlProblem, solver: PlanSolver,
                 initial_solver: PlanSolver | None = None):
        self.ocp = ocp
        self.solver = solver
        self.initial_solver = initial_solver or solver
        self.plan: Plan | None = None
        self.failures = 0

    def reset(self, t0: float, x0: np.ndarray) -> Plan:
        """First plan from rest: zero inputs, states held at x0."""
        ocp = self.ocp
        ocp.set_time(t0)
        U = np.zeros((ocp.horizon_steps, ocp.nu))
        X = np.repeat(np.asarray(x0, float)[None, :], ocp.horizon_steps + 1, axis=0)
        plan = self.initial_solver.solve(x0, X, U)
        self.failures = 0
        self.plan = plan
        return plan

    def shifted_guess(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The previous plan resampled on the horizon starting at t [s]."""
        plan, ocp = self.plan, self.ocp
        N, model = ocp.horizon_steps, ocp.model.model
        if ocp.compiled:
            X = np.empty((N + 1, plan.states.shape[1]))
            U = np.empty((N, plan.inputs.shape[1]))
            _shift_kernel(plan.states, plan.inputs, (t - plan.t0) / plan.dt, X, U)
            return X, U
        position = (t - plan.t0) / plan.dt + np.arange(N + 1)
        X = np.empty((N + 1, plan.states.shape[1]))
        for k, s in enumerate(position):
            j = int(np.floor(s))
            if j >= N:
                X[k] = plan.states[N]
            elif j < 0:
                X[k] = plan.states[0]
            else:
                X[k] = pin.interpolate(model, plan.states[j], plan.states[j + 1], s - j)
        index = np.clip(np.floor(position[:N] + 1e-9).astype(int), 0, N - 1)
        U = plan.inputs[index].copy()
        return X, U

    def affine_policy(self, plan: Plan | None = None) -> AffinePolicy:
        """The affine policy of ``plan`` (default: the latest), clipped to hard input bounds."""
        hard = self.ocp.hard_bounds
        return AffinePolicy(self.ocp.model, plan or self.plan, hard.input_lower, hard.input_upper)

    def update(self, t: float, x: np.ndarray) -> Plan:
        """Replan at time t [s] from state x; on failure keep the previous plan."""
        X, U = self.shifted_guess(t)
        self.ocp.set_time(t)
        plan = self.solver.solve(x, X, U)
        if plan.ok:
            self.plan = plan
        else:
            self.failures += 1
        return plan
