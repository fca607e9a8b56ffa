"""Collision clearances as hard state constraints of the LQ subproblem.

A relaxed barrier is a cost: past its threshold it is a quadratic that a large enough tracking
error outweighs. A :class:`StateConstraint` instead asks, at every node ``k = 1 .. N`` of the
horizon, that each clearance ``h_i(x_k) >= 0`` [m] hold; the SQP linearises it at the guess
``X_k`` as

    h_i(X_k) + grad h_i(X_k)^T dx_k + s_{k,i} >= 0,    s_{k,i} >= 0,

with a slack ``s`` that the QP's cost charges ``penalty * s + 1/2 penalty_quadratic * s^2``
(an exact penalty: for a penalty above the constraint's multiplier the slack is zero whenever
the linearised constraint can hold, so an infeasible QP still solves and says by how much it
misses). Node 0 is the measured state (``dx_0`` is fixed) and carries no rows.

Clearances:

- :class:`CollisionConstraint`: the signed distance ``d`` [m] of each robot-obstacle pair
  (:class:`~wbmpc.model.scene_distances.SceneDistances`) or robot-robot pair
  (:class:`~wbmpc.model.self_distances.SelfDistances`) closer than ``activation``, less its
  ``margin``: ``h = d - margin``, ``grad h`` from the witness points (the collision costs'
  gradients). The ``rows`` closest pairs of each node are kept.
- :class:`BaseCollisionConstraint`: the end effector outside the base's footprint (grown by
  the margin) and within reach, in the base's plane: ``h_box / sigma`` and
  ``r_max - |p_xy|`` [m], the smooth functions of
  :class:`~wbmpc.costs.base_collision.BaseCollision`.

:class:`ConstraintSet` stacks them into the fixed-size rows ``C_k dx_k >= c_low_k``
(``C`` (N+1, M, nx), ``c_low`` (N+1, M)) of :class:`~wbmpc.control.lq_problem.LQProblem`;
unused rows are zero with ``c_low = -`` :data:`INACTIVE`, so the QP's pattern never changes.
"""

from __future__ import annotations

import numpy as np

from ..costs.base_collision import BaseCollision, planar_end_effector
from ..model.node_kinematics import NodeKinematics
from ..model.scene_distances import SceneDistances
from ..model.self_distances import SelfDistances

__all__ = ["StateConstraint", "CollisionConstraint", "BaseCollisionConstraint", "ConstraintSet",
           "INACTIVE", "PENALTY", "PENALTY_QUADRATIC"]

#: The right-hand side of an unused row [m]: ``0 >= -INACTIVE`` always holds.
INACTIVE = 1e3
#: Default L1 penalty of a slack [cost per m]: well above the multipliers the paper's weights
#: produce (the tracking cost's gradient is at most ~10^2 per m), so the penalty is exact.
PENALTY = 1e4
#: Default L2 penalty of a slack [cost per m^2] (keeps the QP strictly convex in the slacks).
PENALTY_QUADRATIC = 1e2


class StateConstraint:
    """Clearances ``h(x_k) >= 0`` [m] at the nodes of a horizon.

    Attributes:
        name: The constraint's name (reports, ``binding_constraint``).
        rows: Rows per node (at most this many clearances enter the QP at one node: the
            smallest).
        penalty, penalty_quadratic: The slack's L1 [cost/m] and L2 [cost/m^2] penalties.
    """

    name = "constraint"

    def __init__(self, rows: int, penalty: float = PENALTY,
                 penalty_quadratic: float = PENALTY_QUADRATIC):
        if not (isinstance(rows, (int, np.integer)) and rows >= 1):
            raise ValueError(f"{self.name}: rows must be a positive integer, got {rows!r}")
        if not (penalty > 0 and np.isfinite(penalty)):
            raise ValueError(f"{self.name}: penalty must be positive and finite, got {penalty!r}")
        if not (penalty_quadratic >= 0 and np.isfinite(penalty_quadratic)):
            raise ValueError(f"{self.name}: penalty_quadratic must be finite and >= 0, "
                             f"got {penalty_quadratic!r}")
        self.rows = int(rows)
        self.penalty = float(penalty)
        self.penalty_quadratic = float(penalty_quadratic)

    def clearances(self, X: np.ndarray, kin: NodeKinematics, gradients: bool = True):
        """Every clearance near activation at the nodes of X (K, nq):
        ``(node (P,), h (P,) [m], grad (P, nv) or None, labels (P,) list of str)``."""
        raise NotImplementedError


class CollisionConstraint(StateConstraint):
    """Signed distances of collision pairs less a margin, ``h = d - margin >= 0`` [m].

    Attributes:
        distances: A :class:`~wbmpc.model.scene_distances.SceneDistances` (robot-scene pairs)
            or :class:`~wbmpc.model.self_distances.SelfDistances` (robot-robot pairs); its
            ``cutoff`` is set to ``activation``.
        margin: Clearance each pair keeps [m].
        activation: Pairs closer than this [m] enter the QP (> margin).
    """

    def __init__(self, name: str, distances: SceneDistances | SelfDistances, margin: float,
                 activation: float, rows: int = 12, penalty: float = PENALTY,
                 penalty_quadratic: float = PENALTY_QUADRATIC):
        self.name = name
        super().__init__(rows, penalty, penalty_quadratic)
        if not (margin >= 0 and activation > margin):
            raise ValueError(f"{name}: activation ({activation} m) must exceed the margin "
                             f"({margin} m) >= 0")
        self.distances = distances
        self.margin, self.activation = float(margin), float(activation)
        distances.cutoff = self.activation

    @classmethod
    def for_scene(cls, robot, scene, margin: float = 0.05, activation: float = 0.25,
                  rows: int = 12, **penalties) -> "CollisionConstraint":
        """Keep ``robot`` (every collision object but the wheels and castors) ``margin`` [m]
        off the obstacles of ``scene``."""
        return cls("environment_collision", SceneDistances(robot, scene), margin, activation,
                   rows, **penalties)

    @classmethod
    def for_robot(cls, robot, margin: float = 0.02, activation: float = 0.06, rows: int = 8,
                  clear_at_start: bool = False, **penalties) -> "CollisionConstraint":
        """Keep ``robot``'s arm ``margin`` [m] off its base and itself (the pairs some joint
        moves by at least the margin; with ``clear_at_start`` less those inside the margin at
        the initial configuration)."""
        distances = SelfDistances.clear_at_start(robot, margin) if clear_at_start else \
            SelfDistances(robot, min_variation=margin)
        return cls("self_collision", distances, margin, activation, rows, **penalties)

    def clearances(self, X, kin, gradients=True):
        found = self.distances.horizon(X, gradients=gradients)
        node, d, g = found[:3]
        if isinstance(self.distances, SelfDistances):
            names = self.distances.pairs
            labels = [" / ".join(names[p]) for p in found[3]]
        else:
            objects, obstacles = self.distances.last_pairs
            robot, scene = self.distances.robot_objects, self.distances.obstacles
            labels = [f"{robot[a]} / {scene[b].name}" for a, b in zip(objects, obstacles)]
        return node, d - self.margin, g, labels


class BaseCollisionConstraint(StateConstraint):
    """The end effector outside the base footprint and within reach, as two clearances per
    node [m]: ``h_box / sigma`` (the smooth distance outside the footprint grown by the
    margin, :meth:`~wbmpc.costs.base_collision.BaseCollision.constraints`) and
    ``r_max - sqrt(x^2 + y^2)``, with ``(x, y)`` the end effector in the base frame.
    Their gradients act on the arm joints only.

    Attributes:
        geometry: The :class:`~wbmpc.costs.base_collision.BaseCollision` whose footprint,
            margin, reach and smoothing define the clearances (its weight is not used).
    """

    name = "base_collision"

    def __init__(self, geometry: BaseCollision, penalty: float = PENALTY,
                 penalty_quadratic: float = PENALTY_QUADRATIC):
        super().__init__(2, penalty, penalty_quadratic)
        self.geometry = geometry

    def clearances(self, X, kin, gradients=True):
        K, n_arm = len(X), X.shape[1] - 7
        p_base, jac = planar_end_effector(kin, K, n_arm if gradients else None)
        x, y = p_base[:, 0], p_base[:, 1]
        h_box, _, g_box, _ = self.geometry.constraints(x, y)
        sigma = self.geometry.sigma
        rho = np.sqrt(x * x + y * y)
        h = np.concatenate([h_box / sigma, self.geometry.reach - rho])
        node = np.concatenate([np.arange(K), np.arange(K)])
        labels = ["end effector / base footprint"] * K + ["end effector / base reach"] * K
        if not gradients:
            return node, h, None, labels
        nv = kin.ee_position_jacobian.shape[2]
        g = np.zeros((2 * K, nv))
        g[:K, -n_arm:] = np.einsum("ki,kil->kl", g_box / sigma, jac)
        radial = -p_base[:, :2] / np.maximum(rho, 1e-9)[:, None]
        g[K:, -n_arm:] = np.einsum("ki,kil->kl", radial, jac)
        return node, h, g, labels


class ConstraintSet:
    """The hard constraints of an OCP, stacked into fixed-size QP rows on each stage.

    Rows of stage k (k = 0..N) act on ``(dx_k, du_k)``: ``C_k dx_k + Cu_k du_k >= c_low_k``.
    The first :attr:`node_rows` are the clearances at node k (k >= 1; node 0 is the measured
    state); with ``midpoints`` the next as many are the clearances halfway through stage k
    (k < N), at ``x_{k+1/2} = x_k (+) (dt/2) nu(x_k, u_k)``, linearised through that half
    step's Jacobians: ``grad h^T (A_h dx_k + B_h du_k)``. Between two nodes 0.1 s apart an arm
    link can swing round an obstacle's edge; the midpoint rows see that.

    Attributes:
        items: The constraints, in row order.
        node_rows: Rows per node (the sum of the items' ``rows``).
        size: Rows per stage, M (``node_rows``, twice that with midpoints).
        midpoints: Whether the stages carry midpoint rows.
        penalty, penalty_quadratic: (M,) each row's slack penalties.
        owner: (M,) index of the item each row belongs to.
    """

    def __init__(self, items: list[StateConstraint], midpoints: bool = True):
        if not items:
            raise ValueError("a constraint set needs at least one constraint")
        names = [c.name for c in items]
        if len(set(names)) != len(names):
            raise ValueError(f"constraint names must be unique: {names}")
        self.items = list(items)
        self.midpoints = bool(midpoints)
        owner = np.concatenate([np.full(c.rows, i) for i, c in enumerate(items)])
        self.node_rows = len(owner)
        self.owner = np.tile(owner, 2) if self.midpoints else owner
        self.size = len(self.owner)
        self.penalty = np.array([items[i].penalty for i in self.owner])
        self.penalty_quadratic = np.array([items[i].penalty_quadratic for i in self.owner])
        self._starts = np.r_[0, np.cumsum([c.rows for c in items])]

    def _fill(self, X, kin, stages, offset, C, Cu, c_low, labels, A=None, B=None, suffix=""):
        """The rows of each item's smallest clearances at the configurations X (one per stage
        of ``stages``), from column ``offset``; through the half-step Jacobians A, B when given."""
        for item, start in zip(self.items, self._starts):
            node, h, g, names = item.clearances(X, kin, gradients=True)
            if not len(node):
                continue
            order = np.lexsort((h, node))  # by configuration, then smallest clearance first
            node, h, g = node[order], h[order], g[order]
            first = np.searchsorted(node, np.arange(len(X) + 1))
            for i, k in enumerate(stages):
                lo, hi = first[i], min(first[i + 1], first[i] + item.rows)
                n = hi - lo
                if n <= 0:
                    continue
                rows = slice(offset + start, offset + start + n)
                if A is None:
                    C[k, rows] = g[lo:hi]
                else:
                    C[k, rows] = g[lo:hi] @ A[i]
                    Cu[k, rows] = g[lo:hi] @ B[i]
                c_low[k, rows] = -h[lo:hi]
                labels[k][rows] = [names[order[j]] + suffix for j in range(lo, hi)]

    def linearize(self, X: np.ndarray, kin: NodeKinematics, C: np.ndarray, Cu: np.ndarray,
                  c_low: np.ndarray, labels: list, midpoints=None) -> None:
        """Fill ``C`` (N+1, M, nx), ``Cu`` (N+1, M, nu), ``c_low`` (N+1, M) and ``labels``
        ((N+1) lists of M names, '' where unused) with the rows ``C dx + Cu du >= c_low`` of
        each item's smallest clearances: ``C = grad h``, ``c_low = -h`` at nodes 1..N of X
        (node kinematics ``kin``); with ``midpoints = (X_mid (N, nq), kin_mid, A_h (N, nx, nx),
        B_h (N, nx, nu))`` also at the stages' midpoints."""
        C.fill(0.0)
        Cu.fill(0.0)
        c_low.fill(-INACTIVE)
        for row in labels:
            row[:] = [""] * self.size
        K = len(X)
        self._fill(X[1:], _Shifted(kin, 1), range(1, K), 0, C, Cu, c_low, labels)
        if self.midpoints and midpoints is not None:
            X_mid, kin_mid, A_h, B_h = midpoints
            self._fill(X_mid, kin_mid, range(K - 1), self.node_rows, C, Cu, c_low, labels,
                       A_h, B_h, " (midway)")


class _Shifted:
    """The node kinematics of nodes ``first..`` as if they were the whole horizon."""

    def __init__(self, kin: NodeKinematics, first: int):
        for name in ("ee_position", "ee_rotation", "base_position", "base_rotation",
                     "ee_position_jacobian", "ee_jacobian_local"):
            setattr(self, name, getattr(kin, name)[first:])
