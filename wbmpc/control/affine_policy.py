"""The affine policy of an MPC plan, evaluated at a higher rate than the MPC itself."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..model.kinematic_model import KinematicModel
from .plan import Plan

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

    def planned_state(self, t: float) -> tuple[int, np.ndarray]:
        plan = self.plan
        k = plan.stage_index(t)
        tau = min(max(t - (plan.t0 + k * plan.dt), 0.0), plan.dt)
        x_k = plan.states[k]
        return k, pin.integrate(self.model.model, x_k, tau * self.model.tangent_velocity(x_k, plan.inputs[k]))

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
        """Input [m/s, rad/s, rad/s...] at time t [s] for the (estimated) state x."""
        k, x_star = self.planned_state(t)
        u = self.plan.inputs[k] + self.plan.gains[k] @ pin.difference(self.model.model, x_star, x)
        if self.input_lower is not None:
            np.clip(u, self.input_lower, self.input_upper, out=u)
        return u
