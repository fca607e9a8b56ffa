"""The optimal control problem of the MPC and its linear-quadratic approximation.

Discretisation of paper eq. (3) with N stages of ``dt = T / N`` [s] and zero-order-hold inputs:

    J = sum_{k<N} dt * (L_x(x_k, t_k) + L_u(u_k)) + dt * w_N * L_x(x_N, t_N),
    x_{k+1} = F(x_k, u_k)        (exact integration of eq. 1, see :mod:`wbmpc.model.kinematic_model`)

where ``L_x`` collects the state terms of the :class:`~wbmpc.costs.CostSum` (end-effector
tracking, joint position limits, base collision) and ``L_u`` its input terms (u^T R u and input
limits). ``w_N`` weights the end of the horizon (1: the integral's right end, 0: the authors'
public code).

:meth:`OptimalControlProblem.linearize` builds, at a trajectory guess (X, U), the multiple-shooting
LQ subproblem (:class:`~wbmpc.control.lq_problem.LQProblem`) in the tangent spaces of the nodes,
with ``c_k = F(X_k, U_k) (-) X_{k+1}`` the shooting defects. It only builds; solving is the job
of :mod:`wbmpc.solvers`. All arrays are preallocated once and refreshed in place.

Hard limits (:class:`HardBounds`, instead of the relaxed barriers) add box constraints to the
subproblem. Both are exact in the tangent space: inputs are Euclidean, and the arm joints are
the last ``n`` components of both the configuration and its tangent, so

    u_min - U_k <= du_k <= u_max - U_k                 (k = 0 .. N-1),
    q_min - q(X_k) <= dx_k[-n:] <= q_max - q(X_k)      (k = 1 .. N; dx_0 is fixed by x0).

Hard state constraints (a :class:`~wbmpc.control.constraints.ConstraintSet`: collision
clearances) add the linearised rows ``grad h(X_k)^T dx_k + s_k >= -h(X_k)`` with penalised slacks
at nodes 1..N, from the node kinematics of the same linearisation. A linearised clearance
is only as good as the step is small, so with constraints every arm joint's step is also held
within a trust region, ``|dx_k[-n:]| <= STEP_BOUND`` [rad] (intersected with the hard joint
bounds; :attr:`OptimalControlProblem.trust_region_active` says where it is the tighter one).
"""

from __future__ import annotations

from dataclasses import dataclass

import math

import numpy as np
import pinocchio as pin

from ..costs import CostSum
from ..jit import choose, generated_module, kernel, source_digest, use_implementation
from ..model.kinematic_model import KinematicModel, reference_kernels
from ..model.node_kinematics import NodeKinematics
from .constraints import ConstraintSet
from .lq_problem import LQProblem

__all__ = ["HardBounds", "OptimalControlProblem", "weigh_lq", "STEP_BOUND"]

#: With hard state constraints, the largest step of an arm joint in one SQP iteration [rad].
STEP_BOUND = 0.2


@dataclass(frozen=True)
class HardBounds:
    """Box limits enforced as QP inequalities (``None``: that limit is soft or absent).

    Attributes:
        input_lower, input_upper: (nu,) input bounds [m/s, rad/s, rad/s ...].
        joint_lower, joint_upper: (n,) bounds [rad] on the last n configuration entries (the arm).
    """

    input_lower: np.ndarray | None = None
    input_upper: np.ndarray | None = None
    joint_lower: np.ndarray | None = None
    joint_upper: np.ndarray | None = None

    def __post_init__(self):
        for lo, up, what in ((self.input_lower, self.input_upper, "input"),
                             (self.joint_lower, self.joint_upper, "joint")):
            if (lo is None) != (up is None):
                raise ValueError(f"hard {what} bounds need both a lower and an upper bound")
            if lo is None:
                continue
            lo, up = np.asarray(lo, dtype=float).ravel(), np.asarray(up, dtype=float).ravel()
            if lo.shape != up.shape:
                raise ValueError(f"hard {what} bounds: {lo.size} lower and {up.size} upper values")
            if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(up))):
                raise ValueError(f"hard {what} bounds must be finite")
            if np.any(lo > up):
                raise ValueError(f"hard {what} bounds: lower > upper")
            object.__setattr__(self, f"{what}_lower", lo)
            object.__setattr__(self, f"{what}_upper", up)

    def check_dimensions(self, nu: int, n_arm: int) -> None:
        """Raise ``ValueError`` unless the bounds fit ``nu`` inputs and ``n_arm`` arm joints."""
        if self.has_inputs and len(self.input_lower) != nu:
            raise ValueError(f"hard input bounds: {len(self.input_lower)} values for {nu} inputs")
        if self.has_joints and len(self.joint_lower) != n_arm:
            raise ValueError(f"hard joint bounds: {len(self.joint_lower)} values for {n_arm} "
                             "arm joints")

    @classmethod
    def of_robot(cls, robot, joint_positions: bool = False, inputs: bool = False,
                 joint_margin: float = 0.0, input_lower=None, input_upper=None) -> "HardBounds":
        """The robot's own limits as hard bounds: its arm joint limits less ``joint_margin``
        [rad] (``joint_positions``), its input limits or ``input_lower`` .. ``input_upper``
        (``inputs``)."""
        bounds = {}
        if joint_positions:
            bounds.update(joint_lower=np.asarray(robot.arm_q_lower) + joint_margin,
                          joint_upper=np.asarray(robot.arm_q_upper) - joint_margin)
        if inputs:
            bounds.update(input_lower=robot.input_lower if input_lower is None else input_lower,
                          input_upper=robot.input_upper if input_upper is None else input_upper)
        return cls(**bounds)

    @property
    def has_inputs(self) -> bool:
        return self.input_lower is not None

    @property
    def has_joints(self) -> bool:
        return self.joint_lower is not None

    @property
    def any(self) -> bool:
        return self.has_inputs or self.has_joints


@kernel
def weigh_lq(node_weights, dt, node, stage, q, Q, r, R):
    """Scale the node terms by their quadrature weights and the stage terms by dt, in place;
    returns the cost ``w . node + dt sum(stage)``."""
    cost = 0.0
    for k in range(q.shape[0]):
        w = node_weights[k]
        cost += w * node[k]
        for i in range(q.shape[1]):
            q[k, i] *= w
            for j in range(q.shape[1]):
                Q[k, i, j] *= w
    total = 0.0
    for k in range(r.shape[0]):
        total += stage[k]
        for i in range(r.shape[1]):
            r[k, i] *= dt
            for j in range(r.shape[1]):
                R[k, i, j] *= dt
    return cost + dt * total


#: The compiled linearisation in one call, around a cost sum's composed kernels
#: (:mod:`wbmpc.costs.composition`): eq. (1)'s Jacobians and defects, ``dx0``, the node
#: kinematics, the cost terms with their derivatives and, with ``weigh`` (the composed kernels
#: cover every term), the quadrature weights; it returns ``(defect max-norm, cost)`` (cost 0
#: without ``weigh``). ``derivatives`` is True: a flag, not a literal, so that each kernel
#: keeps the one compiled version Python's calls use.
_LINEARIZE_SOURCE = """# Generated by wbmpc.control.ocp: the compiled linearisation of one OCP's cost sum.
{digests}
from wbmpc.jit import kernel
from wbmpc.control.ocp import weigh_lq
from wbmpc.model.kinematic_model import linearize_horizon_kernel
from wbmpc.model.lie_kernels import config_difference
from wbmpc.model.node_kinematics import chain_kinematics_kernel
from {costs} import input_costs, state_costs


@kernel
def linearize(X, U, x0, dt, world, derivatives, A, B, c, dx0, parents, placement_R, placement_p,
              subspace, kind, q_index, v_index, supports, frame_joint, frame_R, frame_p,
              ee_position, ee_rotation, base_position, base_rotation, J_local, J_position, data,
              state_offsets, input_offsets, q, Q, r, R, node, stage, scratch, node_weights, weigh):
    defect_norm = linearize_horizon_kernel(X, U, dt, world, A, B, c)
    config_difference(X[0], x0, dx0)
    chain_kinematics_kernel(X, node.shape[0], derivatives, parents, placement_R, placement_p,
                            subspace, kind, q_index, v_index, supports, frame_joint, frame_R,
                            frame_p, ee_position, ee_rotation, base_position, base_rotation,
                            J_local, J_position)
    state_costs(X, ee_position, ee_rotation, J_local, J_position, base_position, base_rotation,
                data, state_offsets, derivatives, q, Q, node, scratch)
    input_costs(U, data, input_offsets, derivatives, r, R, stage, scratch)
    if not weigh:
        return defect_norm, 0.0
    return defect_norm, weigh_lq(node_weights, dt, node, stage, q, Q, r, R)
"""


def _linearize_function(costs_module: str):
    """The generated ``linearize`` kernel for the composed cost kernels of ``costs_module``."""
    digests = "\n".join(f"# {m}: source {source_digest(m)}" for m in (
        __name__, "wbmpc.model.kinematic_model", "wbmpc.model.node_kinematics",
        "wbmpc.model.lie_kernels"))
    source = _LINEARIZE_SOURCE.format(costs=costs_module, digests=digests)
    return generated_module("linearize", source).linearize


class _Evaluation:
    """What both evaluations of the OCP hold: node kinematics of their implementation for the
    linearisation and for the cost of trial points (line searches)."""

    implementation = "compiled"

    def __init__(self, ocp: "OptimalControlProblem"):
        self.ocp = ocp
        with use_implementation(self.implementation):
            self.kinematics = NodeKinematics(ocp.robot, ocp.horizon_steps + 1)
            self._kin_trial = NodeKinematics(ocp.robot, ocp.horizon_steps + 1)


class _CompiledEvaluation(_Evaluation):
    """The OCP's cost and linearisation by the compiled kernels: one generated kernel call
    (:data:`_LINEARIZE_SOURCE`) when the composed cost kernels cover every term; otherwise the
    kernel stops before the quadrature weights, the other terms add theirs one by one (in the
    sum's order), and :func:`weigh_lq` follows."""

    def __init__(self, ocp: "OptimalControlProblem"):
        super().__init__(ocp)
        N = ocp.horizon_steps
        self._node_values, self._stage_values = np.zeros(N + 1), np.zeros(N)
        self._node_trial_values, self._stage_trial_values = np.zeros(N + 1), np.zeros(N)
        self._composed = None  # (costs.version, ComposedCosts, linearize kernel)
        lq, kin, c = ocp.lq, self.kinematics, self.kinematics.chain
        self._head = (ocp.dt, ocp.model.world, True, lq.A, lq.B, lq.c, lq.dx0, c.parents,
                      c.placement_R, c.placement_p, c.subspace, c.kind, c.q_index, c.v_index,
                      c.supports, c.frame_joint, c.frame_R, c.frame_p, kin.ee_position,
                      kin.ee_rotation, kin.base_position, kin.base_rotation,
                      kin.ee_jacobian_local, kin.ee_position_jacobian)
        self._tail = (lq.q, lq.Q, lq.r, lq.R, self._node_values, self._stage_values)

    def composed(self):
        """``(composed costs, linearize kernel)`` of the cost sum as it is now."""
        costs = self.ocp.costs
        if self._composed is None or self._composed[0] != costs.version:
            N = self.ocp.horizon_steps
            composed = costs.compose(N + 1, N)
            self._composed = (costs.version, composed, _linearize_function(composed.module.__name__))
        return self._composed[1], self._composed[2]

    def linearize(self, X: np.ndarray, U: np.ndarray, x0: np.ndarray) -> None:
        ocp, lq = self.ocp, self.ocp.lq
        composed, linearize = self.composed()
        composed.prepare(ocp.times)
        others = composed.other_state_terms or composed.other_input_terms
        lq.defect_norm, lq.cost = linearize(X, U, x0, *self._head, composed.data,
                                            composed.state_offsets, composed.input_offsets,
                                            *self._tail, composed.scratch, ocp.node_weights,
                                            not others)
        if others:
            node, stage = self._node_values, self._stage_values
            composed.add_others(X, U, self.kinematics, ocp.times, lq.q, lq.Q, lq.r, lq.R, node, stage)
            lq.cost = weigh_lq(ocp.node_weights, ocp.dt, node, stage, lq.q, lq.Q, lq.r, lq.R)

    def cost(self, X: np.ndarray, U: np.ndarray) -> float:
        ocp = self.ocp
        kin = self._kin_trial.compute(X, jacobians=False)
        node, stage = self._node_trial_values, self._stage_trial_values
        self.composed()[0].values(X, U, kin, ocp.times, node, stage)
        return float(ocp.node_weights @ node + ocp.dt * stage.sum())


class _ReferenceEvaluation(_Evaluation):
    """The OCP's cost and linearisation by the reference implementation: pinocchio's
    Lie-group Jacobians and kinematics, each cost term's own ``evaluate``."""

    implementation = "reference"

    def __init__(self, ocp: "OptimalControlProblem"):
        super().__init__(ocp)
        self._kernels = reference_kernels(ocp.robot.model)

    def linearize(self, X: np.ndarray, U: np.ndarray, x0: np.ndarray) -> None:
        ocp, lq = self.ocp, self.ocp.lq
        dt, w = ocp.dt, ocp.node_weights
        lq.defect_norm = self._kernels.linearize_horizon(X, U, dt, ocp.model.world, lq.A, lq.B, lq.c)
        lq.dx0[:] = pin.difference(ocp.robot.model, X[0], x0)
        kin = self.kinematics.compute(X, jacobians=True)
        lq.Q.fill(0.0)
        lq.q.fill(0.0)
        node = ocp.costs.evaluate_state(X, kin, ocp.times, lq.q, lq.Q)
        lq.R.fill(0.0)
        lq.r.fill(0.0)
        stage = ocp.costs.evaluate_input(U, lq.r, lq.R)
        lq.q *= w[:, None]
        lq.Q *= w[:, None, None]
        lq.r *= dt
        lq.R *= dt
        lq.cost = float(w @ node + dt * stage.sum())

    def cost(self, X: np.ndarray, U: np.ndarray) -> float:
        ocp = self.ocp
        kin = self._kin_trial.compute(X, jacobians=False)
        node = ocp.costs.evaluate_state(X, kin, ocp.times)
        stage = ocp.costs.evaluate_input(U)
        return float(ocp.node_weights @ node + ocp.dt * stage.sum())


class OptimalControlProblem:
    """Kinematic whole-body OCP over a fixed horizon.

    Attributes:
        model: Discrete kinematic model.
        costs: The named, weighted cost terms (bound to the robot: a term added later is
            checked against its dimensions).
        horizon_steps: N.
        dt: Stage duration [s].
        terminal_weight: w_N (see module docstring).
        node_weights: (N+1,) quadrature weights of the nodes' state costs [s].
        t0: Start time [s] of the horizon currently set by :meth:`set_time`.
        times: (N+1,) node times [s] of the current horizon.
        implementation: How the cost and linearisation are evaluated, ``"compiled"`` or
            ``"reference"`` (chosen at construction: :func:`wbmpc.jit.implementation` of the
            part ``"ocp_evaluation"``).
    """

    def __init__(self, model: KinematicModel, costs: CostSum, horizon_steps: int, dt: float,
                 terminal_weight: float = 1.0, hard_bounds: HardBounds = HardBounds(),
                 constraints: ConstraintSet | None = None):
        if not (isinstance(horizon_steps, (int, np.integer)) and horizon_steps >= 1):
            raise ValueError(f"horizon_steps must be a positive integer, got {horizon_steps!r}")
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        if not (terminal_weight >= 0 and math.isfinite(terminal_weight)):
            raise ValueError(f"terminal_weight must be finite and >= 0, got {terminal_weight!r}")
        self.model = model
        self.robot = model.robot
        self.costs = costs
        self.horizon_steps = N = int(horizon_steps)
        self.dt = float(dt)
        self.terminal_weight = float(terminal_weight)
        nx, nu = model.nx, model.nu
        self.nx, self.nu = nx, nu
        costs.bind(self.robot.nq, nx, nu)
        hard_bounds.check_dimensions(nu, self.robot.n_arm)
        self.node_weights = np.full(N + 1, self.dt)
        self.node_weights[-1] *= self.terminal_weight
        self.lq = LQProblem(
            A=np.zeros((N, nx, nx)), B=np.zeros((N, nx, nu)), c=np.zeros((N, nx)),
            Q=np.zeros((N + 1, nx, nx)), q=np.zeros((N + 1, nx)),
            R=np.zeros((N, nu, nu)), r=np.zeros((N, nu)), S=np.zeros((N, nu, nx)),
            dx0=np.zeros(nx), base_dims=(6, 2),  # the free-flyer base and its (v, omega)
        )
        self.hard_bounds = hard_bounds
        if hard_bounds.has_inputs:
            self.lq.du_lower = np.zeros((N, nu))
            self.lq.du_upper = np.zeros((N, nu))
        if hard_bounds.has_joints:
            n = len(hard_bounds.joint_lower)
            self.lq.dq_lower = np.zeros((N + 1, n))
            self.lq.dq_upper = np.zeros((N + 1, n))
        #: The hard state constraints (None: none).
        self.constraints = constraints
        #: (N+1, n) where the trust region, not a joint limit, bounds a joint's step.
        self.trust_region_active = None
        if constraints is not None:
            n = self.robot.n_arm
            if self.lq.dq_lower is None:
                self.lq.dq_lower = np.zeros((N + 1, n))
                self.lq.dq_upper = np.zeros((N + 1, n))
            self.trust_region_active = np.zeros((N + 1, n), dtype=bool)
            M = constraints.size
            self.lq.C = np.zeros((N + 1, M, nx))
            self.lq.Cu = np.zeros((N + 1, M, nu))
            # the stages' midpoints: states, half-step Jacobians and kinematics
            self._X_mid = np.zeros((N, self.robot.nq))
            self._A_half, self._B_half = np.zeros((N, nx, nx)), np.zeros((N, nx, nu))
            self._pair, self._defect = np.zeros((2, self.robot.nq)), np.zeros((1, nx))
            self._kin_mid = NodeKinematics(self.robot, N) if constraints.midpoints else None
            self.lq.c_low = np.zeros((N + 1, M))
            self.lq.slack_l1 = constraints.penalty.copy()
            self.lq.slack_l2 = constraints.penalty_quadratic.copy()
            self.lq.constraint_labels = [[""] * M for _ in range(N + 1)]
        self.t0 = 0.0
        self._offsets = np.arange(N + 1) * self.dt
        self.times = self._offsets.copy()
        self._evaluation = choose(_CompiledEvaluation, _ReferenceEvaluation, "ocp_evaluation")(self)
        self.implementation = self._evaluation.implementation

    @property
    def kinematics(self) -> NodeKinematics:
        """The node kinematics of the last linearisation."""
        return self._evaluation.kinematics

    # ------------------------------------------------------------------ setup
    def set_time(self, t0: float) -> None:
        """Place the horizon at ``[t0, t0 + N dt]`` [s]."""
        self.t0 = float(t0)
        self.times = self.t0 + self._offsets

    # ------------------------------------------------------------------ evaluation
    def rollout(self, x0: np.ndarray, U: np.ndarray) -> np.ndarray:
        """States (N+1, nq) of the model driven by U from x0."""
        return self.model.rollout(x0, U, self.dt)

    def cost(self, X: np.ndarray, U: np.ndarray) -> float:
        """Nonlinear cost J of (X, U) on the current horizon."""
        return self._evaluation.cost(X, U)

    def defects(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """Shooting defects ``F(X_k, U_k) (-) X_{k+1}`` (N, nx)."""
        return self.model.defects(X, U, self.dt)

    # ------------------------------------------------------------------ linearisation
    def linearize(self, X: np.ndarray, U: np.ndarray, x0: np.ndarray) -> LQProblem:
        """Refresh and return the LQ subproblem at (X, U) for initial state x0."""
        self._evaluation.linearize(X, U, x0)
        self._bounds(X, U)
        if self.constraints is not None:
            lq = self.lq
            midpoints = self._midpoints(X, U) if self.constraints.midpoints else None
            self.constraints.linearize(X, self.kinematics, lq.C, lq.Cu, lq.c_low,
                                       lq.constraint_labels, midpoints)
        return self.lq

    def _midpoints(self, X: np.ndarray, U: np.ndarray):
        """``(X_mid, their kinematics, A_h, B_h)``: each stage's state halfway,
        ``x_{k+1/2} = X_k (+) (dt/2) nu(X_k, U_k)``, and that half step's tangent Jacobians."""
        kernels, world, half = self.model.kernels, self.model.world, 0.5 * self.dt
        X_mid, pair = self._X_mid, self._pair
        for k in range(self.horizon_steps):
            kernels.step(X[k], U[k], half, world, X_mid[k])
            pair[0], pair[1] = X[k], X_mid[k]
            kernels.linearize_horizon(pair, U[k:k + 1], half, world, self._A_half[k:k + 1],
                                      self._B_half[k:k + 1], self._defect)
        kin = self._kin_mid.compute(X_mid, jacobians=True)
        return X_mid, kin, self._A_half, self._B_half

    def _bounds(self, X: np.ndarray, U: np.ndarray) -> None:
        """The hard bounds' box on the steps at (X, U)."""
        lq = self.lq
        hb = self.hard_bounds
        if hb.has_inputs:
            np.subtract(hb.input_lower, U, out=lq.du_lower)
            np.subtract(hb.input_upper, U, out=lq.du_upper)
        if hb.has_joints:
            n = lq.dq_lower.shape[1]
            np.subtract(hb.joint_lower, X[:, -n:], out=lq.dq_lower)
            np.subtract(hb.joint_upper, X[:, -n:], out=lq.dq_upper)
        if self.constraints is not None:
            if not hb.has_joints:
                lq.dq_lower.fill(-np.inf)
                lq.dq_upper.fill(np.inf)
            step = STEP_BOUND
            # the trust region's where it is tighter (a joint beyond its limit keeps the limit's)
            self.trust_region_active[:] = (lq.dq_lower < -step) | (lq.dq_upper > step)
            np.maximum(lq.dq_lower, -step, out=lq.dq_lower)
            np.minimum(lq.dq_upper, step, out=lq.dq_upper)
            np.maximum(lq.dq_upper, lq.dq_lower, out=lq.dq_upper)
