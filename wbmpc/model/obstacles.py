"""Obstacles of a robot's scene: their shapes and placements, mesh files, convex parts.

An :class:`Obstacle` is a coal shape (box, sphere, cylinder, capsule, a half-space for a wall or
a floor, a mesh as its convex hull, one convex part of a decomposed mesh, or a distance field of
a point cloud) at a world placement; a :class:`Scene` is the obstacles of a task. The distances
from the robot to them are :class:`~wbmpc.model.scene_distances.SceneDistances`'.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from dataclasses import field as dataclass_field

import coal
import numpy as np
import pinocchio as pin

__all__ = ["Obstacle", "Scene", "load_mesh_hull", "convex_decomposition", "MISSING_DECOMPOSITION",
           "voxel_centres", "MAX_ENGINE_VOXELS", "point_to_shape", "mesh_bounds"]

#: What to install for ``convex: decomposition`` (CoACD).
MISSING_DECOMPOSITION = ("a convex decomposition needs CoACD: pip install 'wbmpc[decomposition]' "
                         "(or pip install coacd)")


def load_mesh_hull(file: str, scale=(1.0, 1.0, 1.0)):
    """The convex hull (coal ``ConvexBase``) of a mesh file, scaled per axis.

    Raises:
        ValueError: the file is missing or coal cannot read it (the message names it).
    """
    from pathlib import Path

    if not Path(file).is_file():
        raise ValueError(f"mesh file not found: {file}")
    try:
        mesh = coal.MeshLoader().load(str(file), np.asarray(scale, dtype=float))
        mesh.buildConvexHull(True, "Qt")
    except Exception as err:  # coal raises RuntimeError / ValueError with assimp's message
        raise ValueError(f"cannot read the mesh {file}: {str(err).splitlines()[-1]}") from err
    if mesh.convex is None or mesh.convex.num_points < 4:
        raise ValueError(f"the mesh {file} has no volume (fewer than 4 hull points)")
    return mesh.convex


def _load_mesh(file: str, scale) -> tuple[np.ndarray, np.ndarray]:
    """``(vertices (n, 3) [m], triangles (m, 3))`` of a mesh file read by coal, scaled."""
    from pathlib import Path

    if not Path(file).is_file():
        raise ValueError(f"mesh file not found: {file}")
    try:
        mesh = coal.MeshLoader().load(str(file), np.asarray(scale, dtype=float))
    except Exception as err:
        raise ValueError(f"cannot read the mesh {file}: {str(err).splitlines()[-1]}") from err
    triangles = [mesh.tri_indices(i) for i in range(mesh.num_tris)]
    return (np.asarray(mesh.vertices(), dtype=float),
            np.array([[t[0], t[1], t[2]] for t in triangles], dtype=np.int64).reshape(-1, 3))


def convex_decomposition(file: str, scale=(1.0, 1.0, 1.0), threshold: float = 0.05) -> list[np.ndarray]:
    """The convex parts of a (concave) mesh: each part's hull points (P_i, 3) [m] in the mesh's
    frame, from CoACD (Wei et al., SIGGRAPH 2022; concavity ``threshold``, seed 0, so the same
    file gives the same parts). Cached under ``~/.cache/wbmpc/decomposition/`` by the file's
    content, the scale and the threshold.

    Raises:
        ValueError: the file is missing or unreadable.
        ImportError: CoACD is not installed (:data:`MISSING_DECOMPOSITION`).
    """
    import hashlib
    from pathlib import Path

    vertices, triangles = _load_mesh(file, scale)
    key = hashlib.sha256(Path(file).read_bytes() + np.asarray(scale, float).tobytes()
                         + np.float64(threshold).tobytes()).hexdigest()[:20]
    cache = Path.home() / ".cache" / "wbmpc" / "decomposition" / f"{key}.npz"
    if cache.is_file():
        with np.load(cache) as stored:
            return [stored[f"part{i}"] for i in range(len(stored.files))]
    try:
        import coacd
    except ImportError as err:
        raise ImportError(MISSING_DECOMPOSITION) from err
    coacd.set_log_level("error")
    parts = coacd.run_coacd(coacd.Mesh(vertices, triangles), threshold=float(threshold), seed=0)
    points = [np.asarray(part_vertices, dtype=float) for part_vertices, _ in parts]
    cache.parent.mkdir(parents=True, exist_ok=True)
    partial = cache.with_suffix(f".{os.getpid()}.npz")
    np.savez(partial, **{f"part{i}": p for i, p in enumerate(points)})
    os.replace(partial, cache)
    return points


@dataclass(frozen=True)
class Obstacle:
    """A static obstacle.

    Attributes:
        name: Its name in reports.
        kind: ``box``, ``sphere``, ``cylinder``, ``capsule``, ``plane``, ``mesh``, ``convex``
            (the hull of ``points``: one part of a decomposed mesh) or ``field`` (a distance
            field from a point cloud).
        size: Box edge lengths (x, y, z); sphere (radius,); cylinder and capsule
            (radius, length along local z); a plane (): the half-space ``z <= 0`` of its
            placement (its normal is the local z axis, pointing out of the obstacle) [m].
        placement: World placement of the shape's centre (a plane: a point on it; a mesh: the
            origin of its file's coordinates).
        file, scale: A mesh's file and per-axis scale (used as its convex hull).
        points: A ``convex`` obstacle's points [m] in its frame.
        field: A ``field`` obstacle's :class:`~wbmpc.model.distance_field.DistanceField` (a
            point cloud; the robot is measured as the spheres covering its links).
    """

    name: str
    kind: str
    size: tuple[float, ...]
    placement: pin.SE3
    file: str | None = None
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    points: tuple[tuple[float, float, float], ...] | None = None
    field: object = dataclass_field(default=None, compare=False, repr=False)

    def shape(self):
        """The coal shape in its local frame."""
        s = self.size
        if self.kind == "box":
            return coal.Box(*s)
        if self.kind == "sphere":
            return coal.Sphere(s[0])
        if self.kind == "cylinder":
            return coal.Cylinder(s[0], s[1])
        if self.kind == "capsule":
            return coal.Capsule(s[0], s[1])
        if self.kind == "plane":
            return coal.Halfspace(np.array([0.0, 0.0, 1.0]), 0.0)
        if self.kind == "mesh":
            return load_mesh_hull(self.file, self.scale)
        if self.kind == "field":
            return None  # not a coal shape: measured through its distance field
        if self.kind == "convex":
            points = coal.StdVec_Vec3s()
            for point in np.asarray(self.points, dtype=float):
                points.append(point)
            return coal.Convex.convexHull(points, False, "Qt")
        raise ValueError(f"unknown obstacle kind {self.kind!r}")


#: The most occupied voxels of a point-cloud obstacle the physics engines get as cubes.
MAX_ENGINE_VOXELS = 20_000


def voxel_centres(obstacle: Obstacle) -> np.ndarray:
    """(M, 3) centres [m, in the obstacle's frame] of a field obstacle's occupied voxels, the
    cubes the physics engines collide with.

    Raises:
        ValueError: more than :data:`MAX_ENGINE_VOXELS` (the message says what voxel works).
    """
    centres = obstacle.field.occupied_centres()
    if len(centres) > MAX_ENGINE_VOXELS:
        coarser = obstacle.field.voxel * np.sqrt(len(centres) / MAX_ENGINE_VOXELS)
        raise ValueError(f"obstacle {obstacle.name!r}: {len(centres)} occupied voxels are too many "
                         f"for the physics engines (at most {MAX_ENGINE_VOXELS}); use a voxel of "
                         f"about {coarser:.3f} m or more")
    return centres


@dataclass(frozen=True)
class Scene:
    """The obstacles of a task (empty: the robot is alone)."""

    obstacles: tuple[Obstacle, ...] = ()

    def __bool__(self) -> bool:
        return bool(self.obstacles)


_MESH_BOUNDS: dict = {}


def mesh_bounds(obstacle: Obstacle):
    """(centre (3,), radius) of a mesh or convex obstacle's bounding sphere in its frame
    (cached)."""
    if obstacle.kind == "convex":
        points = np.asarray(obstacle.points, dtype=float)
        centre = 0.5 * (points.min(axis=0) + points.max(axis=0))
        return centre, float(np.linalg.norm(points - centre, axis=1).max())
    key = (obstacle.file, tuple(obstacle.scale))
    if key not in _MESH_BOUNDS:
        hull = load_mesh_hull(obstacle.file, obstacle.scale)
        hull.computeLocalAABB()
        _MESH_BOUNDS[key] = (np.array(hull.aabb_center), float(hull.aabb_radius))
    return _MESH_BOUNDS[key]


def point_to_shape(obstacle: Obstacle, R: np.ndarray, centre: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Signed distance [m] from each point (P, 3) to an obstacle's surface (negative inside); for
    a mesh, to its bounding sphere (a lower bound: all the broad phase needs)."""
    local = (points - centre) @ R  # coordinates in the obstacle's frame
    s = obstacle.size
    if obstacle.kind == "plane":
        return local[:, 2]
    if obstacle.kind == "sphere":
        return np.linalg.norm(local, axis=1) - s[0]
    if obstacle.kind in ("mesh", "convex"):  # its hull's bounding sphere: a lower bound
        centre, radius = mesh_bounds(obstacle)
        return np.linalg.norm(local - centre, axis=1) - radius
    if obstacle.kind == "capsule":
        axis = np.clip(local[:, 2], -s[1] / 2, s[1] / 2)
        return np.linalg.norm(local - np.outer(axis, [0.0, 0.0, 1.0]), axis=1) - s[0]
    if obstacle.kind == "box":
        excess = np.abs(local) - 0.5 * np.asarray(s)
    else:  # cylinder: radial and axial excess
        excess = np.stack([np.hypot(local[:, 0], local[:, 1]) - s[0], np.abs(local[:, 2]) - s[1] / 2], 1)
    return np.linalg.norm(np.maximum(excess, 0.0), axis=1) + np.minimum(excess.max(axis=1), 0.0)
