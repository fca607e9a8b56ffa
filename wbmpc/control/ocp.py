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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..costs import CostSum
from ..costs.fused import fused_costs_kernel
from ..jit import kernel
from ..model.kinematic_model import KinematicModel, linearize_horizon_kernel
from ..model.lie_kernels import config_difference
from ..model.node_kinematics import NodeKinematics, chain_kinematics_kernel
from .lq_problem import LQProblem

__all__ = ["HardBounds", "OptimalControlProblem"]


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
            if lo is not None and np.any(np.asarray(lo) > np.asarray(up)):
                raise ValueError(f"hard {what} bounds: lower > upper")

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
def _weigh_lq(node_weights, dt, node, stage, q, Q, r, R):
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


@kernel
def _linearize_kernel(X, U, x0, dt, world, derivatives, A, B, c, dx0, parents, placement_R,
                      placement_p, subspace, kind, q_index, v_index, supports, frame_joint,
                      frame_R, frame_p, ee_position, ee_rotation, base_position, base_rotation,
                      J_local, J_position, p_ref, R_ref, program, floats, vectors, q, Q, r, R,
                      node, stage, scratch, node_weights, weigh):
    """The compiled linearisation in one call: eq. (1)'s Jacobians and defects, ``dx0``, the
    node kinematics, the fused program's cost terms with their derivatives and, with ``weigh``
    (the program covers every term), the quadrature weights; returns ``(defect max-norm,
    cost)`` (cost 0 without ``weigh``). The same kernels, in the same order per quantity, as
    calling them one by one (``derivatives`` is True: a flag, not a literal, so that each
    kernel keeps the one compiled version Python's calls use)."""
    defect_norm = linearize_horizon_kernel(X, U, dt, world, A, B, c)
    config_difference(X[0], x0, dx0)
    chain_kinematics_kernel(X, node.shape[0], derivatives, parents, placement_R, placement_p,
                            subspace, kind, q_index, v_index, supports, frame_joint, frame_R,
                            frame_p, ee_position, ee_rotation, base_position, base_rotation,
                            J_local, J_position)
    fused_costs_kernel(X, U, ee_position, ee_rotation, J_local, J_position, base_position,
                       base_rotation, p_ref, R_ref, program, floats, vectors, derivatives, q, Q,
                       r, R, node, stage, scratch)
    if not weigh:
        return defect_norm, 0.0
    return defect_norm, _weigh_lq(node_weights, dt, node, stage, q, Q, r, R)


class OptimalControlProblem:
    """Kinematic whole-body OCP over a fixed horizon.

    Attributes:
        model: Discrete kinematic model.
        costs: The named, weighted cost terms.
        horizon_steps: N.
        dt: Stage duration [s].
        terminal_weight: w_N (see module docstring).
        t0: Start time [s] of the horizon currently set by :meth:`set_time`.
        reference_evaluation: A compiled OCP (``model.compiled``) that evaluates its cost and
            linearisation on the reference path (pinocchio, the cost terms one by one) all the
            same; its solvers stay compiled. The warm-up's helper process uses it
            (:mod:`wbmpc.evaluation.compilation`).
    """

    def __init__(self, model: KinematicModel, costs: CostSum, horizon_steps: int, dt: float,
                 terminal_weight: float = 1.0, hard_bounds: HardBounds = HardBounds(),
                 reference_evaluation: bool = False):
        if horizon_steps < 1 or not dt > 0:
            raise ValueError("horizon needs at least one step of positive duration")
        self.model = model
        self.robot = model.robot
        self.costs = costs
        self.horizon_steps = N = horizon_steps
        self.dt = float(dt)
        self.terminal_weight = float(terminal_weight)
        nx, nu = model.nx, model.nu
        self.nx, self.nu = nx, nu
        self.compiled = model.compiled
        # a compiled OCP evaluated on the reference path all the same (the warm-up's helper,
        # which compiles the solver, policy and plant kernels but not the linearisation's)
        self.reference_evaluation = bool(reference_evaluation) and self.compiled
        self._reference_model = KinematicModel(self.robot, model.twist_frame) \
            if self.reference_evaluation else model
        fast = self.compiled and not self.reference_evaluation
        self.kinematics = NodeKinematics(self.robot, N + 1, compiled=fast)
        self._kin_trial = NodeKinematics(self.robot, N + 1, compiled=fast)
        self._node_weights = np.full(N + 1, self.dt)
        self._node_weights[-1] *= self.terminal_weight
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
        self._node_values, self._stage_values = np.zeros(N + 1), np.zeros(N)
        self._one_call_args = None  # the constant arguments of _linearize_kernel, on first use
        self._fused, self._fused_version = None, -1  # costs.fused(...) at costs.version
        self._node_trial_values, self._stage_trial_values = np.zeros(N + 1), np.zeros(N)
        self.t0 = 0.0
        self._offsets = np.arange(N + 1) * self.dt
        self.times = self._offsets.copy()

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
        kin = self._kin_trial.compute(X, jacobians=False)
        if self.compiled and not self.reference_evaluation:
            node, stage = self._node_trial_values, self._stage_trial_values
            self._fused_costs(X).values(X, U, kin, self.times, node, stage)
        else:
            node = self.costs.evaluate_state(X, kin, self.times)
            stage = self.costs.evaluate_input(U)
        return float(self._node_weights @ node + self.dt * stage.sum())

    def defects(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """Shooting defects ``F(X_k, U_k) (-) X_{k+1}`` (N, nx)."""
        return self.model.defects(X, U, self.dt)

    # ------------------------------------------------------------------ linearisation
    def linearize(self, X: np.ndarray, U: np.ndarray, x0: np.ndarray) -> LQProblem:
        """Refresh and return the LQ subproblem at (X, U) for initial state x0."""
        lq = self.lq
        dt = self.dt
        if self.compiled and not self.reference_evaluation:
            self._linearize_compiled(X, U, x0)
            self._bounds(X, U)
            return lq
        model = self._reference_model
        lq.defect_norm = model.linearize_horizon(X, U, dt, lq.A, lq.B, lq.c)
        lq.dx0[:] = pin.difference(model.model, X[0], x0)
        kin = self.kinematics.compute(X, jacobians=True)
        w = self._node_weights
        lq.Q.fill(0.0)
        lq.q.fill(0.0)
        node = self.costs.evaluate_state(X, kin, self.times, lq.q, lq.Q)
        lq.R.fill(0.0)
        lq.r.fill(0.0)
        stage = self.costs.evaluate_input(U, lq.r, lq.R)
        lq.q *= w[:, None]
        lq.Q *= w[:, None, None]
        lq.r *= dt
        lq.R *= dt
        lq.cost = float(w @ node + dt * stage.sum())
        self._bounds(X, U)
        return lq

    def _linearize_compiled(self, X, U, x0) -> None:
        """:meth:`linearize` by :func:`_linearize_kernel`: in one call when the fused program
        covers every cost term; otherwise the kernel stops before the quadrature weights, the
        other terms add theirs one by one (in the sum's order), and ``_weigh_lq`` follows."""
        lq, kin = self.lq, self.kinematics
        fused = self._fused_costs(X)
        others = fused.other_state_terms or fused.other_input_terms
        if self._one_call_args is None:
            c = kin.chain
            self._one_call_args = (
                (self.dt, self.model.world, True, lq.A, lq.B, lq.c, lq.dx0, c.parents,
                 c.placement_R, c.placement_p, c.subspace, c.kind, c.q_index, c.v_index,
                 c.supports, c.frame_joint, c.frame_R, c.frame_p, kin.ee_position, kin.ee_rotation,
                 kin.base_position, kin.base_rotation, kin.ee_jacobian_local,
                 kin.ee_position_jacobian),
                (lq.q, lq.Q, lq.r, lq.R, self._node_values, self._stage_values))
        head, tail = self._one_call_args
        p_ref, R_ref = fused.reference_samples(self.times)
        lq.defect_norm, lq.cost = _linearize_kernel(X, U, x0, *head, p_ref, R_ref, fused.program,
                                                    fused.floats, fused.vectors, *tail,
                                                    fused.scratch, self._node_weights, not others)
        if others:
            node, stage = self._node_values, self._stage_values
            fused.add_others(X, U, kin, self.times, lq.q, lq.Q, lq.r, lq.R, node, stage)
            lq.cost = _weigh_lq(self._node_weights, self.dt, node, stage, lq.q, lq.Q, lq.r, lq.R)

    def _fused_costs(self, X: np.ndarray):
        """The cost sum's fused program (:meth:`CostSum.fused`), kept until the sum changes."""
        if self._fused_version != self.costs.version:
            self._fused = self.costs.fused(X.shape[1], self.nx, self.horizon_steps + 1)
            self._fused_version = self.costs.version
        return self._fused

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
