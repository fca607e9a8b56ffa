"""Signed distances from the robot to the obstacles of its scene, with their gradients: the one
implementation the obstacle cost, the trial checks, the reports and the replays use.

At a configuration, the signed distance [m] from every robot collision object (arm links, tool,
base body; not the wheels and castors, which touch the floor by design) to every obstacle, with
the witness points and the gradient of the distance with respect to the tangent state
(pinocchio's: base twist in the base frame, then the arm joint rates):

    d(q) = signed distance between robot object a (on joint j) and obstacle b,
    grad d = -n^T J_p(q),   J_p = J_lin - [p - o_j]_x J_ang,

where p is the witness point on the robot object, n the unit normal from the robot object
towards the obstacle (coal's ``DistanceResult.normal``), and ``J = [J_lin; J_ang]`` the
LOCAL_WORLD_ALIGNED Jacobian of joint j, whose origin is ``o_j``. It is exact where the closest
points are unique (the gradient of a signed distance between convex shapes).

Broad phase: each robot object is covered by spheres
(:func:`~wbmpc.model.covering.covering_spheres`); a pair's distance is bounded from below by the
closest sphere's distance to the obstacle's surface (in closed form) minus its radius, in
compiled kernels (:mod:`~wbmpc.model.scene_kernels`). Only the pairs whose bound is below the
cutoff (the cost: its activation distance) or below a running minimum (the trial checks: a
branch and bound, with motion bounds between consecutive checks) are queried with coal.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from typing import NamedTuple

import coal
import numpy as np
import pinocchio as pin

from ..jit import choose, is_compiled
from .collision_model import robot_collision_model
from .covering import (compiled_chain_placements, compiled_normal_rows, covering_spheres,
                       moved_by_matrix, normal_velocity_rows, reference_chain_placements,
                       surface_points)
from .node_kinematics import KinematicChain
from .obstacles import Scene, mesh_bounds, point_to_shape
from .robot import Robot
from .scene_kernels import (OBSTACLE_CODES, closest_candidates_kernel,
                            closest_candidates_scan_kernel, sphere_bounds_kernel)

__all__ = ["SceneDistances", "PairDistance", "RunningDistance"]

class RunningDistance:
    """The running minimum of a sequence of checks (:meth:`SceneDistances.scan`): the smallest
    robot-obstacle distance [m] so far, its pair (``"object / obstacle"``), and the checks in
    contact (a distance <= 0)."""

    def __init__(self):
        self.distance, self.pair, self.contacts = np.inf, "", 0

    def update(self, closest: PairDistance | None) -> None:
        """Take one check's :meth:`SceneDistances.closest` within the running minimum."""
        if closest is not None:
            if closest.distance < self.distance:
                self.distance = closest.distance
                self.pair = f"{closest.robot_object} / {closest.obstacle}"
            self.contacts += closest.distance <= 0.0


class PairDistance(NamedTuple):
    """The closest robot-obstacle pair: object and obstacle names, signed distance [m], and the
    witness points on each [m, world]."""

    robot_object: str
    obstacle: str
    distance: float
    point_on_robot: np.ndarray
    point_on_obstacle: np.ndarray


def _ground_contact_links(robot: Robot) -> set[str]:
    """Links below the base's own movable joints (wheels, castors): they touch the floor."""
    root = ET.parse(robot.description_urdf).getroot()
    return {j.find("child").get("link") for j in root.findall("joint")
            if j.get("type") != "fixed" and j.find("parent").get("link") == robot.spec.base_frame
            and j.get("name") not in robot.spec.arm_joints}


class SceneDistances:
    """Signed distances and their gradients between the robot and the obstacles of a scene.

    Attributes:
        robot_objects: Names of the robot's collision objects that are checked.
        obstacles: The scene's obstacles.
        cutoff: Broad-phase distance [m]: pairs whose bounding spheres are farther apart are
            not computed (``inf``).
        compiled: Whether the compiled kernels compute placements, broad phase and
            gradients (chosen at construction, :func:`wbmpc.jit.implementation`; else numpy
            and pinocchio).
    """

    def __init__(self, robot: Robot, scene: Scene, cutoff: float = np.inf):
        self.compiled = is_compiled()
        self._chain_placements = choose(compiled_chain_placements, reference_chain_placements)
        self._normal_rows = choose(compiled_normal_rows, normal_velocity_rows)
        self._placement_buffers = self._single_buffers = None
        self._frames_stale = False  # _joint_R, _joint_t behind the compiled placements
        self._closest_buffers = None  # the bounds and candidates of _closest_candidates
        self.model, geom = robot_collision_model(robot)
        self.data = self.model.createData()
        skip = _ground_contact_links(robot)
        self._objects = [i for i, o in enumerate(geom.geometryObjects)
                         if self.model.frames[o.parentFrame].name not in skip]
        self.robot_objects = [geom.geometryObjects[i].name for i in self._objects]
        self._joint = np.array([geom.geometryObjects[i].parentJoint for i in self._objects])
        radius = []
        centre = []
        for i in self._objects:
            g = geom.geometryObjects[i].geometry
            g.computeLocalAABB()
            radius.append(g.aabb_radius)
            centre.append(np.array(g.aabb_center))
        self._radius = np.array(radius)
        # bounding-sphere centres in their joint's frame, and the joints' placements per query
        self._centre_in_joint = np.array([geom.geometryObjects[i].placement.act(c)
                                          for i, c in zip(self._objects, centre)]).reshape(-1, 3)
        # the spheres covering each object (covering_spheres), in its joint's frame
        sphere_centres, sphere_radii, owner = [], [], []
        for slot, i in enumerate(self._objects):
            obj = geom.geometryObjects[i]
            centres, radii = covering_spheres(obj.geometry)
            sphere_centres.append(centres @ np.array(obj.placement.rotation).T + obj.placement.translation)
            sphere_radii.append(radii)
            owner += [slot] * len(radii)
        self._sphere_in_joint = np.vstack(sphere_centres)
        self._sphere_radius = np.concatenate(sphere_radii)
        self._sphere_joint = self._joint[np.array(owner)]
        self._sphere_start = np.flatnonzero(np.r_[True, np.diff(owner) != 0])  # first per object
        self._sphere_owner = np.array(owner)
        self._surface_in_joint = [] if not any(o.kind == "field" for o in scene.obstacles) else [
            surface_points(geom.geometryObjects[i].geometry) @ np.array(
                geom.geometryObjects[i].placement.rotation).T + geom.geometryObjects[i].placement.translation
            for i in self._objects]
        self._joints_used, self._joint_slot = np.unique(self._joint, return_inverse=True)
        self._sphere_slot = self._joint_slot[np.array(owner)]
        self._object_shapes = [geom.geometryObjects[i].geometry for i in self._objects]
        self._object_R = np.array([geom.geometryObjects[i].placement.rotation for i in self._objects])
        self._object_t = np.array([geom.geometryObjects[i].placement.translation for i in self._objects])
        self._joint_R = np.zeros((len(self._joints_used), 3, 3))
        self._joint_t = np.zeros((len(self._joints_used), 3))
        self._centres = None
        self.obstacles = list(scene.obstacles)
        self._shapes = [o.shape() for o in self.obstacles]
        self._tf = [coal.Transform3s(o.placement.rotation, o.placement.translation) for o in self.obstacles]
        self._obstacle_centre = np.array([o.placement.translation for o in self.obstacles]).reshape(-1, 3)
        self._obstacle_R = np.array([o.placement.rotation for o in self.obstacles]).reshape(-1, 3, 3)
        self.cutoff = float(cutoff)
        self._chain = KinematicChain.from_robot(robot)
        self._moved_by = moved_by_matrix(self._chain)  # [j, i]: arm joint i moves joint j
        # the broad phase's obstacle table (scene_kernels.sphere_bounds_kernel)
        n_obstacles = len(self.obstacles)
        self._obstacle_codes = np.array([OBSTACLE_CODES[o.kind] for o in self.obstacles], dtype=np.int64)
        self._obstacle_sizes = np.zeros((n_obstacles, 3))
        self._bound_centres = np.zeros((n_obstacles, 3))
        self._bound_radii = np.zeros(n_obstacles)
        for b, obstacle in enumerate(self.obstacles):
            self._obstacle_sizes[b, :len(obstacle.size)] = obstacle.size
            if obstacle.kind in ("mesh", "convex"):
                self._bound_centres[b], self._bound_radii[b] = mesh_bounds(obstacle)
        self._has_fields = any(o.kind == "field" for o in self.obstacles)
        self._object_joint = np.ascontiguousarray(self._joint, dtype=np.int64)
        self._sphere_ranges = np.r_[self._sphere_start, len(self._sphere_radius)].astype(np.int64)
        # how far each object's covering spheres reach from its centre (the coarse test)
        self._object_reach = np.array([
            (np.linalg.norm(self._sphere_in_joint[lo:hi] - self._centre_in_joint[a], axis=1)
             + self._sphere_radius[lo:hi]).max()
            for a, (lo, hi) in enumerate(zip(self._sphere_ranges[:-1], self._sphere_ranges[1:]))])
        self._bound_buffers: dict = {}  # output arrays of the broad-phase kernel, by shape
        # one coal distance functor per (object, obstacle) ([a][b]; None for a field), and one
        # transform reused for the robot object
        self._functors = [[None if shape is None else coal.ComputeDistance(self._object_shapes[a], shape)
                           for shape in self._shapes] for a in range(len(self._objects))]
        self._robot_tf = coal.Transform3s()
        self._request = coal.DistanceRequest()
        self._request.enable_signed_distance = True
        self._request.gjk_tolerance = 1e-10  # distances exact enough for their gradients
        self._result = coal.DistanceResult()
        #: ``(robot object slot (P,), obstacle index (P,))`` of the pairs the last
        #: :meth:`horizon` returned (names: :attr:`robot_objects`, :attr:`obstacles`).
        self.last_pairs = (np.zeros(0, dtype=int), np.zeros(0, dtype=int))

    def _placements(self, q: np.ndarray) -> None:
        """Joint placements at q, the robot objects' world placements and the bounding-sphere
        centres [m] (world). Compiled: one call of
        :func:`~wbmpc.model.scene_kernels.closest_candidates_kernel` (its bounds kept for
        :meth:`_lower_bounds`); the copies of the objects' joints (``_joint_R``, ``_joint_t``)
        are made when a query needs them (:meth:`_joint_frames`)."""
        if self.compiled:
            self._closest_candidates(np.ascontiguousarray(q, dtype=float), -np.inf)
        else:
            pin.forwardKinematics(self.model, self.data, q)
            for slot, joint in enumerate(self._joints_used):
                M = self.data.oMi[int(joint)]
                self._joint_R[slot] = M.rotation
                self._joint_t[slot] = M.translation
        self._centres = None  # the objects' centres, computed when a query needs them (_centre)
        if not self.compiled or self._has_fields:  # the compiled bounds need no sphere centres
            joint_R, joint_t = self._joint_frames()
            self._sphere_centres = (np.einsum("nij,nj->ni", joint_R[self._sphere_slot],
                                              self._sphere_in_joint) + joint_t[self._sphere_slot])

    def _joint_frames(self) -> tuple[np.ndarray, np.ndarray]:
        """``(R (J, 3, 3), t (J, 3))``: the world placements of the joints the robot objects
        hang from (order of ``_joints_used``) at the last :meth:`_placements`."""
        if self._frames_stale:
            oR, op = self._single_buffers
            self._joint_R[:] = oR[0, self._joints_used]
            self._joint_t[:] = op[0, self._joints_used]
            self._frames_stale = False
        return self._joint_R, self._joint_t

    def _centre(self, a: int) -> np.ndarray:
        """World centre [m] of robot object a's bounding sphere at the last :meth:`_placements`
        (all objects' at once, on first use after the placements changed)."""
        if self._centres is None:
            joint_R, joint_t = self._joint_frames()
            self._centres = (np.einsum("nij,nj->ni", joint_R[self._joint_slot],
                                       self._centre_in_joint) + joint_t[self._joint_slot])
        return self._centres[a]

    def _object_transform(self, a: int):
        """World placement of robot object a (rotation, translation) from its joint's
        (compiled: the kernel's, from the last :meth:`_placements`)."""
        if self.compiled:
            world_R, world_t = self._object_placements
            return world_R[a], world_t[a]
        slot = self._joint_slot[a]
        R_joint = self._joint_R[slot]
        return R_joint @ self._object_R[a], R_joint @ self._object_t[a] + self._joint_t[slot]

    def _lower_bounds(self) -> np.ndarray:
        """(n_objects, n_obstacles) lower bounds [m] of the pair distances at the placements of
        the last :meth:`_placements`: over the spheres covering an object, the smallest
        distance from a sphere's centre to the obstacle minus its radius."""
        if not self.compiled or self._has_fields:
            return self._bounds(self._sphere_centres)
        return self._closest_buffers[0][:, 0, :].T

    def _bounds(self, sphere_centres: np.ndarray, fields: bool = True) -> np.ndarray:
        """:meth:`_lower_bounds` for sphere centres (..., S, 3): (..., n_objects, n_obstacles)
        (``fields=False``: field obstacles' columns left unset)."""
        lead = sphere_centres.shape[:-2]
        flat = sphere_centres.reshape(-1, 3)
        out = np.empty(lead + (len(self._objects), len(self.obstacles)))
        for b, obstacle in enumerate(self.obstacles):
            if obstacle.kind == "field" and not fields:
                continue
            if obstacle.kind == "field":
                local = (flat - self._obstacle_centre[b]) @ self._obstacle_R[b]
                distance = obstacle.field.distances(local)
            else:
                distance = point_to_shape(obstacle, self._obstacle_R[b], self._obstacle_centre[b],
                                           flat)
            gap = distance.reshape(lead + (-1,)) - self._sphere_radius
            out[..., b] = np.minimum.reduceat(gap, self._sphere_start, axis=-1)
        return out

    def _field_spheres(self, b: int, centres: np.ndarray, radii: np.ndarray):
        """For field obstacle b and spheres at centres (S, 3) [m, world] of radii (S,):
        ``(d (S,), normal (S, 3))``, d the field's distance minus the radius, normal minus the
        field's gradient in the world (towards the obstacle: a point moving along it closes
        the gap at that rate)."""
        R, c = self._obstacle_R[b], self._obstacle_centre[b]
        distance, gradient = self.obstacles[b].field.query((centres - c) @ R)
        return distance - radii, -(gradient @ R.T)

    def _candidates(self):
        """(object index into _objects, obstacle index) pairs that pass the broad phase: their
        lower bound (:meth:`_lower_bounds`) below the cutoff."""
        a, b = np.nonzero(self._lower_bounds() < self.cutoff)
        order = np.lexsort((a, b))  # obstacle by obstacle, as the pairs are listed
        return [(int(a[i]), int(b[i])) for i in order]

    def _exact(self, a: int, b: int):
        if self.obstacles[b].kind == "field":  # the closest of the object's surface points
            slot = self._joint_slot[a]
            joint_R, joint_t = self._joint_frames()
            points = self._surface_in_joint[a] @ joint_R[slot].T + joint_t[slot]
            R, c = self._obstacle_R[b], self._obstacle_centre[b]
            i = int(np.argmin(self.obstacles[b].field.distances((points - c) @ R)))
            d, normal = self._field_spheres(b, points[i:i + 1], np.zeros(1))  # its gradient
            return float(d[0]), points[i], points[i] - d[0] * normal[0], normal[0]
        R, t = self._object_transform(a)
        return self._query(a, b, R, t)

    def _exact_distance(self, a: int, b: int) -> float:
        """The distance of :meth:`_exact` alone (a shape obstacle b)."""
        R, t = self._object_transform(a)
        d = self._coal_distance(a, b, R, t)
        return float(d) if d > -1e3 else self._deep(a, b, self._centre(a))[0]

    def _query(self, a: int, b: int, R: np.ndarray, t: np.ndarray):
        """``(distance, point on the robot, point on the obstacle, normal robot -> obstacle)`` of
        robot object a at world placement (R, t) and obstacle b. Where coal's EPA fails on a
        deep penetration (it returns -DBL_MAX) the pair is "deep": minus the object's bounding
        radius, at its centre, pushed away from the obstacle's centre."""
        d = self._coal_distance(a, b, R, t)
        if not d > -1e3:
            return self._deep(a, b, self._centre(a))
        result = self._result
        return float(d), np.array(result.getNearestPoint1()), np.array(result.getNearestPoint2()), \
            np.array(result.normal)

    def _coal_distance(self, a: int, b: int, R: np.ndarray, t: np.ndarray) -> float:
        """coal's signed distance [m] of robot object a at world placement (R, t) and obstacle b
        (witness points and normal left in ``self._result``; below -1e3: EPA failed). One
        ``coal.ComputeDistance`` per pair, built on first use, and one reused transform: what
        ``coal.distance`` computes without its per-call dispatch and allocations."""
        tf = self._robot_tf
        tf.setTransform(R, t)
        result = self._result
        result.clear()
        return self._functors[a][b](tf, self._tf[b], self._request, result)

    def _deep(self, a: int, b: int, centre: np.ndarray):
        """The fallback of :meth:`_query` for a pair coal's EPA cannot measure."""
        away = self._obstacle_centre[b] - centre
        normal = away / max(np.linalg.norm(away), 1e-12)
        return -float(self._radius[a]), centre.copy(), centre.copy(), normal

    def distances(self, q: np.ndarray) -> np.ndarray:
        """(n_objects, n_obstacles) signed distances [m] at q (``inf`` beyond the cutoff)."""
        self._placements(np.asarray(q, float))
        out = np.full((len(self._objects), len(self.obstacles)), np.inf)
        for a, b in self._candidates():
            out[a, b] = self._exact(a, b)[0]
        return out

    def closest(self, q: np.ndarray, within: float = np.inf, witness_points: bool = True,
                motion_bound: bool = False) -> PairDistance | None:
        """The closest pair at q among the pairs whose lower bound is at most ``within`` [m]
        and below the cutoff (None when there is none).

        Branch and bound: pairs are computed exactly in the order of their lower bounds
        (:meth:`_lower_bounds`) until the next bound exceeds the closest distance found (or
        0, once a pair penetrates: the spheres bound a distance, not a penetration depth), so
        that usually one or two of the pairs are queried; the result is the exact minimum over
        all pairs (ties: the lower pair index, as in :meth:`distances` order). A caller
        tracking a running minimum m passes ``within=m``: a pair whose bound exceeds m cannot
        lower it, and a configuration away from the minimum then needs no exact query at all.
        ``witness_points=False``: the result's points are None (what a caller that only needs
        the distance saves: their copies out of coal's result).

        ``motion_bound`` (compiled, no field obstacles; for a caller that follows one motion,
        like the trial monitor): the bounds are also the motion bounds of
        :func:`~wbmpc.model.scene_kernels.closest_candidates_kernel`, from each pair's last
        exact distance here and how far its robot object can have moved between the calls
        since. The answer is the same; a pair that stays near a running minimum is queried
        again only once its motion could have taken it below."""
        q = np.ascontiguousarray(q, dtype=float)
        motion_bound = motion_bound and self.compiled and not self._has_fields
        if self.compiled and not self._has_fields:  # placements, bounds and order in one call
            bounds, order = self._closest_candidates(q, float(within), motion_bound)
        else:
            self._placements(q)
            bounds = self._lower_bounds()
            order = [flat for flat in np.argsort(bounds, axis=None, kind="stable").tolist()
                     if bounds.flat[flat] < self.cutoff and bounds.flat[flat] <= within]
        return self._branch_and_bound(bounds, order, witness_points, motion_bound)

    def scan(self, Q: np.ndarray, running: RunningDistance) -> None:
        """:meth:`closest` (without witness points, with the motion bound) at every row of Q
        (K, nq) in turn, within the running minimum of ``running``, which takes each answer
        (:meth:`RunningDistance.update`): a trial's checks, the same answers, with one kernel
        call per check that needs coal
        (:func:`~wbmpc.model.scene_kernels.closest_candidates_scan_kernel`) where the compiled
        query applies."""
        Q = np.ascontiguousarray(Q, dtype=float)
        if not self.compiled or self._has_fields:
            for q in Q:
                running.update(self.closest(q, within=max(running.distance, 0.0),
                                            witness_points=False, motion_bound=True))
            return
        if self._closest_buffers is None or self._single_buffers is None:
            self._closest_candidates(Q[0], -np.inf)  # the buffers, on first use
        oR, op = self._single_buffers
        bounds, candidates = self._closest_buffers
        world_R, world_t = self._object_placements
        chain = self._chain
        k = 0
        while k < len(Q):
            k, count = closest_candidates_scan_kernel(
                Q, k, chain.parents, chain.placement_R, chain.placement_p, chain.subspace,
                chain.kind, chain.q_index, self._object_joint, self._centre_in_joint,
                self._object_reach, self._sphere_ranges, self._sphere_in_joint,
                self._sphere_radius, self._obstacle_codes, self._obstacle_R,
                self._obstacle_centre, self._obstacle_sizes, self._bound_centres,
                self._bound_radii, self.cutoff, max(running.distance, 0.0), self._object_R,
                self._object_t, oR, op, bounds, candidates, world_R, world_t, True,
                *self._motion_state)
            self._frames_stale = True
            self._centres = None
            if k == len(Q):
                return
            running.update(self._branch_and_bound(bounds[:, 0, :].T, candidates[:count].tolist(),
                                                  False, True))
            k += 1

    def _branch_and_bound(self, bounds: np.ndarray, order: list[int], witness_points: bool,
                          motion_bound: bool) -> PairDistance | None:
        """:meth:`closest`'s exact queries over the candidate pairs ``order`` (flat indices, by
        their ``bounds`` (n_objects, n_obstacles))."""
        n_obstacles = len(self.obstacles)
        best, best_flat = None, -1
        for flat in order:
            a, b = divmod(flat, n_obstacles)
            # a bound is one of the distance, not of a penetration depth: below 0 go on
            if best is not None and bounds[a, b] > max(best.distance, 0.0):
                break
            if witness_points or self.obstacles[b].kind == "field":
                d, p1, p2, _ = self._exact(a, b)
            else:
                d, p1, p2 = self._exact_distance(a, b), None, None
            if motion_bound:
                last, travel = self._motion_state[2:]
                last[flat] = d
                travel[flat] = 0.0
            # ties: the lower flat index, as the full query's argmin, whatever the bounds' order
            if best is None or d < best.distance or (d == best.distance and flat < best_flat):
                best = PairDistance(self.robot_objects[a], self.obstacles[b].name, d, p1, p2)
                best_flat = flat
        return best

    def _closest_candidates(self, q: np.ndarray, within: float,
                            motion: bool = False) -> tuple[np.ndarray, list[int]]:
        """:meth:`closest`'s broad phase, compiled (no field obstacles): the joint placements
        of q (as :meth:`_placements` leaves them), the (n_objects, n_obstacles) bounds, and the
        flat indices of the pairs below the cutoff and at most ``within``, by their bounds
        (:func:`~wbmpc.model.scene_kernels.closest_candidates_kernel`); ``motion``: with the
        motion bounds (:meth:`closest`)."""
        if self._single_buffers is None:
            nj = len(self._chain.parents)
            self._single_buffers = (np.zeros((1, nj, 3, 3)), np.zeros((1, nj, 3)))
        if self._closest_buffers is None:
            n_objects = len(self._objects)
            self._closest_buffers = (np.empty((len(self.obstacles), 1, n_objects)),
                                     np.empty(len(self.obstacles) * n_objects, dtype=np.int64))
            self._object_placements = (np.empty((n_objects, 3, 3)), np.empty((n_objects, 3)))
            # the motion bound's state: the previous call's object centres and joint
            # rotations, each pair's last exact distance and its object's travel since
            n_pairs = len(self.obstacles) * n_objects
            self._motion_state = (np.zeros((n_objects, 3)),
                                  np.full((len(self._chain.parents), 3, 3), np.nan),
                                  np.full(n_pairs, -np.inf), np.zeros(n_pairs))
        oR, op = self._single_buffers
        bounds, candidates = self._closest_buffers
        world_R, world_t = self._object_placements
        chain = self._chain
        count = closest_candidates_kernel(
            q, chain.parents, chain.placement_R, chain.placement_p, chain.subspace, chain.kind,
            chain.q_index, self._object_joint, self._centre_in_joint, self._object_reach,
            self._sphere_ranges, self._sphere_in_joint, self._sphere_radius, self._obstacle_codes,
            self._obstacle_R, self._obstacle_centre, self._obstacle_sizes, self._bound_centres,
            self._bound_radii, self.cutoff, float(within), self._object_R, self._object_t,
            oR, op, bounds, candidates, world_R, world_t, motion, *self._motion_state)
        self._frames_stale = True
        self._centres = None
        return bounds[:, 0, :].T, candidates[:count].tolist()

    def distances_and_gradients(self, q: np.ndarray):
        """Every pair closer than the cutoff at q: ``(distances (P,), gradients (P, nv), pairs)``,
        the gradient with respect to the tangent state (see the module docstring)."""
        q = np.asarray(q, float)
        self._placements(q)
        close = []
        for a, b in self._candidates():
            d, p_robot, _, normal = self._exact(a, b)
            if d < self.cutoff:
                close.append((a, b, d, p_robot, normal))
        if not close:
            return np.zeros(0), np.zeros((0, self.model.nv)), []
        pin.computeJointJacobians(self.model, self.data, q)
        values = np.empty(len(close))
        grads = np.empty((len(close), self.model.nv))
        frame = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        for row, (a, b, d, p_robot, normal) in enumerate(close):
            joint = int(self._joint[a])
            J = pin.getJointJacobian(self.model, self.data, joint, frame)
            r = p_robot - self._joint_frames()[1][self._joint_slot[a]]
            values[row] = d
            grads[row] = np.cross(normal, r) @ J[3:] - normal @ J[:3]  # -n^T (J_lin - [r]x J_ang)
        return values, grads, [(a, b) for a, b, *_ in close]

    def _horizon_bounds(self, oR: np.ndarray, op: np.ndarray) -> np.ndarray:
        """(n_obstacles, K, n_objects) broad-phase lower bounds [m] (:meth:`_lower_bounds`) at
        the joint placements of K nodes; a field obstacle's rows are ``inf`` (its pairs are its
        covering spheres, see :meth:`horizon`). Compiled, a pair whose bound is at least the
        cutoff may hold a smaller (coarser) bound that is still at least the cutoff."""
        K = len(oR)
        shape = (len(self.obstacles), K, len(self._objects))
        if not self.compiled:
            joint = self._sphere_joint
            spheres = np.einsum("knab,nb->kna", oR[:, joint], self._sphere_in_joint) + op[:, joint]
            bounds = np.moveaxis(self._bounds(spheres, fields=False), -1, 0).copy()
        else:
            bounds = self._bound_buffers.get(shape)
            if bounds is None:
                bounds = self._bound_buffers[shape] = np.empty(shape)
            sphere_bounds_kernel(oR, op, self._object_joint, self._centre_in_joint, self._object_reach,
                                 self._sphere_ranges, self._sphere_in_joint, self._sphere_radius,
                                 self._obstacle_codes, self._obstacle_R, self._obstacle_centre,
                                 self._obstacle_sizes, self._bound_centres, self._bound_radii,
                                 self.cutoff, bounds)
            return bounds
        bounds[self._obstacle_codes < 0] = np.inf
        return bounds

    def horizon(self, Q: np.ndarray, gradients: bool = True):
        """Every pair closer than the cutoff at every configuration of Q (K, nq), in one pass:
        ``(node (P,), distance (P,), gradient (P, nv) or None)``. The joint placements of all
        nodes come from one vectorised kinematics pass (:func:`~wbmpc.model.covering.chain_placements`), the broad
        phase is vectorised over nodes, objects and obstacles (compiled:
        :func:`~wbmpc.model.scene_kernels.sphere_bounds_kernel`), and the exact distances and
        the point Jacobians (base columns ``[R_b, -[p - o_b]x R_b]``, arm joint i
        ``a_i x (p - o_i)``) are computed only for the pairs that pass."""
        Q = np.asarray(Q, float)
        K, nv = len(Q), self.model.nv
        oR, op = self._chain_placements(self._chain, Q, self._placement_buffers)
        self._placement_buffers = (oR, op)
        joint = self._joint
        # obstacle by obstacle, node by node, object by object: the order the pairs are summed in
        pair_b, pair_k, pair_a = np.nonzero(self._horizon_bounds(oR, op) < self.cutoff)
        if not len(pair_k) and not self._has_fields:  # nothing near: what the full pass returns
            self.last_pairs = (np.zeros(0, dtype=int), np.zeros(0, dtype=int))
            return np.zeros(0, dtype=int), np.zeros(0), np.zeros((0, nv)) if gradients else None
        # the objects' world placements, batched (numpy's matmul rounds a stack as it rounds
        # each matrix: the same bits as one product per pair)
        pair_joint = joint[pair_a]
        joint_R = oR[pair_k, pair_joint]
        object_R = joint_R @ self._object_R[pair_a]
        object_t = (joint_R @ self._object_t[pair_a][:, :, None])[:, :, 0] + op[pair_k, pair_joint]
        P = len(pair_k)
        distance, witness, normal_out = np.empty(P), [], np.empty((P, 3))
        # the exact distances: coal, one functor per pair, the loop kept lean (it is the cost);
        # the witness points and normals only for gradients (a cost evaluation needs neither)
        functors, tf, request, result = self._functors, self._robot_tf, self._request, self._result
        obstacle_tf, set_transform = self._tf, tf.setTransform
        centres = None  # the objects' bounding-sphere centres, only for a deep penetration
        for i, (a, b, R, t) in enumerate(zip(pair_a.tolist(), pair_b.tolist(), list(object_R), list(object_t))):
            functor = functors[a][b]
            set_transform(R, t)
            result.clear()
            d = functor(tf, obstacle_tf[b], request, result)
            if not d > -1e3:
                if centres is None:
                    centres = np.einsum("knab,nb->kna", oR[:, joint], self._centre_in_joint) + op[:, joint]
                d, p_robot, _, normal = self._deep(a, b, centres[pair_k[i], a])
                witness.append(p_robot)
                normal_out[i] = normal
            elif gradients:
                witness.append(result.getNearestPoint1())  # a copy
                normal_out[i] = result.normal  # a view into the result: copied here
            distance[i] = d
        close = distance < self.cutoff
        nodes, values, objects = [pair_k[close]], [distance[close]], [pair_a[close]]
        obstacles_of = [pair_b[close]]
        normals = [normal_out[close]]
        points = [np.array(witness).reshape(-1, 3)[close]] if gradients else []
        if self._has_fields:
            spheres = (np.einsum("knab,nb->kna", oR[:, self._sphere_joint], self._sphere_in_joint)
                       + op[:, self._sphere_joint])
        for b, obstacle in enumerate(self.obstacles):
            if obstacle.kind != "field":
                continue  # a field's pairs: every covering sphere within the cutoff
            flat_centres = spheres.reshape(-1, 3)
            d, normal = self._field_spheres(b, flat_centres, np.tile(self._sphere_radius, K))
            flat = np.flatnonzero(d < self.cutoff)
            node_of, sphere_of = np.divmod(flat, len(self._sphere_radius))
            nodes.append(node_of)
            values.append(d[flat])
            objects.append(self._sphere_owner[sphere_of])
            obstacles_of.append(np.full(len(flat), b))
            normals.append(normal[flat])
            points.append(flat_centres[flat])
        node = np.concatenate(nodes).astype(int)
        value = np.concatenate(values)
        self.last_pairs = (np.concatenate(objects).astype(int), np.concatenate(obstacles_of).astype(int))
        if not gradients:
            return node, value, None
        if not len(node):
            return node, np.zeros(0), np.zeros((0, nv))
        object_joint = joint[np.concatenate(objects)]
        point, unit_normal = np.concatenate(points), np.concatenate(normals)
        rows = self._normal_rows(self._chain, self._moved_by, oR, op, node, object_joint, point,
                                 unit_normal)
        grad = -rows  # the robot's point moving along the normal closes the gap
        return node, value, grad
