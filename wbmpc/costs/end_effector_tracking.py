"""End-effector pose tracking, the paper's C_ee."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..jit import helper, kernel
from ..model.lie_kernels import jlog3, log3
from ..model.node_kinematics import NodeKinematics
from ..tasks.reference import Reference, as_reference
from .cost import StateCost

__all__ = ["EndEffectorTracking", "tracking_kernel"]


@helper
def _tracking(K, ee_position, ee_rotation, J_local, J_position, p_ref, R_ref, weight,
              position_scale, orientation_scale, derivatives, grad, hess, values):
    nv = J_local.shape[2]
    E = np.empty((3, 3))
    e = np.empty(6)
    w = np.empty(3)
    Jl = np.empty((3, 3))
    jac = np.empty((6, nv))
    for k in range(K):
        for a in range(3):
            e[a] = position_scale * (ee_position[k, a] - p_ref[k, a])
            for b in range(3):
                E[a, b] = (R_ref[k, 0, a] * ee_rotation[k, 0, b] + R_ref[k, 1, a] * ee_rotation[k, 1, b]
                           + R_ref[k, 2, a] * ee_rotation[k, 2, b])
        theta = log3(E, w)
        for a in range(3):
            e[3 + a] = orientation_scale * w[a]
        acc = 0.0
        for a in range(6):
            acc += e[a] * e[a]
        values[k] = weight * acc
        if not derivatives:
            continue
        jlog3(theta, w, Jl)
        for a in range(3):
            for b in range(nv):
                jac[a, b] = position_scale * J_position[k, a, b]
                jac[3 + a, b] = orientation_scale * (Jl[a, 0] * J_local[k, 3, b] + Jl[a, 1] * J_local[k, 4, b]
                                                     + Jl[a, 2] * J_local[k, 5, b])
        two_w = 2.0 * weight
        for b in range(nv):
            g = 0.0
            for a in range(6):
                g += jac[a, b] * e[a]
            grad[k, b] += two_w * g
            for c in range(b, nv):
                h = 0.0
                for a in range(6):
                    h += jac[a, b] * jac[a, c]
                hess[k, b, c] += two_w * h
                if c != b:
                    hess[k, c, b] += two_w * h


@kernel
def tracking_kernel(K, X, ee_position, ee_rotation, J_local, J_position, base_position,
                    base_rotation, data, derivatives, grad, hess, values):
    """The state kernel of :class:`EndEffectorTracking` (the signature of
    :mod:`wbmpc.costs.cost`): ``data = [weight, position_scale, orientation_scale,
    p_ref (n, 3), R_ref (n, 3, 3)]``, the reference sampled at the n nodes."""
    n = (data.shape[0] - 3) // 12
    p_ref = data[3:3 + 3 * n].reshape((n, 3))
    R_ref = data[3 + 3 * n:3 + 12 * n].reshape((n, 3, 3))
    _tracking(K, ee_position, ee_rotation, J_local, J_position, p_ref, R_ref, data[0], data[1],
              data[2], derivatives, grad, hess, values)


class EndEffectorTracking(StateCost):
    r"""``weight * (|p(x) - p_ref(t)|^2 + |e_O(R(x), R_ref(t))|^2)``.

    The orientation error is ``e_O = log3(R_ref^T R)`` [rad], zero when aligned and free of
    the quaternion sign ambiguity. With the LOCAL frame Jacobian ``J = [J_v; J_w]``:
    ``de_p/dx = R J_v`` and ``de_O/dx = Jlog3(R_ref^T R) J_w``. Gradient ``2 w J_e^T e``,
    Gauss-Newton Hessian ``2 w J_e^T J_e``.

    Attributes:
        reference: Time-varying end-effector reference (position [m], orientation): a
            :class:`~wbmpc.tasks.Reference`, or any callable of time [s] returning a pose
            (see :func:`~wbmpc.tasks.as_reference`).
        position_scale: Extra factor on the position error (1 = paper).
        orientation_scale: Extra factor on the orientation error (1 = paper).
    """

    name = "end_effector_tracking"
    kernel = tracking_kernel

    def __init__(self, weight: float, reference: Reference,
                 position_scale: float = 1.0, orientation_scale: float = 1.0):
        super().__init__(weight)
        self.reference = as_reference(reference)
        self.position_scale = float(position_scale)
        self.orientation_scale = float(orientation_scale)

    def errors(self, kin: NodeKinematics, times: np.ndarray, jacobians: bool):
        """Stacked error ``e`` (K, 6) and, if asked, its Jacobian (K, 6, nx)."""
        p_ref, R_ref = self.reference.sample(times)
        K = len(times)
        err = np.empty((K, 6))
        err[:, :3] = self.position_scale * (kin.ee_position[:K] - p_ref)
        E = np.matmul(R_ref.transpose(0, 2, 1), kin.ee_rotation[:K])
        for k in range(K):
            err[k, 3:] = pin.log3(E[k])
        if self.orientation_scale != 1.0:
            err[:, 3:] *= self.orientation_scale
        if not jacobians:
            return err, None
        jac = np.empty((K, 6, kin.ee_jacobian_local.shape[2]))
        jlog = np.empty((K, 3, 3))
        for k in range(K):
            jlog[k] = pin.Jlog3(E[k])
        np.matmul(jlog, kin.ee_jacobian_local[:K, 3:], out=jac[:, 3:])
        jac[:, 3:] *= self.orientation_scale
        jac[:, :3] = self.position_scale * kin.ee_position_jacobian[:K]
        return err, jac

    def evaluate(self, Q, kin, times, grad=None, hess=None):
        derivatives = grad is not None
        err, jac = self.errors(kin, times, derivatives)
        values = self.weight * np.einsum("ki,ki->k", err, err)
        if derivatives:
            grad += (2.0 * self.weight) * np.einsum("kij,ki->kj", jac, err)
            hess += (2.0 * self.weight) * np.einsum("kij,kil->kjl", jac, jac)
        return values

    def kernel_data(self, size: int) -> np.ndarray:
        data = np.zeros(3 + 12 * size)
        data[:3] = self.weight, self.position_scale, self.orientation_scale
        return data

    def update_kernel_data(self, data: np.ndarray, times: np.ndarray) -> None:
        n = (len(data) - 3) // 12
        self.reference.sample_into(times, data[3:3 + 3 * n].reshape(n, 3),
                                   data[3 + 3 * n:].reshape(n, 3, 3))
