"""Compiled (numba) kernels of the distance queries (:mod:`~wbmpc.model.scene_distances`).

Two loops of :meth:`~wbmpc.model.scene_distances.SceneDistances.horizon` run here, over every node of a
horizon at once; the numpy versions in :mod:`~wbmpc.model.scene_distances` stay as their reference
(tests compare the two):

- the broad phase (:func:`sphere_bounds_kernel`): the world centres of the spheres covering
  each robot object, from the joint placements, and the signed distance from each centre to
  each primitive obstacle minus the sphere's radius, minimised over an object's spheres: a
  lower bound of the object-obstacle distance;
- the gradient rows (:func:`normal_velocity_rows_kernel`): ``n^T J_p``, the velocity along a
  unit normal n of a point p fixed to a joint's body per unit of tangent velocity.

A third serves the trial monitor's self-collision check
(:class:`~wbmpc.model.self_distances.SelfDistances`): the same kind of lower bound for the
robot's own collision pairs, sphere against sphere (:func:`self_pair_bounds_kernel`).

The exact distances of the pairs that pass stay coal's (called from Python).
"""

from __future__ import annotations

import numpy as np

from ..jit import inline_helper, kernel
from .node_kinematics import _joint_placements

__all__ = ["OBSTACLE_CODES", "MOTION_MARGIN", "sphere_bounds_kernel",
           "normal_velocity_rows_kernel", "self_pair_bounds_kernel", "self_pair_bounds_scan_kernel",
           "closest_candidates_kernel", "closest_candidates_scan_kernel"]

#: Obstacle kinds as the broad-phase kernel takes them; a field (-1) is left to numpy.
OBSTACLE_CODES = {"plane": 0, "sphere": 1, "mesh": 2, "convex": 2, "capsule": 3, "box": 4,
                  "cylinder": 5, "field": -1}


@inline_helper
def _point_to_obstacle(code, s0, s1, s2, bx, by, bz, bound_radius, x, y, z):
    """Signed distance [m] from the point (x, y, z), in an obstacle's frame, to its surface
    (negative inside), the obstacle's sizes (s0, s1, s2) as :class:`~wbmpc.model.obstacles.Obstacle`
    has them; a mesh or convex obstacle (code 2): to its bounding sphere (centre (bx, by, bz),
    radius ``bound_radius``)."""
    if code == 0:  # half-space z <= 0
        return z
    if code == 1:
        return np.sqrt(x * x + y * y + z * z) - s0
    if code == 2:
        dx, dy, dz = x - bx, y - by, z - bz
        return np.sqrt(dx * dx + dy * dy + dz * dz) - bound_radius
    if code == 3:  # capsule: distance to its axis segment
        half = 0.5 * s1
        dz = z - min(max(z, -half), half)
        return np.sqrt(x * x + y * y + dz * dz) - s0
    if code == 4:  # box: the exterior distance plus the (negative) interior one
        ex = abs(x) - 0.5 * s0
        ey = abs(y) - 0.5 * s1
        ez = abs(z) - 0.5 * s2
        ox, oy, oz = max(ex, 0.0), max(ey, 0.0), max(ez, 0.0)
        return np.sqrt(ox * ox + oy * oy + oz * oz) + min(max(ex, max(ey, ez)), 0.0)
    # cylinder (code 5): radial and axial excess
    er = np.sqrt(x * x + y * y) - s0
    ea = abs(z) - 0.5 * s1
    o_r, o_a = max(er, 0.0), max(ea, 0.0)
    return np.sqrt(o_r * o_r + o_a * o_a) + min(max(er, ea), 0.0)


@inline_helper
def _obstacle_gap(b, codes, obstacle_R, obstacle_centre, sizes, bound_centres, bound_radii, wx, wy, wz):
    """Signed distance [m] from the world point (wx, wy, wz) to obstacle b."""
    dx = wx - obstacle_centre[b, 0]
    dy = wy - obstacle_centre[b, 1]
    dz = wz - obstacle_centre[b, 2]
    lx = obstacle_R[b, 0, 0] * dx + obstacle_R[b, 1, 0] * dy + obstacle_R[b, 2, 0] * dz
    ly = obstacle_R[b, 0, 1] * dx + obstacle_R[b, 1, 1] * dy + obstacle_R[b, 2, 1] * dz
    lz = obstacle_R[b, 0, 2] * dx + obstacle_R[b, 1, 2] * dy + obstacle_R[b, 2, 2] * dz
    return _point_to_obstacle(codes[b], sizes[b, 0], sizes[b, 1], sizes[b, 2], bound_centres[b, 0],
                              bound_centres[b, 1], bound_centres[b, 2], bound_radii[b], lx, ly, lz)


@kernel
def sphere_bounds_kernel(oR, op, object_joint, object_centre, object_reach, sphere_start,
                         sphere_in_joint, sphere_radius, codes, obstacle_R, obstacle_centre, sizes,
                         bound_centres, bound_radii, cutoff, out):
    """Broad-phase lower bounds over K nodes into ``out`` (n_obstacles, K, n_objects):
    ``out[b, k, a] = min_s (d_b(c_s) - r_s)`` over the spheres s of object a, with
    ``c_s = oR[k, j_a] c_s^j + op[k, j_a]`` and d_b the signed distance to obstacle b
    (:func:`_point_to_obstacle`, evaluated in its frame: ``R_b^T (c - o_b)``); a field
    obstacle's (code -1) entries are ``inf``.

    An object first: every d_b here is 1-Lipschitz, so ``d_b(c_a) - reach_a`` (c_a the object's
    centre, ``reach_a = max_s |c_s - c_a| + r_s``) bounds each of its spheres' gaps from below;
    where that is already at least ``cutoff`` it is stored instead (the pair fails the broad
    phase either way) and the spheres are skipped.

    Args:
        oR, op: (K, nj, 3, 3), (K, nj, 3) joint placements per node.
        object_joint, object_centre, object_reach: per robot object its joint, its centre in
            that joint's frame [m] and the reach of its spheres about it [m].
        sphere_start: (n_objects + 1,) the objects' ranges in the sphere arrays;
            sphere_in_joint, sphere_radius: each covering sphere's centre in its object's joint
            frame and radius [m].
        codes: (n_obstacles,) :data:`OBSTACLE_CODES`; obstacle_R, obstacle_centre: their
            placements; sizes: (n_obstacles, 3) their sizes (zero-padded); bound_centres,
            bound_radii: a mesh's bounding sphere in its frame.
        cutoff: The broad-phase distance [m] (``inf``: no skipping).
    """
    K = oR.shape[0]
    n_obstacles = codes.shape[0]
    # scalars and full indices only: an array view per iteration costs reference counting
    for k in range(K):
        for a in range(object_joint.shape[0]):
            j = object_joint[a]
            cx, cy, cz = object_centre[a, 0], object_centre[a, 1], object_centre[a, 2]
            ox = oR[k, j, 0, 0] * cx + oR[k, j, 0, 1] * cy + oR[k, j, 0, 2] * cz + op[k, j, 0]
            oy = oR[k, j, 1, 0] * cx + oR[k, j, 1, 1] * cy + oR[k, j, 1, 2] * cz + op[k, j, 1]
            oz = oR[k, j, 2, 0] * cx + oR[k, j, 2, 1] * cy + oR[k, j, 2, 2] * cz + op[k, j, 2]
            for b in range(n_obstacles):
                if codes[b] < 0:
                    out[b, k, a] = np.inf
                    continue
                coarse = _obstacle_gap(b, codes, obstacle_R, obstacle_centre, sizes, bound_centres,
                                       bound_radii, ox, oy, oz) - object_reach[a]
                if coarse >= cutoff:
                    out[b, k, a] = coarse
                    continue
                best = np.inf
                for s in range(sphere_start[a], sphere_start[a + 1]):
                    cx, cy, cz = sphere_in_joint[s, 0], sphere_in_joint[s, 1], sphere_in_joint[s, 2]
                    wx = oR[k, j, 0, 0] * cx + oR[k, j, 0, 1] * cy + oR[k, j, 0, 2] * cz + op[k, j, 0]
                    wy = oR[k, j, 1, 0] * cx + oR[k, j, 1, 1] * cy + oR[k, j, 1, 2] * cz + op[k, j, 1]
                    wz = oR[k, j, 2, 0] * cx + oR[k, j, 2, 1] * cy + oR[k, j, 2, 2] * cz + op[k, j, 2]
                    gap = _obstacle_gap(b, codes, obstacle_R, obstacle_centre, sizes, bound_centres,
                                        bound_radii, wx, wy, wz) - sphere_radius[s]
                    if gap < best:
                        best = gap
                out[b, k, a] = best


@kernel
def normal_velocity_rows_kernel(kind, subspace, v_index, moved_by, oR, op, node, joint, p, n, rows):
    """Rows ``n_p^T J_p`` (see :func:`~wbmpc.model.covering.normal_velocity_rows`) into ``rows``
    (P, nv): the base's columns ``n^T R_b`` and ``(R_b^T (p - o_b)) x (R_b^T n)``, an arm joint i
    that moves the point's body ``n . (a_i x (p - o_i))`` (revolute) or ``n . a_i`` (prismatic),
    with ``a_i`` the joint's axis in the world. The sums run in the reference's order (the same
    rounding, so that results computed either way are bit-identical)."""
    nj = kind.shape[0]
    for r in range(node.shape[0]):
        k = node[r]
        Rb, ob = oR[k, 1], op[k, 1]
        for c in range(rows.shape[1]):
            rows[r, c] = 0.0
        px, py, pz = p[r, 0], p[r, 1], p[r, 2]
        nx, ny, nz = n[r, 0], n[r, 1], n[r, 2]
        for b in range(3):
            rows[r, b] = nx * Rb[0, b] + ny * Rb[1, b] + nz * Rb[2, b]
        dx, dy, dz = px - ob[0], py - ob[1], pz - ob[2]
        lx = dx * Rb[0, 0] + dy * Rb[1, 0] + dz * Rb[2, 0]
        ly = dx * Rb[0, 1] + dy * Rb[1, 1] + dz * Rb[2, 1]
        lz = dx * Rb[0, 2] + dy * Rb[1, 2] + dz * Rb[2, 2]
        mx = nx * Rb[0, 0] + ny * Rb[1, 0] + nz * Rb[2, 0]
        my = nx * Rb[0, 1] + ny * Rb[1, 1] + nz * Rb[2, 1]
        mz = nx * Rb[0, 2] + ny * Rb[1, 2] + nz * Rb[2, 2]
        rows[r, 3] = ly * mz - lz * my
        rows[r, 4] = lz * mx - lx * mz
        rows[r, 5] = lx * my - ly * mx
        for i in range(2, nj):
            if not moved_by[joint[r], i]:
                continue
            Ri, oi = oR[k, i], op[k, i]
            if kind[i] == 4:  # prismatic: the point moves along the joint's axis
                S = subspace[i]
                vx = Ri[0, 0] * S[0] + Ri[0, 1] * S[1] + Ri[0, 2] * S[2]
                vy = Ri[1, 0] * S[0] + Ri[1, 1] * S[1] + Ri[1, 2] * S[2]
                vz = Ri[2, 0] * S[0] + Ri[2, 1] * S[1] + Ri[2, 2] * S[2]
            else:  # revolute: a_i x (p - o_i)
                S = subspace[i]
                ax = Ri[0, 0] * S[3] + Ri[0, 1] * S[4] + Ri[0, 2] * S[5]
                ay = Ri[1, 0] * S[3] + Ri[1, 1] * S[4] + Ri[1, 2] * S[5]
                az = Ri[2, 0] * S[3] + Ri[2, 1] * S[4] + Ri[2, 2] * S[5]
                ex, ey, ez = px - oi[0], py - oi[1], pz - oi[2]
                vx = ay * ez - az * ey
                vy = az * ex - ax * ez
                vz = ax * ey - ay * ex
            # summed as numpy's einsum sums a contiguous 3-vector dot (two lanes): the same bits
            rows[r, v_index[i]] = (nx * vx + nz * vz) + ny * vy


#: Slack [m] of the motion bound (:func:`self_pair_bounds_kernel`): coal's distances are
#: exact to GJK's tolerance (1e-10 m), and a bound within this of the threshold is not trusted.
MOTION_MARGIN = 1e-8


@kernel
def self_pair_bounds_kernel(q, parents, placement_R, placement_p, subspace, kind, q_index,
                            sphere_joint, sphere_in_joint, sphere_radius, object_spheres, pairs,
                            within, bounds, candidates, motion, previous_world, previous_R,
                            last_distance, travel):
    """Lower bounds [m] of the distances of a robot's own collision pairs at configuration q,
    and per group g the pairs whose bound is at most ``within[g]``, in ascending order of their
    bounds (ties: the lower index first).

    The sphere bound, from the spheres covering each collision object
    (:func:`~wbmpc.model.covering.covering_spheres`): ``min_{s in A, t in B} |c_s - c_t| - r_s -
    r_t`` for pair p = (A, B), with the sphere centres ``c_s = oR[j_s] c_s^j + op[j_s]`` at the
    joint placements of q. The union of an object's spheres contains it, so two objects are at
    least that far apart whenever the bound is positive (it says nothing finer about a
    penetration).

    With ``motion``, also the motion bound ``last_distance[p] - travel[p]`` (less
    :data:`MOTION_MARGIN`), where the caller sets ``last_distance[p]`` to a coal distance of
    the pair and ``travel[p]`` to 0 when it queries the pair, and every call adds to
    ``travel[p]`` how far any point of either object can have moved since the previous call:
    for an object on joint j, ``max_s |c_s - c_s'| + r_s ||oR_j - oR_j'||_F`` over its spheres
    (a point ``c_s^j + e``, ``|e| <= r_s``, moves by ``(c_s - c_s') + (oR_j - oR_j') e``; the
    Frobenius norm bounds the spectral one). A distance changes by at most the two objects'
    displacements, so while the pair is apart the motion bound holds at every call; the sphere
    loop of a pair whose motion bound already exceeds its threshold is skipped. The previous
    call's centres and rotations are kept in ``previous_world`` and ``previous_R`` (a first
    call: ``previous_R[0, 0, 0]`` NaN, travel infinite).

    Args:
        q: (nq,) configuration; parents ... q_index: the :class:`~wbmpc.model.node_kinematics.
            KinematicChain` arrays.
        sphere_joint, sphere_in_joint, sphere_radius: (S,) each sphere's joint, (S, 3) its
            centre in that joint's frame [m], (S,) its radius [m].
        object_spheres: (n_objects + 1,) each object's range in the sphere arrays.
        pairs: (P, 3) per pair its two objects and its group (0 or 1).
        within: (2,) each group's threshold [m].
        bounds: (P,) output; candidates: (2, P) output, row g's first entries the candidates.
        motion: Whether to use (and update) the motion bound's state: ``previous_world`` (S, 3),
            ``previous_R`` (nj, 3, 3), ``last_distance`` (P,) [m] and ``travel`` (P,) [m].

    Returns:
        The number of candidates of group 0 and of group 1.
    """
    nj = parents.shape[0]
    oR = np.empty((nj, 3, 3))
    op = np.empty((nj, 3))
    Rm = np.empty((3, 3))
    RR = np.empty((3, 3))
    _joint_placements(q, parents, placement_R, placement_p, subspace, kind, q_index, oR, op, Rm, RR)
    S = sphere_joint.shape[0]
    world = np.empty((S, 3))
    for s in range(S):
        j = sphere_joint[s]
        cx, cy, cz = sphere_in_joint[s, 0], sphere_in_joint[s, 1], sphere_in_joint[s, 2]
        for i in range(3):
            world[s, i] = oR[j, i, 0] * cx + oR[j, i, 1] * cy + oR[j, i, 2] * cz + op[j, i]
    n_objects = object_spheres.shape[0] - 1
    moved = np.zeros(n_objects)
    if motion:
        if previous_R[0, 0, 0] != previous_R[0, 0, 0]:  # NaN: the first call
            for o in range(n_objects):
                moved[o] = np.inf
        else:
            turned = np.empty(nj)
            for j in range(nj):
                total = 0.0
                for r in range(3):
                    for c in range(3):
                        d = oR[j, r, c] - previous_R[j, r, c]
                        total += d * d
                turned[j] = np.sqrt(total)
            for o in range(n_objects):
                most = 0.0
                for s in range(object_spheres[o], object_spheres[o + 1]):
                    dx = world[s, 0] - previous_world[s, 0]
                    dy = world[s, 1] - previous_world[s, 1]
                    dz = world[s, 2] - previous_world[s, 2]
                    shift = (np.sqrt(dx * dx + dy * dy + dz * dz)
                             + sphere_radius[s] * turned[sphere_joint[s]])
                    if shift > most:
                        most = shift
                moved[o] = most
        # copies by loops: a whole-array assignment compiles numba's shape-mismatch message
        for s in range(S):
            for i in range(3):
                previous_world[s, i] = world[s, i]
        for j in range(nj):
            for r in range(3):
                for c in range(3):
                    previous_R[j, r, c] = oR[j, r, c]
    counts = np.zeros(2, dtype=np.int64)
    for p in range(pairs.shape[0]):
        g = pairs[p, 2]
        floor = -np.inf
        if motion:
            travel[p] += moved[pairs[p, 0]] + moved[pairs[p, 1]]
            floor = last_distance[p] - travel[p] - MOTION_MARGIN
            if floor > within[g]:
                bounds[p] = floor
                continue
        best = np.inf
        for s in range(object_spheres[pairs[p, 0]], object_spheres[pairs[p, 0] + 1]):
            for t in range(object_spheres[pairs[p, 1]], object_spheres[pairs[p, 1] + 1]):
                dx = world[s, 0] - world[t, 0]
                dy = world[s, 1] - world[t, 1]
                dz = world[s, 2] - world[t, 2]
                gap = np.sqrt(dx * dx + dy * dy + dz * dz) - sphere_radius[s] - sphere_radius[t]
                if gap < best:
                    best = gap
        if floor > best:
            best = floor
        bounds[p] = best
        if best <= within[g]:  # insert by bound; pairs come in index order, so ties stay stable
            n = counts[g]
            while n > 0 and bounds[candidates[g, n - 1]] > best:
                candidates[g, n] = candidates[g, n - 1]
                n -= 1
            candidates[g, n] = p
            counts[g] += 1
    return counts[0], counts[1]


@kernel
def self_pair_bounds_scan_kernel(Q, start, parents, placement_R, placement_p, subspace, kind,
                                 q_index, sphere_joint, sphere_in_joint, sphere_radius,
                                 object_spheres, pairs, within, bounds, candidates, motion,
                                 previous_world, previous_R, last_distance, travel):
    """:func:`self_pair_bounds_kernel` at the rows ``Q[start:]`` in turn, until a row has a
    candidate; returns ``(row, count of group 0, count of group 1)`` of that row, its bounds and
    candidates left in ``bounds`` and ``candidates`` (``(len(Q), 0, 0)`` when none has). The
    caller queries that row's candidates, records their distances in the motion state, updates
    ``within`` and goes on from the next row: the checks of a trial, one kernel call per check
    that needs coal instead of one per check."""
    for k in range(start, Q.shape[0]):
        n0, n1 = self_pair_bounds_kernel(Q[k], parents, placement_R, placement_p, subspace, kind,
                                         q_index, sphere_joint, sphere_in_joint, sphere_radius,
                                         object_spheres, pairs, within, bounds, candidates,
                                         motion, previous_world, previous_R, last_distance,
                                         travel)
        if n0 > 0 or n1 > 0:
            return k, n0, n1
    return Q.shape[0], 0, 0


@kernel
def closest_candidates_kernel(q, parents, placement_R, placement_p, subspace, kind, q_index,
                              object_joint, object_centre, object_reach, sphere_start,
                              sphere_in_joint, sphere_radius, codes, obstacle_R, obstacle_centre,
                              sizes, bound_centres, bound_radii, cutoff, limit, object_R,
                              object_t, oR, op, bounds, candidates, world_R, world_t, motion,
                              previous_centre, previous_R, last_distance, travel):
    """The broad phase of one configuration for a branch and bound over its robot-obstacle
    pairs: the joint placements of q into ``oR`` (1, nj, 3, 3), ``op`` (1, nj, 3), the bounds
    of :func:`sphere_bounds_kernel` into ``bounds`` (n_obstacles, 1, n_objects), and into
    ``candidates`` the flat indices ``a * n_obstacles + b`` of the pairs whose bound is below
    ``cutoff`` and at most ``limit`` [m], in ascending order of their bounds (ties: the lower
    flat index first, as a stable sort of the (n_objects, n_obstacles) bounds orders them).

    Also every robot object's world placement, ``world_R[a] = R_j object_R[a]`` and
    ``world_t[a] = R_j object_t[a] + p_j`` (j its joint, (object_R, object_t) its placement in
    the joint's frame), summed in index order: the same bits on every CPU, where numpy's 3x3
    products go through the BLAS kernel the CPU selects.

    With ``motion``, a pair's bound is also at least its motion bound, as in
    :func:`self_pair_bounds_kernel` with static obstacles: ``last_distance[f] - travel[f]``
    (less :data:`MOTION_MARGIN`) for the flat pair index f, where the caller sets
    ``last_distance[f]`` to a coal distance of the pair and ``travel[f]`` to 0 when it queries
    it, and every call adds the object's displacement bound since the previous one,
    ``|c_a - c_a'| + reach_a ||oR_j - oR_j'||_F`` (its points lie within ``reach_a`` of its
    centre c_a); ``previous_centre`` (n_objects, 3) and ``previous_R`` (nj, 3, 3) keep the
    previous call's (a first call: ``previous_R[0, 0, 0]`` NaN).

    Returns:
        The number of candidates.
    """
    Rm = np.empty((3, 3))
    RR = np.empty((3, 3))
    _joint_placements(q, parents, placement_R, placement_p, subspace, kind, q_index, oR[0], op[0],
                      Rm, RR)
    for a in range(object_joint.shape[0]):
        j = object_joint[a]
        for r in range(3):
            for c in range(3):
                world_R[a, r, c] = (oR[0, j, r, 0] * object_R[a, 0, c]
                                    + oR[0, j, r, 1] * object_R[a, 1, c]
                                    + oR[0, j, r, 2] * object_R[a, 2, c])
            world_t[a, r] = (oR[0, j, r, 0] * object_t[a, 0] + oR[0, j, r, 1] * object_t[a, 1]
                             + oR[0, j, r, 2] * object_t[a, 2] + op[0, j, r])
    sphere_bounds_kernel(oR, op, object_joint, object_centre, object_reach, sphere_start,
                         sphere_in_joint, sphere_radius, codes, obstacle_R, obstacle_centre, sizes,
                         bound_centres, bound_radii, cutoff, bounds)
    n_obstacles = codes.shape[0]
    n_objects = object_joint.shape[0]
    moved = np.zeros(n_objects)
    if motion:
        first = previous_R[0, 0, 0] != previous_R[0, 0, 0]  # NaN
        for a in range(n_objects):
            j = object_joint[a]
            shift = 0.0
            turn = 0.0
            for r in range(3):
                centre = (oR[0, j, r, 0] * object_centre[a, 0]
                          + oR[0, j, r, 1] * object_centre[a, 1]
                          + oR[0, j, r, 2] * object_centre[a, 2] + op[0, j, r])
                d = centre - previous_centre[a, r]
                shift += d * d
                previous_centre[a, r] = centre
                for c in range(3):
                    e = oR[0, j, r, c] - previous_R[j, r, c]
                    turn += e * e
            moved[a] = np.inf if first else np.sqrt(shift) + object_reach[a] * np.sqrt(turn)
        for j in range(oR.shape[1]):  # by loops, as above
            for r in range(3):
                for c in range(3):
                    previous_R[j, r, c] = oR[0, j, r, c]
    count = 0
    for a in range(n_objects):
        for b in range(n_obstacles):
            bound = bounds[b, 0, a]
            if motion:
                f = a * n_obstacles + b
                travel[f] += moved[a]
                floor = last_distance[f] - travel[f] - MOTION_MARGIN
                if floor > bound:
                    bound = floor
                    bounds[b, 0, a] = floor
            if bound >= cutoff or bound > limit:
                continue
            n = count
            while n > 0:
                previous = candidates[n - 1]
                if bounds[previous % n_obstacles, 0, previous // n_obstacles] <= bound:
                    break
                candidates[n] = previous
                n -= 1
            candidates[n] = a * n_obstacles + b
            count += 1
    return count


@kernel
def closest_candidates_scan_kernel(Q, start, parents, placement_R, placement_p, subspace, kind,
                                   q_index, object_joint, object_centre, object_reach,
                                   sphere_start, sphere_in_joint, sphere_radius, codes, obstacle_R,
                                   obstacle_centre, sizes, bound_centres, bound_radii, cutoff,
                                   limit, object_R, object_t, oR, op, bounds, candidates, world_R,
                                   world_t, motion, previous_centre, previous_R, last_distance,
                                   travel):
    """:func:`closest_candidates_kernel` at the rows ``Q[start:]`` in turn, until a row has a
    candidate; returns ``(row, count)`` of that row, its placements, bounds and candidates left
    in the buffers (``(len(Q), 0)`` when none has), as :func:`self_pair_bounds_scan_kernel`."""
    for k in range(start, Q.shape[0]):
        count = closest_candidates_kernel(Q[k], parents, placement_R, placement_p, subspace, kind,
                                          q_index, object_joint, object_centre, object_reach,
                                          sphere_start, sphere_in_joint, sphere_radius, codes,
                                          obstacle_R, obstacle_centre, sizes, bound_centres,
                                          bound_radii, cutoff, limit, object_R, object_t, oR, op,
                                          bounds, candidates, world_R, world_t, motion,
                                          previous_centre, previous_R, last_distance, travel)
        if count > 0:
            return k, count
    return Q.shape[0], 0
