"""Arm-base and arm-arm collision validation with coal (through pinocchio's geometry model).

The pairs are chosen in :func:`~wbmpc.model.collision_model.collision_pairs` (the
self-collision cost uses the same). The collision objects are the URDF's collision geometry (of the whole robot: an arm from a
second URDF included, :attr:`~wbmpc.model.robot.Robot.description_urdf`): primitives as they are,
meshes as their convex hulls (coal computes the hull with qhull; a hull pair costs some 13 µs
against milliseconds for the raw triangle meshes, and coal gives hulls a penetration depth,
which it does not give BVH meshes). Checked pairs:

- every arm link against every non-arm link (the base body, its wheels and castors),
- every pair of arm links that are not adjacent in the kinematic chain,

minus pairs already in contact at the robot's initial configuration (parts that touch by
construction, like a joint housing and the next link's cylinder), and minus the pairs whose
distance no joint changes: a shoulder cylinder spinning about its own axis above the base box is
at the same distance from it at every configuration, and as the closest pair it would hide every
other one. A pair counts as *invariant* when its distance varies by less than
:data:`INVARIANT_TOLERANCE` (10 µm) over :data:`CLASSIFICATION_SAMPLES` configurations drawn
(seeded, the same every run) uniformly within the arm's joint limits; invariant pairs are kept
with their distance in :attr:`CollisionChecker.invariant_pairs` and never queried again (they
cannot come into contact). :meth:`CollisionChecker.clearances` returns the closest arm-base pair
and the closest arm-arm pair (signed distances [m]; negative: penetration depth).

A trial's monitor only needs the running minimum of these, and whether a check is in contact.
:meth:`CollisionChecker.clearances_within` gives exactly that for a fraction of the cost: each
object is covered by spheres (:func:`~wbmpc.model.scene.covering_spheres`), and a compiled
kernel bounds every pair's distance from below by its closest pair of spheres. Only the pairs
whose bound is at most the running minimum (or at most 0, where contact is possible) are
queried with coal, in the order of their bounds, until the next bound exceeds the closest
distance found. It is a branch and bound: its answer is the full query's whenever that answer
could change the minimum or count a contact.
"""

from __future__ import annotations

import warnings
from typing import NamedTuple

import coal
import numpy as np
import pinocchio as pin

from ..errors import RobotModelError
from ..model.collision_model import (CLASSIFICATION_SAMPLES, INVARIANT_TOLERANCE,
                                      collision_pairs)
from ..model.node_kinematics import KinematicChain
from ..model.robot import Robot
from ..model.scene import covering_spheres
from ..model.scene_kernels import self_pair_bounds_kernel, self_pair_bounds_scan_kernel

__all__ = ["CollisionChecker", "Clearances", "RunningClearances", "GJK_TOLERANCE",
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
    """The running minima of a sequence of checks (:meth:`CollisionChecker.scan`): per group
    the smallest clearance [m] so far and its pair (``inf`` and ``""`` before any), and the
    checks in contact (a clearance <= 0)."""

    def __init__(self):
        self.arm_base, self.arm_base_pair = np.inf, ""
        self.arm_arm, self.arm_arm_pair = np.inf, ""
        self.contacts = 0

    def update(self, closest: Clearances) -> None:
        """Take one check's :meth:`CollisionChecker.clearances_within` at the running minima."""
        if closest.arm_base < self.arm_base:
            self.arm_base, self.arm_base_pair = closest.arm_base, closest.arm_base_pair
        if closest.arm_arm < self.arm_arm:
            self.arm_arm, self.arm_arm_pair = closest.arm_arm, closest.arm_arm_pair
        self.contacts += closest.overall <= 0.0


class CollisionChecker:
    """Minimum distance between the checked link pairs of a robot at a configuration.

    Attributes:
        pairs: ``(name_a, name_b)`` of every checked pair of collision objects (the moving
            pairs, queried at every check).
        arm_base: Per checked pair, True when it is an arm link against a base part.
        invariant_pairs: ``{(name_a, name_b): distance [m]}`` of the pairs no joint moves
            (not queried).
        excluded: Pairs in contact at the initial configuration (not checked).
        compiled: :meth:`pair_bounds` by the compiled kernel (False: numpy, its reference; also
            for a robot whose root the compiled kinematics do not take).
    """

    def __init__(self, robot: Robot, compiled: bool = True):
        self.compiled = compiled
        pairs = collision_pairs(robot)
        model, geom = pairs.model, pairs.geom
        self.model, self.geom = model, geom
        self.data = model.createData()
        self.geom_data = _exact_geometry_data(geom)
        self.pairs = pairs.names
        self.arm_base = pairs.arm_base
        self.invariant_pairs = pairs.invariant
        self.excluded = pairs.excluded
        objects = geom.geometryObjects
        self._names = [f"{objects[p.first].name} / {objects[p.second].name}"
                       for p in geom.collisionPairs]
        # the same pairs split in two models, so that each query returns its own closest pair
        # (reading all 84 distance results back from Python costs 3x the queries themselves)
        self._split = []
        for keep in (self.arm_base, ~self.arm_base):
            part = geom.copy()
            part.removeAllCollisionPairs()
            names = []
            for pair, name, kept in zip(geom.collisionPairs, self._names, keep):
                if kept:
                    part.addCollisionPair(pin.CollisionPair(pair.first, pair.second))
                    names.append(name)
            self._split.append((part, _exact_geometry_data(part), names))
        self._group = np.where(self.arm_base, 0, 1).astype(np.int64)
        # per pair its two objects and its group (0 arm-base, 1 arm-arm): the bounds' kernel
        self._pair_table = np.array([[p.first, p.second, g] for p, g in
                                     zip(geom.collisionPairs, self._group)],
                                    dtype=np.int64).reshape(-1, 3)
        # the spheres covering each object, in its joint's frame (the bounds' kernel)
        centres, radii, joints, counts = [], [], [], []
        for obj in objects:
            c, r = covering_spheres(obj.geometry)
            centres.append(c @ np.array(obj.placement.rotation).T + obj.placement.translation)
            radii.append(r)
            joints += [obj.parentJoint] * len(r)
            counts.append(len(r))
        self._sphere_in_joint = np.vstack(centres)
        self._sphere_radius = np.concatenate(radii)
        self._sphere_joint = np.array(joints, dtype=np.int64)
        self._object_spheres = np.r_[0, np.cumsum(counts)].astype(np.int64)
        try:
            self._chain = KinematicChain.from_robot(robot)
        except RobotModelError:  # a root the compiled kinematics do not take: numpy bounds
            self.compiled = False
        self._bounds = np.empty(len(self.pairs))
        self._within = np.empty(2)
        self._candidate_rows = np.empty((2, len(self.pairs)), dtype=np.int64)
        # the motion bound's state (self_pair_bounds_kernel): the previous check's sphere
        # centres and joint rotations, each pair's last coal distance and travel since
        self._previous_world = np.zeros_like(self._sphere_in_joint)
        self._previous_R = np.full((len(self._chain.parents) if self.compiled else 1, 3, 3), np.nan)
        self._last_distance = np.full(len(self.pairs), -np.inf)
        self._travel = np.zeros(len(self.pairs))

    def pair_bounds(self, q: np.ndarray) -> np.ndarray:
        """(P,) lower bounds [m] of the checked pairs' distances at configuration q (order of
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
