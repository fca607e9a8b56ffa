"""Spheres covering the robot's collision objects, the joint placements of many configurations,
and the velocity of a point on the robot along a direction: what the broad phases and the
distance gradients of :mod:`~wbmpc.model.scene_distances` and
:mod:`~wbmpc.model.self_distances` share.
"""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin

from ..jit import choose
from .node_kinematics import KinematicChain, chain_placements_kernel
from .scene_kernels import normal_velocity_rows_kernel

__all__ = ["covering_spheres", "surface_points", "chain_placements", "moved_by_matrix",
           "normal_velocity_rows", "compiled_normal_rows", "compiled_chain_placements",
           "reference_chain_placements"]

def covering_spheres(shape) -> tuple[np.ndarray, np.ndarray]:
    """``(centres (S, 3), radii (S,))`` [m] of spheres, in the shape's frame, whose union
    contains the coal shape: a sphere itself; a cylinder or capsule as spheres along its axis
    (and a capsule's two end spheres); anything else its local bounding box cut into near-cubic
    cells, a sphere around each. The broad phase bounds a distance from below by the closest
    of these spheres, which is tighter than one bounding sphere (the MabiMobile's base box:
    12 spheres of 0.20 m radius instead of one of 0.56 m)."""
    if isinstance(shape, coal.Sphere):
        return np.zeros((1, 3)), np.array([shape.radius])
    if isinstance(shape, (coal.Cylinder, coal.Capsule)):
        r, h = shape.radius, shape.halfLength
        n = max(1, int(np.ceil(h / r)))
        z = -h + (2 * np.arange(n) + 1) * h / n
        centres = np.column_stack([np.zeros(n), np.zeros(n), z])
        radii = np.full(n, np.hypot(r, h / n))
        if isinstance(shape, coal.Capsule):
            centres = np.vstack([centres, [[0, 0, -h], [0, 0, h]]])
            radii = np.concatenate([radii, [r, r]])
        return centres, radii
    shape.computeLocalAABB()
    lo, hi = np.array(shape.aabb_local.min_), np.array(shape.aabb_local.max_)
    half = np.maximum(0.5 * (hi - lo), 1e-9)
    counts = np.maximum(1, np.ceil(half / half.min() - 1e-9).astype(int))
    cell = half / counts
    axes = [lo[i] + (2 * np.arange(counts[i]) + 1) * cell[i] for i in range(3)]
    centres = np.array(np.meshgrid(*axes, indexing="ij")).reshape(3, -1).T
    return centres, np.full(len(centres), float(np.linalg.norm(cell)))


def surface_points(shape, spacing: float = 0.02) -> np.ndarray:
    """(P, 3) points [m] on the surface of a coal shape, in its frame, about ``spacing`` apart:
    boxes, cylinders, capsules and spheres sampled exactly; a convex hull its vertices; anything
    else its local bounding box's surface. A distance field measures a link by the closest of
    these (its covering spheres, which the cost uses, overstate a box by up to their excess)."""
    def grid(a: float, b: float):
        na, nb = max(2, int(np.ceil(2 * a / spacing)) + 1), max(2, int(np.ceil(2 * b / spacing)) + 1)
        u, v = np.meshgrid(np.linspace(-a, a, na), np.linspace(-b, b, nb), indexing="ij")
        return u.ravel(), v.ravel()

    def ring(radius: float, z: float):
        n = max(6, int(np.ceil(2 * np.pi * radius / spacing)))
        t = 2 * np.pi * np.arange(n) / n
        return np.column_stack([radius * np.cos(t), radius * np.sin(t), np.full(n, z)])

    if isinstance(shape, coal.ConvexBase):
        return np.asarray(shape.points(), dtype=float)
    if isinstance(shape, coal.Sphere):
        n = max(12, int(np.ceil(4 * np.pi * shape.radius ** 2 / spacing ** 2)))
        i = np.arange(n) + 0.5
        z = 1 - 2 * i / n
        t = np.pi * (1 + 5 ** 0.5) * i
        r = np.sqrt(1 - z * z)
        return shape.radius * np.column_stack([r * np.cos(t), r * np.sin(t), z])
    if isinstance(shape, (coal.Cylinder, coal.Capsule)):
        r, h = shape.radius, shape.halfLength
        levels = np.linspace(-h, h, max(2, int(np.ceil(2 * h / spacing)) + 1))
        parts = [ring(r, z) for z in levels]
        if isinstance(shape, coal.Cylinder):
            for z in (-h, h):
                parts += [ring(rr, z) for rr in np.linspace(0, r, max(2, int(np.ceil(r / spacing)) + 1))[1:-1]]
                parts.append(np.array([[0.0, 0.0, z]]))
        else:
            for sign in (-1.0, 1.0):
                for angle in np.linspace(0, np.pi / 2, max(2, int(np.ceil(np.pi * r / 2 / spacing)) + 1))[1:]:
                    parts.append(ring(r * np.cos(angle), sign * (h + r * np.sin(angle))))
        return np.vstack(parts)
    if isinstance(shape, coal.Box):
        half = np.asarray(shape.halfSide, dtype=float)
    else:
        shape.computeLocalAABB()
        lo, hi = np.array(shape.aabb_local.min_), np.array(shape.aabb_local.max_)
        centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        return surface_points(coal.Box(*(2 * half)), spacing) + centre
    faces = []
    for axis in range(3):
        a, b = [i for i in range(3) if i != axis]
        u, v = grid(half[a], half[b])
        for sign in (-1.0, 1.0):
            face = np.empty((len(u), 3))
            face[:, axis], face[:, a], face[:, b] = sign * half[axis], u, v
            faces.append(face)
    return np.vstack(faces)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross products of (P, 3) arrays (np.cross costs some 30 µs of overhead)."""
    out = np.empty_like(a)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def moved_by_matrix(chain: KinematicChain) -> np.ndarray:
    """(nj, nj) booleans: ``[j, i]`` when arm joint i (index >= 2) moves joint j (itself
    included)."""
    nj = len(chain.parents)
    moved_by = np.zeros((nj, nj), dtype=bool)
    for j in range(nj):
        i = j
        while i >= 2:
            moved_by[j, i] = True
            i = chain.parents[i]
    return moved_by


def normal_velocity_rows(chain: KinematicChain, moved_by: np.ndarray, oR: np.ndarray,
                         op: np.ndarray, node: np.ndarray, joint: np.ndarray, p: np.ndarray,
                         n: np.ndarray) -> np.ndarray:
    """(P, nv) rows ``n_p^T J_p``: the velocity along the unit vector n_p (world) of the world
    point p_p fixed to joint ``joint[p]``'s body at node ``node[p]``, per unit of tangent
    velocity, from the joint placements (oR, op) of :func:`chain_placements`. Columns: the
    base's linear velocity in its own frame ``n^T R_b``, its angular velocity
    ``(R_b^T (p - o_b)) x (R_b^T n)``, arm joint i (when it moves the body) ``n . (a_i x (p -
    o_i))`` for a revolute joint, ``n . a_i`` for a prismatic one."""
    nv = int(max(chain.v_index) + 1)
    rows = np.zeros((len(node), nv))
    Rb, ob = oR[node, 1], op[node, 1]
    rows[:, :3] = np.einsum("pa,pab->pb", n, Rb)
    rows[:, 3:6] = _cross(np.einsum("pba,pb->pa", Rb, p - ob), np.einsum("pba,pb->pa", Rb, n))
    for i in range(2, len(chain.parents)):
        moved = moved_by[joint, i]
        if not moved.any():
            continue
        k, S = node[moved], chain.subspace[i]
        if chain.kind[i] == 4:  # prismatic: the point moves along the joint's axis
            velocity = oR[k, i] @ S[:3]
        else:  # revolute: a_i x (p - o_i)
            velocity = _cross(oR[k, i] @ S[3:], p[moved] - op[k, i])
        rows[moved, chain.v_index[i]] = np.einsum("pa,pa->p", n[moved], velocity)
    return rows


def compiled_normal_rows(chain, moved_by, oR, op, node, joint, p, n) -> np.ndarray:
    """:func:`normal_velocity_rows` by its numba kernel (the same signature)."""
    rows = np.empty((len(node), int(max(chain.v_index) + 1)))
    normal_velocity_rows_kernel(chain.kind, chain.subspace, chain.v_index, moved_by, oR, op, node,
                                joint, p, n, rows)
    return rows


def compiled_chain_placements(chain: KinematicChain, Q: np.ndarray,
                              out: tuple[np.ndarray, np.ndarray] | None = None
                              ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`reference_chain_placements` by the numba kernel of
    :mod:`~wbmpc.model.node_kinematics` (some 30x faster); ``out``: arrays to fill when their
    shape fits."""
    K, nj = len(Q), len(chain.parents)
    oR, op = out if out is not None and out[0].shape == (K, nj, 3, 3) else \
        (np.zeros((K, nj, 3, 3)), np.zeros((K, nj, 3)))
    chain_placements_kernel(np.ascontiguousarray(Q, dtype=float), chain.parents,
                            chain.placement_R, chain.placement_p, chain.subspace, chain.kind,
                            chain.q_index, oR, op)
    return oR, op


def reference_chain_placements(chain: KinematicChain, Q: np.ndarray,
                               out: tuple[np.ndarray, np.ndarray] | None = None
                               ) -> tuple[np.ndarray, np.ndarray]:
    """World placements of every joint at every configuration, vectorised over the nodes:
    ``(oR (K, nj, 3, 3), op (K, nj, 3))`` with ``oMi[j] = oMi[parent] * jointPlacement[j] *
    exp6(S_j q_j)``, in numpy (pinocchio's ``forwardKinematics`` computes the same; tested to
    1e-12). ``out`` is not used."""
    K, nj = len(Q), len(chain.parents)
    oR = np.zeros((K, nj, 3, 3))
    op = np.zeros((K, nj, 3))
    x, y, z, w = Q[:, 3], Q[:, 4], Q[:, 5], Q[:, 6]
    oR[:, 1] = np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
                         np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
                         np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1)], 1)
    op[:, 1] = Q[:, :3]
    for j in range(2, nj):
        angle = Q[:, chain.q_index[j]]
        S = chain.subspace[j]
        if chain.kind[j] == 4:  # prismatic: translate along S_lin
            R_joint = np.broadcast_to(np.eye(3), (K, 3, 3))
            t_joint = angle[:, None] * S[:3]
        else:  # revolute about the unit axis S_ang (Rodrigues)
            axis = S[3:]
            A = pin.skew(axis)
            c, s_ = np.cos(angle)[:, None, None], np.sin(angle)[:, None, None]
            R_joint = np.eye(3) + s_ * A + (1 - c) * (A @ A)
            t_joint = np.zeros((K, 3))
        P, p = chain.placement_R[j], chain.placement_p[j]
        parent = chain.parents[j]
        local_R = P @ R_joint
        local_p = p + t_joint @ P.T
        oR[:, j] = oR[:, parent] @ local_R
        op[:, j] = op[:, parent] + np.einsum("kab,kb->ka", oR[:, parent], local_p)
    return oR, op


def chain_placements(chain: KinematicChain, Q: np.ndarray,
                     out: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The joint placements of every configuration of Q, by the implementation
    :func:`wbmpc.jit.implementation` selects now (an object choosing once keeps
    :func:`compiled_chain_placements` or :func:`reference_chain_placements` instead)."""
    return choose(compiled_chain_placements, reference_chain_placements)(chain, Q, out)
