"""Receding-horizon loop: warm-started replanning of the whole-body OCP.

The controller does not know how the OCP is solved: it receives a :class:`PlanSolver`, anything
with ``solve(x0, X, U) -> Plan`` (every solver of :mod:`wbmpc.solvers` is one).
"""

from __future__ import annotations

import math
from functools import partial
from typing import Protocol, runtime_checkable

import numpy as np
import pinocchio as pin

from ..costs import CostSum, EndEffectorTracking
from ..jit import choose, kernel
from ..model.lie_kernels import config_interpolate
from .affine_policy import AffinePolicy
from .ocp import OptimalControlProblem
from .plan import Plan

__all__ = ["PlanSolver", "ModelPredictiveController", "check_state"]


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


def _reference_shift(model: pin.Model, states, inputs, offset, X, U) -> None:
    """The reference implementation of :func:`_shift_kernel` (pinocchio's ``interpolate``)."""
    N = inputs.shape[0]
    position = offset + np.arange(N + 1)
    for k, s in enumerate(position):
        j = int(np.floor(s))
        if j >= N:
            X[k] = states[N]
        elif j < 0:
            X[k] = states[0]
        else:
            X[k] = pin.interpolate(model, states[j], states[j + 1], s - j)
    index = np.clip(np.floor(position[:N] + 1e-9).astype(int), 0, N - 1)
    U[:] = inputs[index]


@runtime_checkable
class PlanSolver(Protocol):
    """What the MPC needs of a solver: improve a guess into a :class:`~wbmpc.control.plan.Plan`."""

    def solve(self, x0: np.ndarray, X: np.ndarray, U: np.ndarray) -> Plan:
        """Solve from initial state x0 (nq,), starting at the guess X (N+1, nq), U (N, nu)."""
        ...


def check_state(x: np.ndarray, nq: int, what: str = "state") -> np.ndarray:
    """``x`` as a float array of a configuration ``[base xyz, quaternion xyzw, arm q]``.

    Raises:
        ValueError: the size is not ``nq``, a value is not finite, or the quaternion is not of
            unit length (to 1e-6): the message says which.
    """
    x = np.asarray(x, dtype=float)
    if x.shape != (nq,):
        raise ValueError(f"{what}: a configuration has {nq} values [base xyz (3), quaternion "
                         f"xyzw (4), arm ({nq - 7})], got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{what}: not finite: {x.tolist()}")
    norm = float(np.linalg.norm(x[3:7]))
    if abs(norm - 1.0) > 1e-6:
        raise ValueError(f"{what}: the base quaternion x[3:7] = {x[3:7].tolist()} has norm "
                         f"{norm:.6g}, not 1")
    return x


class ModelPredictiveController:
    """Replans from the latest state, warm-started from the previous plan shifted in time.

    Build one from objects (an :class:`~wbmpc.control.ocp.OptimalControlProblem` and its
    solvers), or with :func:`wbmpc.make_mpc` / :func:`wbmpc.paper_mpc`, which pick the
    solvers by name.

    Attributes:
        ocp: The optimal control problem (its horizon is moved to each update's time).
        solver: Iterates on the OCP (one real-time iteration per update by default).
        initial_solver: Solver used for the very first plan (run to convergence).
        rate_hz: Replanning rate [Hz] (the paper: 100).
        policy_rate_hz: Rate [Hz] at which the affine policy of the latest plan is evaluated
            (the paper: 250).
        plan: The latest plan that succeeded (None before :meth:`reset`).
        failures: Number of updates whose solve failed (the previous plan was kept).
    """

    def __init__(self, ocp: OptimalControlProblem, solver: PlanSolver,
                 initial_solver: PlanSolver | None = None, rate_hz: float = 100.0,
                 policy_rate_hz: float = 250.0):
        for name, value in (("solver", solver), ("initial_solver", initial_solver)):
            if value is not None and not isinstance(value, PlanSolver):
                raise TypeError(f"{name} must have solve(x0, X, U) -> Plan, got {type(value).__name__}")
        if not (rate_hz > 0 and policy_rate_hz >= rate_hz):
            raise ValueError(f"rates must satisfy 0 < rate_hz <= policy_rate_hz, got {rate_hz} "
                             f"and {policy_rate_hz} Hz")
        self.ocp = ocp
        self.solver = solver
        self.initial_solver = initial_solver or solver
        self.rate_hz = float(rate_hz)
        self.policy_rate_hz = float(policy_rate_hz)
        self.plan: Plan | None = None
        self.failures = 0
        self._shift = choose(_shift_kernel, partial(_reference_shift, ocp.robot.model))

    @property
    def costs(self) -> CostSum:
        """The OCP's cost terms, by name (``mpc.costs["end_effector"].weight = 20``,
        ``mpc.costs.add(...)``)."""
        return self.ocp.costs

    @property
    def robot(self):
        return self.ocp.robot

    @property
    def reference(self):
        """The reference of the end-effector tracking term (the term named ``end_effector``,
        else the first one), or None."""
        costs = self.ocp.costs
        terms = ([costs["end_effector"]] if "end_effector" in costs else []) + costs.state_terms
        for term in terms:
            if isinstance(term, EndEffectorTracking):
                return term.reference
        return None

    def reset(self, t0: float, x0: np.ndarray) -> Plan:
        """First plan from rest at time t0 [s] and state x0 (nq,): zero inputs, states held
        at x0, solved by the initial solver.

        Raises:
            ValueError: x0 is not a configuration of the robot (see :func:`check_state`).
        """
        ocp = self.ocp
        x0 = check_state(x0, ocp.robot.nq, "x0")
        ocp.set_time(t0)
        U = np.zeros((ocp.horizon_steps, ocp.nu))
        X = np.repeat(x0[None, :], ocp.horizon_steps + 1, axis=0)
        plan = self.initial_solver.solve(x0, X, U)
        self.failures = 0
        self.plan = plan
        return plan

    def shifted_guess(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The previous plan resampled on the horizon starting at t [s]."""
        plan = self._require_plan()
        N = self.ocp.horizon_steps
        X = np.empty((N + 1, plan.states.shape[1]))
        U = np.empty((N, plan.inputs.shape[1]))
        self._shift(plan.states, plan.inputs, (t - plan.t0) / plan.dt, X, U)
        return X, U

    def affine_policy(self, plan: Plan | None = None) -> AffinePolicy:
        """The affine policy of ``plan`` (default: the latest), clipped to hard input bounds."""
        hard = self.ocp.hard_bounds
        return AffinePolicy(self.ocp.model, plan or self._require_plan(), hard.input_lower,
                            hard.input_upper)

    def update(self, t: float, x: np.ndarray) -> Plan:
        """Replan at time t [s] from state x; on failure keep the previous plan."""
        self._require_plan()
        X, U = self.shifted_guess(t)
        self.ocp.set_time(t)
        plan = self.solver.solve(x, X, U)
        if plan.ok:
            self.plan = plan
        else:
            self.failures += 1
        return plan

    def _require_plan(self) -> Plan:
        if self.plan is None:
            raise RuntimeError("the controller has no plan yet: call reset(t0, x0) first")
        return self.plan
