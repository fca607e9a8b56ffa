"""Obstacle avoidance: a relaxed barrier on the signed distance from the robot to each obstacle.

For each pair (robot collision object a, obstacle b) with signed distance ``d_ab(q)`` [m]
(coal, :class:`~wbmpc.model.scene_distances.SceneDistances`) and ``h = d_ab - margin``:

    c_ab(h) = B(h) - B(h_on) - B'(h_on) (h - h_on)   for h < h_on,   0 otherwise,

with B the relaxed barrier of the paper (eq. 2, threshold ``delta``) and
``h_on = activation - margin``. A pair enters the cost when it comes closer than ``activation``
[m]; ``c_ab`` and its slope are zero there, so the cost is C^1 as pairs enter and leave, and
convex in h (B lies above its tangent), so it is non-negative and grows as the gap closes.
The cost at a node is ``weight * sum_ab c_ab``; its gradient ``weight * c'(h) grad d``, its
Gauss-Newton Hessian ``weight * B''(h) grad d grad d^T`` (grad d from the witness points and
the joint Jacobians there). All nodes are measured in one pass
(:meth:`~wbmpc.model.scene_distances.SceneDistances.horizon`); pairs whose bounding sphere stays farther
than ``activation`` from the obstacle are not computed (the broad phase).
"""

from __future__ import annotations

import numpy as np

from ..jit import choose, kernel
from ..model.node_kinematics import NodeKinematics
from ..model.scene_distances import SceneDistances
from ..model.self_distances import SelfDistances
from .barrier import RelaxedBarrier
from .cost import StateCost

__all__ = ["EnvironmentCollision", "SelfCollision", "barrier_pairs_kernel", "barrier_pairs"]


@kernel
def barrier_pairs_kernel(node, h, log_h, delta, log_delta, h_on, b_on, db_on, weight, g,
                         values, grad, hess, derivatives):
    """The pair costs of :meth:`EnvironmentCollision.pair_cost` at gaps h [m] (``log_h`` =
    ``log(max(h, delta))``, numpy's, so that the values round as the reference's), summed into
    their nodes pair by pair in order, as ``np.add.at`` does: ``values[k] += w c_p``,
    ``grad[k] += (w c'_p) g_p``, ``hess[k] += ((w c''_p) g_p) g_p^T`` for each pair p at node
    k = node[p]. Each operation is the reference's, in its order (the same bits)."""
    for p in range(node.shape[0]):
        k = node[p]
        c = dc = ddc = 0.0
        if h[p] < h_on:
            if h[p] > delta:
                value, slope, curvature = -log_h[p], -1.0 / h[p], 1.0 / (h[p] * h[p])
            else:
                r = (h[p] - 2 * delta) / delta
                value = -log_delta + 0.5 * (r * r) - 0.5
                slope, curvature = (h[p] - 2 * delta) / (delta * delta), 1.0 / (delta * delta)
            c = value - b_on - db_on * (h[p] - h_on)
            dc = slope - db_on
            ddc = curvature
        values[k] += weight * c
        if not derivatives:
            continue
        slope = weight * dc
        curvature = weight * ddc
        for a in range(g.shape[1]):
            grad[k, a] += slope * g[p, a]
            scaled = curvature * g[p, a]
            for b in range(g.shape[1]):
                hess[k, a, b] += scaled * g[p, b]


def _pair_cost(barrier: RelaxedBarrier, h: np.ndarray, h_on: float, b_on: float, db_on: float):
    """``(c, c', c'')`` of the pair cost at gaps h [m] (zero from ``h_on`` on)."""
    on = h < h_on
    c = np.where(on, barrier.value(h) - b_on - db_on * (h - h_on), 0.0)
    dc = np.where(on, barrier.first_derivative(h) - db_on, 0.0)
    ddc = np.where(on, barrier.second_derivative(h), 0.0)
    return c, dc, ddc


def barrier_pairs(node, h, log_h, delta, log_delta, h_on, b_on, db_on, weight, g, values, grad,
                  hess, derivatives):
    """The reference implementation of :func:`barrier_pairs_kernel`: :func:`_pair_cost` of
    each pair, summed into its node by ``np.add.at`` (``log_h``, ``log_delta``: unused)."""
    c, dc, ddc = _pair_cost(RelaxedBarrier(delta), h, h_on, b_on, db_on)
    np.add.at(values, node, weight * c)
    if derivatives:
        np.add.at(grad, node, (weight * dc)[:, None] * g)
        np.add.at(hess, node, (weight * ddc)[:, None, None] * g[:, :, None] * g[:, None, :])


#: Placeholders for the kernel when only values are wanted.
_NO_GRADIENTS, _NO_GRAD, _NO_HESS = np.zeros((0, 0)), np.zeros((0, 0)), np.zeros((0, 0, 0))


class EnvironmentCollision(StateCost):
    """Relaxed-barrier obstacle avoidance over every robot object and obstacle.

    Attributes:
        distances: The robot-scene distance queries (its ``cutoff`` is ``activation``).
        margin: Clearance the barrier keeps [m].
        activation: Distance [m] below which a pair enters the cost (> margin).
        barrier: The relaxed barrier on ``h = d - margin`` [m].
    """

    name = "environment_collision"

    def __init__(self, weight: float, distances: SceneDistances, barrier: RelaxedBarrier,
                 margin: float = 0.05, activation: float = 0.25):
        super().__init__(weight)
        if not activation > margin:
            raise ValueError(f"{self.name.replace('_', ' ')}: activation ({activation} m) must exceed "
                             f"the margin ({margin} m)")
        self.distances = distances
        distances.cutoff = float(activation)
        self.margin, self.activation = float(margin), float(activation)
        self.barrier = barrier
        self._h_on = self.activation - self.margin
        self._b_on = float(barrier.value(np.array([self._h_on]))[0])
        self._db_on = float(barrier.first_derivative(np.array([self._h_on]))[0])
        self._pairs = choose(barrier_pairs_kernel, barrier_pairs)

    @classmethod
    def for_scene(cls, robot, scene, weight: float = 1e-2, margin: float = 0.05,
                  activation: float = 0.25, delta: float = 0.01) -> "EnvironmentCollision":
        """The term keeping ``robot`` (every collision object but the wheels and castors)
        ``margin`` [m] off the obstacles of ``scene``; pairs enter within ``activation`` [m];
        ``delta`` [m] is the barrier's threshold."""
        return cls(weight, SceneDistances(robot, scene), RelaxedBarrier(delta), margin=margin,
                   activation=activation)

    def pair_cost(self, h: np.ndarray):
        """``(c, c', c'')`` of each pair at gaps h [m] (zero beyond ``activation - margin``)."""
        return _pair_cost(self.barrier, np.asarray(h, float), self._h_on, self._b_on, self._db_on)

    def evaluate(self, Q: np.ndarray, kin: NodeKinematics, times: np.ndarray,
                 grad: np.ndarray | None = None, hess: np.ndarray | None = None) -> np.ndarray:
        values = np.zeros(len(Q))
        derivatives = grad is not None
        node, d, g = self.distances.horizon(Q, gradients=derivatives)[:3]
        if not len(d):
            return values
        h = d - self.margin
        b = self.barrier
        log_h = np.log(np.maximum(h, b.delta))
        if derivatives:
            self._pairs(node, h, log_h, b.delta, b.log_delta, self._h_on, self._b_on, self._db_on,
                        self.weight, g, values, grad, hess, True)
        else:
            self._pairs(node, h, log_h, b.delta, b.log_delta, self._h_on, self._b_on, self._db_on,
                        self.weight, _NO_GRADIENTS, values, _NO_GRAD, _NO_HESS, False)
        return values


class SelfCollision(EnvironmentCollision):
    """Relaxed-barrier self-collision avoidance: the same pair cost as
    :class:`EnvironmentCollision` on the signed distances between the robot's own collision
    objects (:class:`~wbmpc.model.self_distances.SelfDistances`: arm links against the base
    parts and against each other, the non-adjacent pairs some joint moves, as OCS2's
    self-collision constraint takes them), the gradient ``n^T (J_B(p_B) - J_A(p_A))`` from the
    witness points of both objects.

    Attributes:
        distances: The robot-robot distance queries (its ``cutoff`` is ``activation``).
    """

    name = "self_collision"

    @classmethod
    def for_robot(cls, robot, weight: float = 1e-2, margin: float = 0.02,
                  activation: float = 0.06, delta: float = 0.01,
                  clear_at_start: bool = False) -> "SelfCollision":
        """The term keeping ``robot``'s arm ``margin`` [m] off its base and itself (the pairs
        whose distance some joint changes by at least the margin; with ``clear_at_start``
        less those inside the margin at the initial configuration); pairs enter within
        ``activation`` [m]."""
        distances = SelfDistances.clear_at_start(robot, margin) if clear_at_start else \
            SelfDistances(robot, min_variation=margin)
        return cls(weight, distances, RelaxedBarrier(delta), margin=margin, activation=activation)
