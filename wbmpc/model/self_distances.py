"""Signed distances and their gradients between the robot's own collision objects, over a horizon.

The pairs are the validation's moving pairs (:func:`~wbmpc.model.collision_model.collision_pairs`:
arm links against the base parts and against each other, adjacent links, pairs touching at the
start and pairs no joint moves left out). For a pair (A, B) at configuration q, coal gives the
signed distance d, the witness points p_A, p_B and the unit normal n from A to B; then

    d(q + dv) ~ d + (n^T J_B(p_B) - n^T J_A(p_A)) dv,

with J_X(p) the Jacobian of the world point p fixed to X's body with respect to the tangent
state (:func:`~wbmpc.model.scene.normal_velocity_rows`). All nodes are measured in one pass: the
joint placements from one compiled kinematics call, a broad phase on bounding capsules (a
cylinder or capsule of radius r and length l lies in the capsule of radius r around its axis
segment; any other shape in the zero-length capsule of its bounding sphere), whose distance
``dist(segment_A, segment_B) - r_A - r_B`` is a lower bound of d, vectorised over nodes and
pairs, and the exact distance only for the pairs whose bound is below the cutoff.
"""

from __future__ import annotations

import coal
import numpy as np

from .collision_model import collision_pairs
from .node_kinematics import KinematicChain
from .robot import Robot
from .scene import chain_placements, moved_by_matrix, normal_velocity_rows

__all__ = ["SelfDistances", "segment_distances"]


def segment_distances(p1: np.ndarray, q1: np.ndarray, p2: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Distances [m] between the segments [p1, q1] and [p2, q2], vectorised over the leading
    axes (..., 3); zero-length segments are points (Ericson, Real-Time Collision Detection,
    5.1.9: the closest parameters s, t clamped to [0, 1])."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a = np.einsum("...i,...i->...", d1, d1)
    e = np.einsum("...i,...i->...", d2, d2)
    f = np.einsum("...i,...i->...", d2, r)
    c = np.einsum("...i,...i->...", d1, r)
    b = np.einsum("...i,...i->...", d1, d2)
    tiny = 1e-12
    denom = a * e - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(denom > tiny, np.clip((b * f - c * e) / denom, 0.0, 1.0),
                     np.where(e > tiny, 0.0, np.clip(-c / a, 0.0, 1.0)))  # parallel; B a point
        s = np.where(a > tiny, s, 0.0)
        t = np.where(e > tiny, (b * s + f) / e, 0.0)
        # t outside [0, 1]: clamp it and recompute s for the clamped t
        t_clamped = np.clip(t, 0.0, 1.0)
        s = np.where((t != t_clamped) & (a > tiny), np.clip((b * t_clamped - c) / a, 0.0, 1.0), s)
    gap = p1 + d1 * s[..., None] - (p2 + d2 * t_clamped[..., None])
    return np.linalg.norm(gap, axis=-1)


class SelfDistances:
    """Robot-robot signed distances and their gradients for the self-collision cost.

    ``min_variation`` [m] leaves out the pairs whose distance varies by less over the sampled
    configurations of :func:`~wbmpc.model.collision_model.collision_pairs` (the cost keeps
    pairs at a margin; a pair no joint moves by more than the margin cannot be kept there).

    Attributes:
        pairs: ``(name_a, name_b)`` of every pair.
        cutoff: Broad-phase distance [m]: pairs whose bounding spheres are farther apart are
            not computed.
        compiled: Placements from the numba kernel (False: the numpy reference).
    """

    def __init__(self, robot: Robot, cutoff: float = np.inf, compiled: bool = True,
                 min_variation: float = 0.0):
        found = collision_pairs(robot)
        objects = found.geom.geometryObjects
        keep = found.variation >= min_variation
        self.pairs = [name for name, kept in zip(found.names, keep) if kept]
        kept_pairs = [p for p, kept in zip(found.geom.collisionPairs, keep) if kept]
        first = np.array([p.first for p in kept_pairs], dtype=int)
        second = np.array([p.second for p in kept_pairs], dtype=int)
        self._a, self._b = first, second
        self._joint = np.array([o.parentJoint for o in objects], dtype=int)
        self._shape = [o.geometry for o in objects]
        self._object_R = np.array([o.placement.rotation for o in objects])
        self._object_t = np.array([o.placement.translation for o in objects])
        # bounding capsules: segment end points in the joint's frame and radii
        ends, radius = [], []
        for o in objects:
            g = o.geometry
            if isinstance(g, (coal.Cylinder, coal.Capsule)):
                half = np.array([0.0, 0.0, g.halfLength])
                ends.append([o.placement.act(-half), o.placement.act(half)])
                radius.append(g.radius)
            else:
                g.computeLocalAABB()
                centre = o.placement.act(np.array(g.aabb_center))
                ends.append([centre, centre])
                radius.append(g.aabb_radius)
        self._ends_in_joint = np.array(ends).reshape(-1, 2, 3)
        self._radius = np.array(radius)
        self._chain = KinematicChain.from_robot(robot)
        self._moved_by = moved_by_matrix(self._chain)
        self.nv = robot.model.nv
        self.cutoff = float(cutoff)
        self.compiled = compiled
        self._buffers = None
        self._request = coal.DistanceRequest()
        self._request.enable_signed_distance = True
        self._request.gjk_tolerance = 1e-10  # distances exact enough for their gradients
        self._result = coal.DistanceResult()

    def horizon(self, Q: np.ndarray, gradients: bool = True):
        """Every pair closer than the cutoff at every configuration of Q (K, nq):
        ``(node (P,), distance (P,) [m], gradient (P, nv) or None, pair (P,))`` with ``pair``
        the index into :attr:`pairs`. Where coal's EPA fails on a deep penetration (it returns
        -DBL_MAX) the pair's distance is minus the smaller bounding radius, along the line
        between the two objects' centres."""
        Q = np.asarray(Q, float)
        oR, op = chain_placements(self._chain, Q, self.compiled, self._buffers)
        self._buffers = (oR, op)
        joint = self._joint
        R_joint = oR[:, joint]  # (K, n, 3, 3)
        ends = self._ends_in_joint[None] @ R_joint.transpose(0, 1, 3, 2) + op[:, joint, None]
        a, b = self._a, self._b
        bound = (segment_distances(ends[:, a, 0], ends[:, a, 1], ends[:, b, 0], ends[:, b, 1])
                 - self._radius[a] - self._radius[b])
        candidates = np.nonzero(bound < self.cutoff)
        if len(candidates[0]):
            # world placements of the objects of the candidate pairs' nodes, all at once
            R_world = R_joint @ self._object_R
            t_world = (R_joint @ self._object_t[..., None])[..., 0] + op[:, joint]
        nodes, which, values, normals, on_a, on_b = [], [], [], [], [], []
        result, request, shapes = self._result, self._request, self._shape
        for k, p in zip(*candidates):
            ia, ib = a[p], b[p]
            result.clear()
            d = coal.distance(shapes[ia], coal.Transform3s(R_world[k, ia], t_world[k, ia]),
                              shapes[ib], coal.Transform3s(R_world[k, ib], t_world[k, ib]),
                              request, result)
            if not d > -1e3:  # EPA failed: a deep penetration
                pa, pb = ends[k, ia].mean(axis=0), ends[k, ib].mean(axis=0)  # the capsules' centres
                n = (pb - pa) / max(np.linalg.norm(pb - pa), 1e-12)
                d = -float(min(self._radius[ia], self._radius[ib]))
            else:
                # copies: the result's arrays are overwritten by the next query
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
        n = np.array(normals)
        # both objects' rows in one call: d grows as B moves along n and A against it
        rows = normal_velocity_rows(self._chain, self._moved_by, oR, op, np.concatenate([node, node]),
                                    np.concatenate([joint[b[pair]], joint[a[pair]]]),
                                    np.array(on_b + on_a), np.concatenate([n, n]))
        grad = rows[:len(node)] - rows[len(node):]
        return node, np.array(values), grad, pair

    def distances(self, q: np.ndarray) -> np.ndarray:
        """Signed distance [m] of every pair at q (order of :attr:`pairs`; no cutoff)."""
        cutoff, self.cutoff = self.cutoff, np.inf
        try:
            _, values, _, pair = self.horizon(np.asarray(q, float)[None], gradients=False)
        finally:
            self.cutoff = cutoff
        out = np.full(len(self.pairs), np.inf)
        out[pair] = values
        return out
