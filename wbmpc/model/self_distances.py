"""Signed distances between the robot's own collision objects, with their gradients: the one
implementation the self-collision cost and the trial checks share.

The pairs are :func:`~wbmpc.model.collision_model.collision_pairs`' (arm links against the
base parts and against each other; adjacent links, pairs touching at the start and pairs no
joint moves left out). For a pair (A, B) at configuration q, coal gives the signed distance d,
the witness points p_A, p_B and the unit normal n from A to B; then

    d(q + dv) ~ d + (n^T J_B(p_B) - n^T J_A(p_A)) dv,

with J_X(p) the Jacobian of the world point p fixed to X's body with respect to the tangent
state (:func:`~wbmpc.model.covering.normal_velocity_rows`).

Broad phase: both objects of a pair are covered by spheres
(:func:`~wbmpc.model.covering.covering_spheres`), and the pair's distance is bounded from below
by its closest pair of spheres (:func:`~wbmpc.model.scene_kernels.self_pair_bounds_kernel`).
Only the pairs whose bound is below the cutoff (the cost's activation distance) or below a
running minimum (the checks, with motion bounds between consecutive checks) are queried.
"""

from __future__ import annotations

import warnings
from typing import NamedTuple

import coal
import numpy as np
import pinocchio as pin

from ..errors import RobotModelError
from ..jit import is_compiled
from .collision_model import CLASSIFICATION_SAMPLES, INVARIANT_TOLERANCE, collision_pairs
from .covering import (compiled_chain_placements, compiled_normal_rows, covering_spheres,
                       moved_by_matrix, normal_velocity_rows, reference_chain_placements)
from .node_kinematics import KinematicChain
from .robot import Robot
from .scene_kernels import self_pair_bounds_kernel, self_pair_bounds_scan_kernel

__all__ = ["SelfDistances", "Clearances", "RunningClearances", "GJK_TOLERANCE",
           "INVARIANT_TOLERANCE", "CLASSIFICATION_SAMPLES"]

#: GJK's tolerance [m] in the checker's queries (coal's default of 1e-6 m would show in the
#: reported clearances' last digits).
GJK_TOLERANCE = 1e-10


def _exact_geometry_data(geom: pin.GeometryModel) -> pin.GeometryData:
    """Geometry data whose distance queries depend on the configuration alone: GJK starts from
    its default guess instead of the previous query's result (pinocchio enables that warm
    start, which makes a distance depend on the queries before it by up to GJK's tolerance), at
    :data:`GJK_TOLERANCE`."""
    data = pin.GeometryData(geom)
    for request in data.distanceRequests:
        request.gjk_initial_guess = coal.GJKInitialGuess.DefaultGuess
        with warnings.catch_warnings():  # the flag is deprecated, and pinocchio still sets it
            warnings.simplefilter("ignore", DeprecationWarning)
            request.enable_cached_gjk_guess = False
        request.gjk_tolerance = GJK_TOLERANCE
    return data


class Clearances(NamedTuple):
    """The closest moving pairs at one configuration: signed distances [m] and pair names
    (``"LINK_A_0 / LINK_B_0"``); ``inf`` and ``""`` for a group without pairs."""

    arm_base: float
    arm_base_pair: str
    arm_arm: float
    arm_arm_pair: str

    @property
    def overall(self) -> float:
        """The smaller of the two [m]."""
        return min(self.arm_base, self.arm_arm)


_NOTHING_WITHIN = Clearances(np.inf, "", np.inf, "")


class RunningClearances:
    """The running minima of a sequence of checks (:meth:`SelfDistances.scan`): per group
    the smallest clearance [m] so far and its pair (``inf`` and ``""`` before any), and the
    checks in contact (a clearance <= 0)."""

    def __init__(self):
        self.arm_base, self.arm_base_pair = np.inf, ""
        self.arm_arm, self.arm_arm_pair = np.inf, ""
        self.contacts = 0

    def update(self, closest: Clearances) -> None:
        """Take one check's :meth:`SelfDistances.clearances_within` at the running minima."""
        if closest.arm_base < self.arm_base:
            self.arm_base, self.arm_base_pair = closest.arm_base, closest.arm_base_pair
        if closest.arm_arm < self.arm_arm:
            self.arm_arm, self.arm_arm_pair = closest.arm_arm, closest.arm_arm_pair
        self.contacts += closest.overall <= 0.0


class SelfDistances:
    """Signed distances between the robot's own collision objects: the self-collision cost's
    (every pair within the cutoff at every node of a horizon, with gradients, :meth:`horizon`)
    and the trial checks' (the closest arm-base and arm-arm pairs, :meth:`clearances`, and the
    same where it matters to a running minimum, :meth:`clearances_within`, :meth:`scan`), on
    the same pairs, broad phase and coal queries.

    The collision objects are the URDF's collision geometry of the whole robot (an arm from a
    second URDF included): primitives as they are, meshes as their convex hulls. The pairs are
    :func:`~wbmpc.model.collision_model.collision_pairs`': every arm link against every
    non-arm link and every pair of arm links that are not adjacent, minus pairs in contact at
    the initial configuration and pairs whose distance no joint changes (invariant: kept with
    their distance in :attr:`invariant_pairs`, never queried); ``min_variation`` [m] leaves out
    the pairs whose distance varies by less over the sampled configurations (the cost keeps
    pairs at a margin; a pair no joint moves by more than the margin cannot be kept there);
    ``without`` leaves out the pairs named in it (``(name_a, name_b)``).

    Attributes:
        pairs: ``(name_a, name_b)`` of every pair (the moving pairs, queried when they could
            matter).
        arm_base: Per pair, True when it is an arm link against a base part.
        invariant_pairs: ``{(name_a, name_b): distance [m]}`` of the pairs no joint moves.
        excluded: Pairs in contact at the initial configuration (not checked).
        cutoff: The horizon's broad-phase distance [m] (the cost's activation).
        model, geom, data, geom_data: The collision model (pinocchio), the pairs registered in
            ``geom``; ``geom_data`` queries at :data:`GJK_TOLERANCE` from coal's default guess.
        compiled: Bounds by the compiled kernels (chosen at construction; numpy and
            pinocchio's forward kinematics otherwise, also for a robot whose root the compiled
            kinematics do not take).
    """

    def __init__(self, robot: Robot, cutoff: float = np.inf, min_variation: float = 0.0,
                 without: frozenset = frozenset()):
        self.compiled = is_compiled()
        self.cutoff = float(cutoff)
        found = collision_pairs(robot)
        model, geom = found.model, found.geom
        keep = (found.variation >= min_variation) & np.array(
            [tuple(name) not in without for name in found.names], dtype=bool).reshape(-1)
        if not keep.all():
            kept = [pin.CollisionPair(p.first, p.second)
                    for p, k in zip(geom.collisionPairs, keep) if k]
            geom = geom.copy()
            geom.removeAllCollisionPairs()
            for pair in kept:
                geom.addCollisionPair(pair)
        self.model, self.geom = model, geom
        self.data = model.createData()
        self.geom_data = _exact_geometry_data(geom)
        self.pairs = [name for name, k in zip(found.names, keep) if k]
        self.arm_base = found.arm_base[keep]
        self.invariant_pairs = found.invariant
        self.excluded = found.excluded
        self.nv = model.nv
        objects = geom.geometryObjects
        self._names = [f"{objects[p.first].name} / {objects[p.second].name}"
                       for p in geom.collisionPairs]
        # the same pairs split in two models, so that each query returns its own closest pair
        # (reading all 84 distance results back from Python costs 3x the queries themselves)
        self._split = []
        for group in (self.arm_base, ~self.arm_base):
            part = geom.copy()
            part.removeAllCollisionPairs()
            names = []
            for pair, name, kept_pair in zip(geom.collisionPairs, self._names, group):
                if kept_pair:
                    part.addCollisionPair(pin.CollisionPair(pair.first, pair.second))
                    names.append(name)
            self._split.append((part, _exact_geometry_data(part), names))
        self._group = np.where(self.arm_base, 0, 1).astype(np.int64)
        # per pair its two objects and its group (0 arm-base, 1 arm-arm): the bounds' kernel
        self._pair_table = np.array([[p.first, p.second, g] for p, g in
                                     zip(geom.collisionPairs, self._group)],
                                    dtype=np.int64).reshape(-1, 3)
        # the spheres covering each object, in its joint's frame (the bounds' kernel)
        centres, radii, joints, counts, box_centres, box_radii = [], [], [], [], [], []
        for obj in objects:
            c, r = covering_spheres(obj.geometry)
            centres.append(c @ np.array(obj.placement.rotation).T + obj.placement.translation)
            radii.append(r)
            joints += [obj.parentJoint] * len(r)
            counts.append(len(r))
            obj.geometry.computeLocalAABB()
            box_centres.append(np.array(obj.geometry.aabb_center))
            box_radii.append(float(obj.geometry.aabb_radius))
        self._sphere_in_joint = np.vstack(centres)
        self._sphere_radius = np.concatenate(radii)
        self._sphere_joint = np.array(joints, dtype=np.int64)
        self._object_spheres = np.r_[0, np.cumsum(counts)].astype(np.int64)
        self._object_joint = np.array([o.parentJoint for o in objects], dtype=np.int64)
        # each object's bounding sphere (its local AABB's): a deep penetration's fallback
        self._box_centre, self._box_radius = np.array(box_centres), np.array(box_radii)
        try:
            self._chain = KinematicChain.from_robot(robot)
        except RobotModelError:  # a root the compiled kinematics do not take: numpy bounds
            self.compiled, self._chain = False, None
        if self._chain is not None:
            self._moved_by = moved_by_matrix(self._chain)
        self._chain_placements = compiled_chain_placements if self.compiled else \
            reference_chain_placements
        self._normal_rows = compiled_normal_rows if self.compiled else normal_velocity_rows
        self._placement_buffers = None
        self._bounds = np.empty(len(self.pairs))
        self._within = np.empty(2)
        self._candidate_rows = np.empty((2, len(self.pairs)), dtype=np.int64)
        # the motion bound's state (self_pair_bounds_kernel): the previous check's sphere
        # centres and joint rotations, each pair's last coal distance and travel since
        self._previous_world = np.zeros_like(self._sphere_in_joint)
        self._previous_R = np.full((len(self._chain.parents) if self.compiled else 1, 3, 3), np.nan)
        self._last_distance = np.full(len(self.pairs), -np.inf)
        self._travel = np.zeros(len(self.pairs))

    @classmethod
    def clear_at_start(cls, robot: Robot, margin: float) -> "SelfDistances":
        """The pairs that keep ``margin`` [m]: those some joint moves by at least the margin,
        less those already closer than the margin at the robot's initial configuration (a
        default self-collision term must not push from the first step: the UR5's hull pairs
        start 13.6 mm apart)."""
        distances = cls(robot, min_variation=margin)
        if not distances.pairs:
            return distances
        at_start = distances.distances(robot.initial_configuration())
        inside = frozenset(tuple(p) for p, d in zip(distances.pairs, at_start) if d <= margin)
        return cls(robot, min_variation=margin, without=inside) if inside else distances

    # ------------------------------------------------------------------ the cost's queries
    def horizon(self, Q: np.ndarray, gradients: bool = True):
        """Every pair closer than the cutoff at every configuration of Q (K, nq):
        ``(node (P,), distance (P,) [m], gradient (P, nv) or None, pair (P,))`` with ``pair``
        the index into :attr:`pairs`, node by node and pair by pair. Where coal's EPA fails on
        a deep penetration (it returns -DBL_MAX) the pair's distance is minus the smaller
        bounding radius, along the line between the two objects' centres."""
        Q = np.ascontiguousarray(Q, dtype=float)
        cutoff = (self.cutoff, self.cutoff)
        nodes, which, values, normals, on_a, on_b = [], [], [], [], [], []
        table, oMg = self._pair_table, self.geom_data.oMg
        for k in range(len(Q)):
            _, groups = self.candidates(Q[k], cutoff)
            rows = sorted(groups[0] + groups[1])
            if not rows:
                continue
            pin.updateGeometryPlacements(self.model, self.data, self.geom, self.geom_data, Q[k])
            for p in rows:
                result = pin.computeDistance(self.geom, self.geom_data, p)
                d = result.min_distance
                if not d > -1e3:  # EPA failed: a deep penetration
                    ia, ib = table[p, 0], table[p, 1]
                    pa = oMg[ia].act(self._box_centre[ia])
                    pb = oMg[ib].act(self._box_centre[ib])
                    n = (pb - pa) / max(np.linalg.norm(pb - pa), 1e-12)
                    d = -float(min(self._box_radius[ia], self._box_radius[ib]))
                else:  # copies: the result's arrays are overwritten by the next query
                    n = np.array(result.normal)
                    pa, pb = np.array(result.getNearestPoint1()), np.array(result.getNearestPoint2())
                if d >= self.cutoff:
                    continue
                nodes.append(k)
                which.append(p)
                values.append(d)
                normals.append(n)
                on_a.append(pa)
                on_b.append(pb)
        node, pair = np.array(nodes, dtype=int), np.array(which, dtype=int)
        if not gradients:
            return node, np.array(values), None, pair
        if not nodes:
            return node, np.zeros(0), np.zeros((0, self.nv)), pair
        if self._chain is None:
            raise RobotModelError("self-distance gradients need a free-flyer root at the origin")
        oR, op = self._chain_placements(self._chain, Q, self._placement_buffers)
        self._placement_buffers = (oR, op)
        n = np.array(normals)
        joint = self._object_joint
        # both objects' rows in one call: d grows as B moves along n and A against it
        rows = self._normal_rows(self._chain, self._moved_by, oR, op, np.concatenate([node, node]),
                                 np.concatenate([joint[table[pair, 1]], joint[table[pair, 0]]]),
                                 np.array(on_b + on_a), np.concatenate([n, n]))
        grad = rows[:len(node)] - rows[len(node):]
        return node, np.array(values), grad, pair

    # ------------------------------------------------------------------ the checks' queries
    def pair_bounds(self, q: np.ndarray) -> np.ndarray:
        """(P,) lower bounds [m] of the pairs' distances at configuration q (order of
        :attr:`pairs`): ``min |c_s - c_t| - r_s - r_t`` over the spheres s covering one object
        and t covering the other. A positive bound is a true lower bound of the distance
        (compiled: :func:`~wbmpc.model.scene_kernels.self_pair_bounds_kernel`; else numpy and
        pinocchio's forward kinematics, its reference)."""
        q = np.ascontiguousarray(q, dtype=float)
        if self.compiled:
            self._candidates_compiled(q, (np.inf, np.inf), False)
            return self._bounds.copy()
        pin.forwardKinematics(self.model, self.data, q)
        R = np.array([self.data.oMi[int(j)].rotation for j in self._sphere_joint]).reshape(-1, 3, 3)
        t = np.array([self.data.oMi[int(j)].translation for j in self._sphere_joint]).reshape(-1, 3)
        world = np.einsum("sij,sj->si", R, self._sphere_in_joint) + t
        out = np.empty(len(self.pairs))
        for p, (a, b, _) in enumerate(self._pair_table):
            sa = slice(self._object_spheres[a], self._object_spheres[a + 1])
            sb = slice(self._object_spheres[b], self._object_spheres[b + 1])
            gap = (np.linalg.norm(world[sa, None] - world[None, sb], axis=-1)
                   - self._sphere_radius[sa, None] - self._sphere_radius[None, sb])
            out[p] = gap.min()
        return out

    def candidates(self, q: np.ndarray, within: tuple[float, float],
                   motion: bool = False) -> tuple[list, list]:
        """``(bounds, [group 0's candidates, group 1's])`` as floats and ints: :meth:`pair_bounds`
        at q and per group (arm-base, arm-arm) the pairs whose bound is at most ``within[g]``
        [m], in ascending order of their bounds (ties: the lower index first). ``motion``
        (compiled only): each bound is also at least the pair's motion bound, its last coal
        distance less how far its objects can have moved since
        (:func:`~wbmpc.model.scene_kernels.self_pair_bounds_kernel`; :meth:`clearances_within`
        records the distances), and a pair whose motion bound exceeds its threshold has only
        that bound."""
        q = np.ascontiguousarray(q, dtype=float)
        if self.compiled:
            counts = self._candidates_compiled(q, within, motion)
            if not (counts[0] or counts[1]):
                return [], [[], []]
            return self._bounds.tolist(), [self._candidate_rows[g, :n].tolist()
                                           for g, n in enumerate(counts)]
        bounds = self.pair_bounds(q)
        index = [np.flatnonzero((self._group == g) & (bounds <= within[g])) for g in (0, 1)]
        return bounds.tolist(), [i[np.argsort(bounds[i], kind="stable")].tolist() for i in index]

    def _candidates_compiled(self, q: np.ndarray, within, motion: bool) -> tuple[int, int]:
        """The kernel into ``self._bounds`` and ``self._candidate_rows``; returns the counts."""
        chain = self._chain
        self._within[0], self._within[1] = within
        return self_pair_bounds_kernel(q, chain.parents, chain.placement_R, chain.placement_p,
                                       chain.subspace, chain.kind, chain.q_index,
                                       self._sphere_joint, self._sphere_in_joint,
                                       self._sphere_radius, self._object_spheres, self._pair_table,
                                       self._within, self._bounds, self._candidate_rows, motion,
                                       self._previous_world, self._previous_R,
                                       self._last_distance, self._travel)

    def _distances(self, q: np.ndarray) -> np.ndarray:
        pin.computeDistances(self.model, self.data, self.geom, self.geom_data, np.asarray(q, float))
        return np.array([r.min_distance for r in self.geom_data.distanceResults])

    def distances(self, q: np.ndarray) -> np.ndarray:
        """Signed distance [m] of every checked pair (order of :attr:`pairs`)."""
        return self._distances(q)

    def link_distances(self, q: np.ndarray) -> dict[tuple[str, str], float]:
        """Minimum distance [m] per pair of links over their collision objects (the invariant
        pairs at their constant distance included)."""
        objects = self.geom.geometryObjects
        frame = {o.name: self.model.frames[o.parentFrame].name for o in objects}
        measured = zip(self.pairs, self._distances(q))
        out: dict[tuple[str, str], float] = {}
        for (a, b), d in [*measured, *self.invariant_pairs.items()]:
            key = (frame[a], frame[b])
            out[key] = min(out.get(key, np.inf), float(d))
        return out

    def clearances(self, q: np.ndarray) -> Clearances:
        """The closest arm-base and arm-arm pairs at configuration q (moving pairs only)."""
        q = np.asarray(q, float)
        closest = []
        for part, part_data, names in self._split:
            if not names:
                closest += [np.inf, ""]
                continue
            index = pin.computeDistances(self.model, self.data, part, part_data, q)
            closest += [float(part_data.distanceResults[index].min_distance), names[index]]
        return Clearances(*closest)

    def clearances_within(self, q: np.ndarray, arm_base_within: float = np.inf,
                          arm_arm_within: float = np.inf) -> Clearances:
        """:meth:`clearances` where it matters to a running minimum: a group's closest pair when
        its distance is at most ``*_within`` [m] (or the pair is in contact), else ``inf`` and
        ``""``. Only pairs whose lower bound (:meth:`pair_bounds`) is at most
        ``max(within, 0)`` are queried with coal, in the order of their bounds, until the next
        bound exceeds the closest distance found, or 0 once a pair penetrates (the spheres
        bound a distance, not a penetration depth); ties go to the lower pair index, as in
        :meth:`clearances`. A caller keeping the running minimum m of each group passes
        m; a check then queries only the pairs that come near their minimum (none, where the
        robot moves away from it).
        """
        within = (max(arm_base_within, 0.0), max(arm_arm_within, 0.0))
        q = np.ascontiguousarray(q, dtype=float)
        bounds, candidates = self.candidates(q, within, motion=True)
        if not (candidates[0] or candidates[1]):
            return _NOTHING_WITHIN
        return self._closest_of(q, bounds, candidates)

    def scan(self, Q: np.ndarray, running: RunningClearances) -> None:
        """:meth:`clearances_within` at every row of Q (K, nq) in turn, at the running minima of
        ``running``, which takes each answer (:meth:`RunningClearances.update`): a trial's
        checks, the same answers, with one kernel call per check that needs coal
        (:func:`~wbmpc.model.scene_kernels.self_pair_bounds_scan_kernel`) instead of one per
        check."""
        Q = np.ascontiguousarray(Q, dtype=float)
        if not self.compiled:
            for q in Q:
                running.update(self.clearances_within(q, running.arm_base, running.arm_arm))
            return
        chain, within = self._chain, self._within
        k = 0
        while k < len(Q):
            within[0], within[1] = max(running.arm_base, 0.0), max(running.arm_arm, 0.0)
            k, n0, n1 = self_pair_bounds_scan_kernel(
                Q, k, chain.parents, chain.placement_R, chain.placement_p, chain.subspace,
                chain.kind, chain.q_index, self._sphere_joint, self._sphere_in_joint,
                self._sphere_radius, self._object_spheres, self._pair_table, within, self._bounds,
                self._candidate_rows, True, self._previous_world, self._previous_R,
                self._last_distance, self._travel)
            if k == len(Q):
                return
            rows = self._candidate_rows
            running.update(self._closest_of(Q[k], self._bounds.tolist(),
                                            [rows[0, :n0].tolist(), rows[1, :n1].tolist()]))
            k += 1

    def _closest_of(self, q: np.ndarray, bounds: list, candidates: list) -> Clearances:
        """The branch and bound of :meth:`clearances_within` over the candidates at q."""
        pin.updateGeometryPlacements(self.model, self.data, self.geom, self.geom_data, q)
        last, travel = self._last_distance, self._travel
        closest = []
        for rows in candidates:
            best, best_pair = np.inf, -1
            for p in rows:
                if bounds[p] > max(best, 0.0):  # a penetration depth has no sphere bound
                    break
                d = pin.computeDistance(self.geom, self.geom_data, p).min_distance
                last[p] = d  # the motion bound's new origin
                travel[p] = 0.0
                if d < best or (d == best and p < best_pair):
                    best, best_pair = d, p
            closest += [float(best), self._names[best_pair] if best_pair >= 0 else ""]
        return Clearances(*closest)

    def clearance(self, q: np.ndarray) -> float:
        """Minimum signed distance [m] over the checked (moving) pairs at configuration q."""
        # computeDistances returns the index of the closest pair
        index = pin.computeDistances(self.model, self.data, self.geom, self.geom_data,
                                     np.asarray(q, float))
        return float(self.geom_data.distanceResults[index].min_distance)
