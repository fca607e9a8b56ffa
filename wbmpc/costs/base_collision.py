"""Arm-base collision avoidance on the planar end-effector position (C_base_collision)."""

from __future__ import annotations

import math

import numpy as np

from ..jit import helper, kernel
from .barrier import RelaxedBarrier, barrier_kernel
from .cost import StateCost

__all__ = ["BaseCollision", "base_collision_kernel", "planar_end_effector"]


def planar_end_effector(kin, K: int, n_arm: int | None = None):
    """The end effector in the base frame at the first K nodes of ``kin``: ``p_base`` (K, 3)
    ``= R_b^T (p - r)`` [m], and with ``n_arm`` the arm columns of ``d(x, y)/dq`` (K, 2, n_arm)
    ``= [R_b^T dp/dq]_xy`` (the base moves p and r alike, so only the arm moves (x, y))."""
    offset = kin.ee_position[:K] - kin.base_position[:K]
    p_base = np.einsum("kji,kj->ki", kin.base_rotation[:K], offset)
    if n_arm is None:
        return p_base, None
    jac = np.einsum("kji,kjl->kil", kin.base_rotation[:K],
                    kin.ee_position_jacobian[:K, :, -n_arm:])[:, :2]
    return p_base, jac


@helper
def _base_collision(K, n_arm, ee_position, base_position, base_rotation, J_position,
                           a, b, reach, sigma, eps, kappa, delta, log_delta, weight, derivatives,
                           grad, hess, values):
    nv = J_position.shape[2]
    first = nv - n_arm
    jac = np.empty((2, n_arm))
    gb = np.empty(n_arm)
    gr = np.empty(n_arm)
    for k in range(K):
        Rb = base_rotation[k]
        d0 = ee_position[k, 0] - base_position[k, 0]
        d1 = ee_position[k, 1] - base_position[k, 1]
        d2 = ee_position[k, 2] - base_position[k, 2]
        x = Rb[0, 0] * d0 + Rb[1, 0] * d1 + Rb[2, 0] * d2
        y = Rb[0, 1] * d0 + Rb[1, 1] * d1 + Rb[2, 1] * d2
        sx = math.sqrt(x * x + eps * eps)
        sy = math.sqrt(y * y + eps * eps)
        da, db = (sx - a) / kappa, (sy - b) / kappa
        top = max(da, db)
        ea, eb = math.exp(da - top), math.exp(db - top)
        h_box = sigma * kappa * (top + math.log(ea + eb))
        wa = ea / (ea + eb)
        gbx, gby = sigma * (wa * x / sx), sigma * ((1.0 - wa) * y / sy)
        h_reach = sigma * (reach * reach - x * x - y * y)
        grx, gry = sigma * (-2.0 * x), sigma * (-2.0 * y)
        v_box, d1b, d2b = barrier_kernel(h_box, delta, log_delta)
        v_reach, d1r, d2r = barrier_kernel(h_reach, delta, log_delta)
        values[k] = weight * (v_box + v_reach)
        if not derivatives:
            continue
        for r in range(2):
            for j in range(n_arm):
                col = first + j
                jac[r, j] = (Rb[0, r] * J_position[k, 0, col] + Rb[1, r] * J_position[k, 1, col]
                             + Rb[2, r] * J_position[k, 2, col])
        for j in range(n_arm):
            gb[j] = gbx * jac[0, j] + gby * jac[1, j]
            gr[j] = grx * jac[0, j] + gry * jac[1, j]
        for i in range(n_arm):
            grad[k, first + i] += weight * (d1b * gb[i] + d1r * gr[i])
            for j in range(n_arm):
                hess[k, first + i, first + j] += weight * (d2b * gb[i] * gb[j] + d2r * gr[i] * gr[j])


@kernel
def base_collision_kernel(K, X, ee_position, ee_rotation, J_local, J_position, base_position,
                          base_rotation, data, derivatives, grad, hess, values):
    """The state kernel of :class:`BaseCollision` (the signature of :mod:`wbmpc.costs.cost`):
    ``data = [weight, a, b, reach, sigma, eps, kappa, delta, ln delta]``."""
    _base_collision(K, X.shape[1] - 7, ee_position, base_position, base_rotation, J_position,
                    data[1], data[2], data[3], data[4], data[5], data[6], data[7], data[8],
                    data[0], derivatives, grad, hess, values)


class BaseCollision(StateCost):
    r"""Relaxed barriers keeping the end effector outside the footprint and within reach.

    With ``(x, y)`` the end-effector position in the base frame [m] (a function of the arm
    joints only):

    * footprint: ``h_box = sigma * smax(sabs(x) - a, sabs(y) - b) >= 0`` where
      ``a, b`` are the footprint half extents plus ``margin``,
      ``sabs(s) = sqrt(s^2 + eps^2)`` and ``smax(a, b) = kappa * log(e^{a/kappa} + e^{b/kappa})``
      (smooth stand-ins for ``|s|`` and ``max``: the cost is C^2, as the paper asks);
    * reach: ``h_reach = sigma * (r_max^2 - x^2 - y^2) >= 0``.

    ``value = weight * (B(h_box) + B(h_reach))``; Gauss-Newton Hessian
    ``weight * sum B''(h) grad_h grad_h^T`` (positive semi-definite).

    Attributes:
        half_extents: (a, b) [m], footprint half extents plus margin.
        reach: r_max [m].
        sigma: Scale of both constraint functions [1/m resp. 1/m^2].
        smoothing: (eps, kappa) [m] of the smooth |.| and max.
    """

    name = "base_collision"
    kernel = base_collision_kernel

    def __init__(self, weight: float, footprint: tuple[float, float], reach: float,
                 barrier: RelaxedBarrier, margin: float = 0.05, sigma: float = 10.0,
                 smoothing: tuple[float, float] = (0.01, 0.02)):
        super().__init__(weight)
        self.half_extents = (0.5 * footprint[0] + margin, 0.5 * footprint[1] + margin)
        self.reach = float(reach)
        self.sigma = float(sigma)
        self.smoothing = smoothing
        self.barrier = barrier

    def constraints(self, x: np.ndarray, y: np.ndarray):
        """``(h_box, h_reach, dh_box/d(x, y), dh_reach/d(x, y))`` for planar positions [m]."""
        eps, kappa = self.smoothing
        a, b = self.half_extents
        sx = np.sqrt(x * x + eps * eps)
        sy = np.sqrt(y * y + eps * eps)
        da, db = (sx - a) / kappa, (sy - b) / kappa
        top = np.maximum(da, db)
        ea, eb = np.exp(da - top), np.exp(db - top)
        h_box = self.sigma * kappa * (top + np.log(ea + eb))
        wa = ea / (ea + eb)
        grad_box = self.sigma * np.stack([wa * x / sx, (1.0 - wa) * y / sy], axis=-1)
        h_reach = self.sigma * (self.reach**2 - x * x - y * y)
        grad_reach = self.sigma * np.stack([-2.0 * x, -2.0 * y], axis=-1)
        return h_box, h_reach, grad_box, grad_reach

    def planar_cost(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """The cost over planar end-effector positions in the base frame (paper Fig. 1a)."""
        h_box, h_reach, _, _ = self.constraints(np.asarray(x, float), np.asarray(y, float))
        return self.weight * (self.barrier.value(h_box) + self.barrier.value(h_reach))

    def evaluate(self, Q, kin, times, grad=None, hess=None):
        K = len(times)
        n_arm = Q.shape[1] - 7
        p_base, jac = planar_end_effector(kin, K, n_arm if grad is not None else None)
        x, y = p_base[:, 0], p_base[:, 1]
        h_box, h_reach, g_box, g_reach = self.constraints(x, y)
        B = self.barrier
        values = self.weight * (B.value(h_box) + B.value(h_reach))
        if grad is not None:
            gb = np.einsum("ki,kil->kl", g_box, jac)
            gr = np.einsum("ki,kil->kl", g_reach, jac)
            d1b, d1r = B.first_derivative(h_box), B.first_derivative(h_reach)
            d2b, d2r = B.second_derivative(h_box), B.second_derivative(h_reach)
            grad[:, -n_arm:] += self.weight * (d1b[:, None] * gb + d1r[:, None] * gr)
            hess[:, -n_arm:, -n_arm:] += self.weight * (
                d2b[:, None, None] * gb[:, :, None] * gb[:, None, :]
                + d2r[:, None, None] * gr[:, :, None] * gr[:, None, :]
            )
        return values

    def kernel_data(self, size: int) -> np.ndarray:
        (a, b), (eps, kappa), B = self.half_extents, self.smoothing, self.barrier
        return np.array([self.weight, a, b, self.reach, self.sigma, eps, kappa, B.delta,
                         B.log_delta])
