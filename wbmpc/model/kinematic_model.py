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

from collections.abc import Callable
from typing import Literal, NamedTuple

import numpy as np
import pinocchio as pin

from ..jit import choose, helper, implementation, kernel
from .lie import normalize_base_quaternion, skew, world_z_in_base
from .lie_kernels import (config_ddifference_q1, config_difference, config_dintegrate,
                          config_integrate, normalize_quaternion)
from .robot import Robot

__all__ = ["KinematicModel", "TwistFrame", "ModelKernels", "COMPILED_KERNELS", "reference_kernels",
           "tangent_velocity"]

TwistFrame = Literal["world", "base"]


@helper
def tangent_velocity_kernel(q, u, world, out):
    """``out = nu(q, u)``: the base body twist (v e_x, omega_body) and the arm rates."""
    out[0], out[1], out[2] = u[0], 0.0, 0.0
    if world:  # omega R^T e_z
        x, y, z, w = q[3], q[4], q[5], q[6]
        out[3] = u[1] * (2.0 * (x * z - w * y))
        out[4] = u[1] * (2.0 * (y * z + w * x))
        out[5] = u[1] * (1.0 - 2.0 * (x * x + y * y))
    else:
        out[3], out[4], out[5] = 0.0, 0.0, u[1]
    for i in range(2, u.shape[0]):
        out[i + 4] = u[i]


@kernel
def step_kernel(q, u, dt, world, out):
    """``out`` = exact zero-order-hold step of eq. (1) over dt [s], quaternion renormalised."""
    nu = np.empty(q.shape[0] - 1)
    tangent_velocity_kernel(q, u, world, nu)
    for i in range(nu.shape[0]):
        nu[i] *= dt
    config_integrate(q, nu, out)
    normalize_quaternion(out, 3)


@kernel
def linearize_horizon_kernel(X, U, dt, world, A, B, c):
    """Tangent Jacobians of every stage's step and the shooting defects, in place.

    For ``F_k = X_k (+) dt nu(X_k, U_k)``: ``A_k, B_k`` as :meth:`KinematicModel.linearize`,
    ``c_k = F_k (-) X_{k+1}``, and where a defect is not zero both Jacobians are mapped into
    the tangent space at X_{k+1} by ``d(F (-) X_{k+1})/dF``. Returns the max-norm of the defects.
    """
    N, nx, nu_dim = B.shape[0], B.shape[1], B.shape[2]
    nq = X.shape[1]
    nu = np.empty(nx)
    x_next = np.empty(nq)
    jq = np.empty((nx, nx))
    jv = np.empty((nx, nx))
    jd = np.empty((nx, nx))
    tmpA = np.empty((nx, nx))
    tmpB = np.empty((nx, nu_dim))
    zb = np.empty(3)
    worst = 0.0
    for k in range(N):
        q = X[k]
        tangent_velocity_kernel(q, U[k], world, nu)
        for i in range(nx):
            nu[i] *= dt
        config_integrate(q, nu, x_next)
        normalize_quaternion(x_next, 3)
        config_dintegrate(nu, jq, jv)
        Ak, Bk = tmpA, tmpB
        for i in range(nx):
            for j in range(nx):
                Ak[i, j] = jq[i, j]
            Bk[i, 0] = dt * jv[i, 0]
            for j in range(2, nu_dim):
                Bk[i, j] = dt * jv[i, j + 4]
        if world:
            x, y, z, w = q[3], q[4], q[5], q[6]
            zb[0] = 2.0 * (x * z - w * y)
            zb[1] = 2.0 * (y * z + w * x)
            zb[2] = 1.0 - 2.0 * (x * x + y * y)
            gain = dt * U[k, 1]
            for i in range(nx):
                r0, r1, r2 = jv[i, 3], jv[i, 4], jv[i, 5]
                Bk[i, 1] = dt * (r0 * zb[0] + r1 * zb[1] + r2 * zb[2])
                # rot @ skew(z): omega [R^T e_z]_x
                Ak[i, 3] += gain * (r1 * zb[2] - r2 * zb[1])
                Ak[i, 4] += gain * (r2 * zb[0] - r0 * zb[2])
                Ak[i, 5] += gain * (r0 * zb[1] - r1 * zb[0])
        else:
            for i in range(nx):
                Bk[i, 1] = dt * jv[i, 5]
        d = c[k]
        config_difference(X[k + 1], x_next, d)
        m = 0.0
        for i in range(nx):
            m = max(m, abs(d[i]))
        worst = max(worst, m)
        if m > 1e-12:
            # d(F (-) X_{k+1})/dF is block-diagonal: Jlog6 on the free flyer, I on the arm
            config_ddifference_q1(X[k + 1], x_next, jd)
            for i in range(6):
                for j in range(nx):
                    A[k, i, j] = 0.0
                for j in range(nu_dim):
                    B[k, i, j] = 0.0
                for l in range(6):
                    a = jd[i, l]
                    for j in range(nx):
                        A[k, i, j] += a * Ak[l, j]
                    for j in range(nu_dim):
                        B[k, i, j] += a * Bk[l, j]
            for i in range(6, nx):
                for j in range(nx):
                    A[k, i, j] = Ak[i, j]
                for j in range(nu_dim):
                    B[k, i, j] = Bk[i, j]
        else:
            for i in range(nx):
                for j in range(nx):
                    A[k, i, j] = Ak[i, j]
                for j in range(nu_dim):
                    B[k, i, j] = Bk[i, j]
    return worst


@kernel
def rollout_kernel(x0, U, dt, world, X):
    """``X[0] = x0``, ``X[k+1] = step(X[k], U[k], dt)``."""
    for i in range(x0.shape[0]):
        X[0, i] = x0[i]
    for k in range(U.shape[0]):
        step_kernel(X[k], U[k], dt, world, X[k + 1])


@kernel
def defects_kernel(X, U, dt, world, out):
    """``out[k] = step(X[k], U[k], dt) (-) X[k+1]``."""
    x_next = np.empty(X.shape[1])
    for k in range(U.shape[0]):
        step_kernel(X[k], U[k], dt, world, x_next)
        config_difference(X[k + 1], x_next, out[k])


class ModelKernels(NamedTuple):
    """Eq. (1)'s discrete model as functions of arrays, one signature per operation for both
    implementations (``world``: the twist frame, True for ``"world"``):

    - ``step(q, u, dt, world, out)``: ``out`` = the exact zero-order-hold step;
    - ``linearize_horizon(X, U, dt, world, A, B, c) -> float``: every stage's tangent Jacobians
      and shooting defect in place (see :func:`linearize_horizon_kernel`), the defects' max-norm;
    - ``rollout(x0, U, dt, world, X)``: ``X[0] = x0``, ``X[k+1] = step(X[k], U[k])``;
    - ``defects(X, U, dt, world, out)``: ``out[k] = step(X[k], U[k]) (-) X[k+1]``.
    """

    step: Callable
    linearize_horizon: Callable
    rollout: Callable
    defects: Callable


#: The numba kernels.
COMPILED_KERNELS = ModelKernels(step_kernel, linearize_horizon_kernel, rollout_kernel, defects_kernel)


def tangent_velocity(q: np.ndarray, u: np.ndarray, world: bool) -> np.ndarray:
    """``nu(q, u)``: the base body twist ``(v e_x, omega_body)`` and the arm rates (numpy)."""
    nu = np.empty(len(u) + 4)
    nu[:3] = (u[0], 0.0, 0.0)
    nu[3:6] = u[1] * world_z_in_base(q) if world else (0.0, 0.0, u[1])
    nu[6:] = u[2:]
    return nu


def _linearize_step(model: pin.Model, q: np.ndarray, u: np.ndarray, dt: float, world: bool):
    """``(x_next, A, B)`` of one step by pinocchio: ``A = Jint_x + Jint_nu dt dnu/dx``,
    ``B = Jint_nu dt dnu/du``. ``dnu/du`` is sparse (forward speed -> e_x, yaw rate -> the yaw
    axis, arm rates -> I), so ``B`` is assembled from columns of ``Jint_nu``."""
    dnu = dt * tangent_velocity(q, u, world)
    q_next = normalize_base_quaternion(pin.integrate(model, q, dnu))
    A = pin.dIntegrate(model, q, dnu, pin.ArgumentPosition.ARG0)
    jac_nu = pin.dIntegrate(model, q, dnu, pin.ArgumentPosition.ARG1)
    B = np.empty((model.nv, len(u)))
    B[:, 0] = dt * jac_nu[:, 0]
    if world:
        z = world_z_in_base(q)
        rot = jac_nu[:, 3:6]
        B[:, 1] = dt * (rot @ z)
        # dnu/dx is non-zero only in its (omega, theta) block: omega [R^T e_z]_x
        A[:, 3:6] += (dt * u[1]) * (rot @ skew(z))
    else:
        B[:, 1] = dt * jac_nu[:, 5]
    B[:, 2:] = dt * jac_nu[:, 6:]
    return q_next, A, B


def reference_kernels(model: pin.Model) -> ModelKernels:
    """The reference implementation of :class:`ModelKernels` on pinocchio's ``integrate``,
    ``dIntegrate``, ``difference`` and ``dDifference`` of ``model`` (free flyer + arm)."""

    def step(q, u, dt, world, out):
        out[:] = normalize_base_quaternion(pin.integrate(model, q, dt * tangent_velocity(q, u, world)))

    def linearize_horizon(X, U, dt, world, A, B, c):
        for k in range(U.shape[0]):
            x_next, Ak, Bk = _linearize_step(model, X[k], U[k], dt, world)
            defect = pin.difference(model, X[k + 1], x_next)
            c[k] = defect
            if np.abs(defect).max() > 1e-12:
                jac = pin.dDifference(model, X[k + 1], x_next, pin.ArgumentPosition.ARG1)
                np.matmul(jac, Ak, out=A[k])
                np.matmul(jac, Bk, out=B[k])
            else:
                A[k] = Ak
                B[k] = Bk
        return float(np.abs(c).max(initial=0.0))

    def rollout(x0, U, dt, world, X):
        X[0] = x0
        for k in range(U.shape[0]):
            step(X[k], U[k], dt, world, X[k + 1])

    def defects(X, U, dt, world, out):
        x_next = np.empty(model.nq)
        for k in range(U.shape[0]):
            step(X[k], U[k], dt, world, x_next)
            out[k] = pin.difference(model, X[k + 1], x_next)

    return ModelKernels(step, linearize_horizon, rollout, defects)


class KinematicModel:
    """Discrete-time kinematic model of a differential-drive mobile manipulator.

    Attributes:
        robot: The robot whose pinocchio model defines the configuration manifold.
        twist_frame: ``"world"`` (paper, default) or ``"base"``; see the module docstring.
        implementation: ``"compiled"`` (numba kernels) or ``"reference"`` (pinocchio), chosen
            at construction by :func:`wbmpc.jit.implementation`.
        kernels: The :class:`ModelKernels` of that implementation.
        nx: Tangent state dimension (6 + arm joints).
        nu: Input dimension (2 + arm joints).
    """

    def __init__(self, robot: Robot, twist_frame: TwistFrame = "world"):
        if twist_frame not in ("world", "base"):
            raise ValueError(f"twist_frame must be 'world' or 'base', not {twist_frame!r}")
        self.robot = robot
        self.model = robot.model
        self.twist_frame = twist_frame
        self.world = twist_frame == "world"
        self.implementation = implementation()
        self.kernels = choose(COMPILED_KERNELS, reference_kernels(robot.model))
        self.nx = robot.nv
        self.nu = robot.nu

    @property
    def compiled(self) -> bool:
        """Whether the kernels are the compiled ones."""
        return self.implementation == "compiled"

    def tangent_velocity(self, q: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Tangent velocity ``nu(x, u)`` (base-frame twist, then joint rates)."""
        return tangent_velocity(q, u, self.world)

    def step(self, q: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
        """Exact zero-order-hold integration of eq. (1) over ``dt`` [s]; returns a new state."""
        out = np.empty(self.robot.nq)
        self.kernels.step(q, u, dt, self.world, out)
        return out

    def linearize(self, q: np.ndarray, u: np.ndarray, dt: float):
        """Next state and tangent Jacobians ``(x_next, A, B)`` of :meth:`step`, by pinocchio."""
        return _linearize_step(self.model, q, u, dt, self.world)

    def linearize_horizon(self, X: np.ndarray, U: np.ndarray, dt: float, A: np.ndarray,
                          B: np.ndarray, c: np.ndarray) -> float:
        """Every stage's Jacobians and shooting defect, in place (see
        :func:`linearize_horizon_kernel`); returns the defects' max-norm."""
        return self.kernels.linearize_horizon(X, U, dt, self.world, A, B, c)

    def rollout(self, x0: np.ndarray, U: np.ndarray, dt: float, out: np.ndarray | None = None) -> np.ndarray:
        """States (N+1, nq) of the model driven by U from x0."""
        X = np.empty((U.shape[0] + 1, self.robot.nq)) if out is None else out
        self.kernels.rollout(np.asarray(x0, float), U, dt, self.world, X)
        return X

    def defects(self, X: np.ndarray, U: np.ndarray, dt: float) -> np.ndarray:
        """Shooting defects ``F(X_k, U_k) (-) X_{k+1}`` (N, nx)."""
        out = np.empty((U.shape[0], self.nx))
        self.kernels.defects(X, U, dt, self.world, out)
        return out
