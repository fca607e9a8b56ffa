"""The affine policy of an MPC plan, evaluated at a higher rate than the MPC itself."""

from __future__ import annotations

from functools import partial

import numpy as np
import pinocchio as pin

from ..jit import choose, kernel
from ..model.kinematic_model import KinematicModel, tangent_velocity, tangent_velocity_kernel
from ..model.lie_kernels import config_difference, config_integrate
from .plan import Plan


@kernel
def _policy_kernel(x_k, u_k, K_k, tau, world, x, clip, lower, upper, out):
    """Compiled :meth:`AffinePolicy.__call__` within one stage (tau [s] into it)."""
    nx = x_k.shape[0] - 1
    v = np.empty(nx)
    tangent_velocity_kernel(x_k, u_k, world, v)
    for i in range(nx):
        v[i] *= tau
    x_star = np.empty(x_k.shape[0])
    config_integrate(x_k, v, x_star)
    d = np.empty(nx)
    config_difference(x_star, x, d)
    for i in range(u_k.shape[0]):
        acc = u_k[i]
        for j in range(nx):
            acc += K_k[i, j] * d[j]
        if clip:
            acc = min(max(acc, lower[i]), upper[i])
        out[i] = acc


def _reference_policy(model: pin.Model, x_k, u_k, K_k, tau, world, x, clip, lower, upper, out):
    """The reference implementation of :func:`_policy_kernel` (pinocchio)."""
    x_star = pin.integrate(model, x_k, tau * tangent_velocity(x_k, u_k, world))
    out[:] = u_k + K_k @ pin.difference(model, x_star, x)
    if clip:
        np.clip(out, lower, upper, out=out)


__all__ = ["AffinePolicy"]


class AffinePolicy:
    r"""``u(t, x) = u*_k + K_k (x (-) x*(t))`` for t in stage k of the plan.

    ``x*(t)`` is the planned state inside the stage, ``x*_k (+) (t - t_k) nu(x*_k, u*_k)``: the
    exact zero-order-hold motion of the model, so between MPC updates the policy tracks the
    plan's continuous-time trajectory rather than its nodes. Beyond the horizon the last stage
    is held. With hard input bounds the output is clipped to them.
    """

    def __init__(self, model: KinematicModel, plan: Plan, input_lower: np.ndarray | None = None,
                 input_upper: np.ndarray | None = None):
        self.model = model
        self.plan = plan
        self.input_lower = input_lower
        self.input_upper = input_upper
        self._evaluate = choose(_policy_kernel, partial(_reference_policy, model.robot.model))

    def planned_state(self, t: float) -> tuple[int, np.ndarray]:
        """``(k, x*(t))``: the stage holding t [s] and the planned state within it."""
        plan = self.plan
        k = plan.stage_index(t)
        tau = min(max(t - (plan.t0 + k * plan.dt), 0.0), plan.dt)
        x_k = plan.states[k]
        return k, pin.integrate(self.model.model, x_k, tau * self.model.tangent_velocity(x_k, plan.inputs[k]))

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
        """Input [m/s, rad/s, rad/s...] at time t [s] for the (estimated) state x."""
        plan = self.plan
        k = plan.stage_index(t)
        tau = min(max(t - (plan.t0 + k * plan.dt), 0.0), plan.dt)
        u = np.empty(plan.inputs.shape[1])
        clip = self.input_lower is not None
        self._evaluate(plan.states[k], plan.inputs[k], plan.gains[k], tau, self.model.world,
                       np.asarray(x, float), clip, self.input_lower if clip else u,
                       self.input_upper if clip else u, u)
        return u
