"""The kinematic system model of the paper (eq. 1) and its exact discretisation.

State ``x`` is pinocchio's configuration of the free-flyer + arm model (see
:mod:`wbmpc.model.robot`); input ``u = [v, omega, qdot_arm]`` with ``v`` the forward speed [m/s],
``omega`` the yaw rate [rad/s] and ``qdot_arm`` the arm joint rates [rad/s].

Paper eq. (1)::

    q_base' = q_base (x) (0.5 k omega)          (base-frame twist)
    r'      = q_base (x) (i v) (x) q_base^-1     = v R e_x
    q_arm'  = u_arm

The paper applies the yaw rate in the world frame instead (rotation about world z, since its
base pitches passively), i.e. ``q_base' = (0.5 k omega) (x) q_base``. Both are offered:

* ``twist_frame="world"`` (default): angular velocity ``omega e_z`` in world frame, i.e.
  ``omega R^T e_z`` in the base frame;
* ``twist_frame="base"``: angular velocity ``omega e_z`` in the base frame.

In both cases the base-frame body twist ``xi = (v e_x, omega_body)`` is constant while the
input is held (for the world variant ``R(t)^T e_z`` is invariant under rotations about world
z), so one pinocchio ``integrate`` (the SE(3) exponential of ``dt * xi``) is the *exact*
zero-order-hold solution of eq. (1) over ``dt``; the quaternion is renormalised afterwards.

Jacobians are taken in the tangent space (12-dim for the MabiMobile): for
``x_next = F(x, u) = x (+) dt * nu(x, u)`` with ``nu`` the tangent velocity,

    A = dF/dx = Jint_x + Jint_nu * dt * dnu/dx,     B = dF/du = Jint_nu * dt * dnu/du,

where ``Jint_x``, ``Jint_nu`` are pinocchio's ``dIntegrate`` Jacobians and, for the world
variant, ``d(omega R^T e_z)/d(theta) = omega [R^T e_z]_x`` for a right perturbation
``R exp([theta]_x)`` of the base orientation.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import pinocchio as pin

from .lie import normalize_base_quaternion, skew, world_z_in_base
from .robot import Robot

__all__ = ["KinematicModel", "TwistFrame"]

TwistFrame = Literal["world", "base"]


class KinematicModel:
    """Discrete-time kinematic model of a differential-drive mobile manipulator.

    Attributes:
        robot: The robot whose pinocchio model defines the configuration manifold.
        twist_frame: ``"world"`` (paper, default) or ``"base"``; see the module docstring.
        nx: Tangent state dimension (6 + arm joints).
        nu: Input dimension (2 + arm joints).
    """

    def __init__(self, robot: Robot, twist_frame: TwistFrame = "world"):
        if twist_frame not in ("world", "base"):
            raise ValueError(f"twist_frame must be 'world' or 'base', not {twist_frame!r}")
        self.robot = robot
        self.model = robot.model
        self.twist_frame = twist_frame
        self.nx = robot.nv
        self.nu = robot.nu

    def tangent_velocity(self, q: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Tangent velocity ``nu(x, u)`` (base-frame twist, then joint rates)."""
        nu = np.empty(self.nx)
        nu[:3] = (u[0], 0.0, 0.0)
        if self.twist_frame == "world":
            nu[3:6] = u[1] * world_z_in_base(q)
        else:
            nu[3:6] = (0.0, 0.0, u[1])
        nu[6:] = u[2:]
        return nu

    def step(self, q: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
        """Exact zero-order-hold integration of eq. (1) over ``dt`` [s]; returns a new state."""
        q_next = pin.integrate(self.model, q, dt * self.tangent_velocity(q, u))
        return normalize_base_quaternion(q_next)

    def linearize(self, q: np.ndarray, u: np.ndarray, dt: float):
        """Next state and tangent Jacobians ``(x_next, A, B)`` of :meth:`step`.

        ``dnu/du`` is sparse (forward speed -> e_x, yaw rate -> the yaw axis, arm rates -> I),
        so ``B`` is assembled from columns of ``Jint_nu`` instead of a dense product.
        """
        nu = self.tangent_velocity(q, u)
        dnu = dt * nu
        q_next = normalize_base_quaternion(pin.integrate(self.model, q, dnu))
        A = pin.dIntegrate(self.model, q, dnu, pin.ArgumentPosition.ARG0)
        jac_nu = pin.dIntegrate(self.model, q, dnu, pin.ArgumentPosition.ARG1)
        B = np.empty((self.nx, self.nu))
        B[:, 0] = dt * jac_nu[:, 0]
        if self.twist_frame == "world":
            z = world_z_in_base(q)
            rot = jac_nu[:, 3:6]
            B[:, 1] = dt * (rot @ z)
            # dnu/dx is non-zero only in its (omega, theta) block: omega [R^T e_z]_x
            A[:, 3:6] += (dt * u[1]) * (rot @ skew(z))
        else:
            B[:, 1] = dt * jac_nu[:, 5]
        B[:, 2:] = dt * jac_nu[:, 6:]
        return q_next, A, B
