"""A signed distance field (an ESDF) from a point cloud, for scenes that come from a sensor.

The points are binned into a voxel grid of edge ``voxel`` [m] (padded by ``padding`` [m] on every
side); the occupied voxels are what the engines collide with. Each grid node i carries an affine
function d_i(x), and the field between nodes is their trilinear blend

    d(x) = sum_i w_i(x) d_i(x),    grad d(x) = sum_i w_i(x) grad d_i + sum_i grad w_i(x) d_i(x).

- **Near the surface** (a node within :data:`PLANE_BAND` voxels of an occupied voxel), d_i is the
  distance to the scanned surface's local plane, less half a voxel (the solid layer the voxels
  stand for): ``d_i(x) = |n_v . (x - m_v)| - voxel / 2``, where v is the occupied voxel
  nearest to the node (scipy's exact Euclidean distance transform and its feature indices) and
  ``m_v``, ``n_v`` are the centroid and the normal (the least principal axis) of the
  :data:`PLANE_POINTS` cloud points nearest to v's centroid (affine on each side of the plane,
  which lies inside the solid layer). Where the neighbouring nodes' planes agree, the blend is
  that plane's distance and its gradient the surface normal (the second sum vanishes: the
  weights sum to one), so the field measures the distance to the points themselves, to the
  scanner's noise averaged over the plane's points.
- **Farther out**, d_i is a constant: the distance from the node to the centroid of the points
  in its nearest occupied voxel, less half a voxel (the trilinear interpolant of these values).

Outside the grid the field is ``+inf`` (no obstacle within ``padding``). The robot is queried
as the spheres covering its collision objects (:func:`~wbmpc.model.covering.covering_spheres`): a
sphere of radius r at c is ``d(c) - r`` from the cloud. A cloud is a surface: the space behind
it is free.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..jit import inline_helper, is_compiled, kernel

__all__ = ["DistanceField", "load_point_cloud", "POINT_CLOUD_SUFFIXES", "MISSING_PLY", "MAX_GRID_VOXELS",
           "field_padding", "grid_shape", "occupied_voxels", "finest_voxel"]

#: File types a point cloud is read from.
POINT_CLOUD_SUFFIXES = (".npz", ".npy", ".xyz", ".txt", ".csv", ".ply")
#: What to install for PLY clouds.
MISSING_PLY = "PLY point clouds need plyfile: pip install 'wbmpc[pointcloud]' (or pip install plyfile)"


def load_point_cloud(file: str, scale=(1.0, 1.0, 1.0)) -> np.ndarray:
    """The (N, 3) points [m] of a cloud file, scaled per axis: ``.npz`` (the array ``points``, or
    its only array), ``.npy``, ``.xyz`` / ``.txt`` / ``.csv`` (x y z per line, comma or
    whitespace separated; more columns are ignored), ``.ply`` (the vertex x, y, z; plyfile).

    Raises:
        ValueError: the file is missing, of another type, unreadable or without points (the
            message names the file).
        ImportError: a PLY file without plyfile installed (:data:`MISSING_PLY`).
    """
    path = Path(file)
    if not path.is_file():
        raise ValueError(f"point cloud file not found: {file}")
    suffix = path.suffix.lower()
    if suffix not in POINT_CLOUD_SUFFIXES:
        raise ValueError(f"{file}: a point cloud is one of {', '.join(POINT_CLOUD_SUFFIXES)}")
    try:
        if suffix == ".npz":
            with np.load(path) as data:
                names = list(data.files)
                key = "points" if "points" in names else (names[0] if len(names) == 1 else None)
                if key is None:
                    raise ValueError(f"no array 'points' among {names}")
                points = np.asarray(data[key], dtype=float)
        elif suffix == ".npy":
            points = np.asarray(np.load(path), dtype=float)
        elif suffix == ".ply":
            try:
                from plyfile import PlyData
            except ImportError as err:
                raise ImportError(MISSING_PLY) from err
            vertex = PlyData.read(str(path))["vertex"]
            points = np.column_stack([vertex["x"], vertex["y"], vertex["z"]]).astype(float)
        else:
            text = path.read_text().replace(",", " ")
            points = np.loadtxt(text.splitlines(), dtype=float, ndmin=2)[:, :3]
    except ImportError:
        raise
    except Exception as err:
        raise ValueError(f"cannot read the point cloud {file}: {err}") from err
    if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0:
        raise ValueError(f"{file}: needs N x 3 points, got an array of shape {points.shape}")
    if not np.all(np.isfinite(points)):
        raise ValueError(f"{file}: has points that are not finite")
    return points * np.asarray(scale, dtype=float)


#: Voxels a distance grid may have (its construction needs about 40 bytes per voxel: 320 MB at
#: the limit; the field keeps 13).
MAX_GRID_VOXELS = 8_000_000
#: Nodes within this many voxels of an occupied voxel carry their surface's local plane.
PLANE_BAND = 3.0
#: Cloud points that fit an occupied voxel's local plane.
PLANE_POINTS = 40


def field_padding(activation: float) -> float:
    """How far [m] the grid reaches beyond the cloud: past the cost's activation distance."""
    return max(0.5, activation + 0.25)


def grid_shape(points: np.ndarray, voxel: float, padding: float) -> tuple[int, int, int]:
    """``(nx, ny, nz)`` of the distance grid of ``points`` (N, 3) [m] at edge ``voxel`` [m],
    padded by ``padding`` [m] on every side (what :class:`DistanceField` allocates)."""
    pad = int(np.ceil(padding / voxel)) + 1
    low = np.floor(points.min(axis=0) / voxel).astype(int) - pad
    high = np.floor(points.max(axis=0) / voxel).astype(int) + pad
    return tuple(int(n) for n in high - low + 1)


def occupied_voxels(points: np.ndarray, voxel: float) -> int:
    """How many voxels of edge ``voxel`` [m] hold at least one of ``points``."""
    return int(len(np.unique(np.floor(np.asarray(points) / voxel).astype(np.int64), axis=0)))


def finest_voxel(points: np.ndarray, padding: float, fits) -> float:
    """The smallest voxel [m] (to 0.1 %) for which ``fits(voxel)`` holds, searched between 1 mm
    and the cloud's extent plus padding (``fits`` must hold there and grow with the voxel)."""
    low, high = 1e-3, float(np.ptp(points, axis=0).max()) + 2 * padding
    if fits(low):
        return low
    while high / low > 1.001:
        middle = (low * high) ** 0.5
        low, high = (low, middle) if fits(middle) else (middle, high)
    return high


class DistanceField:
    """A signed distance field on a voxel grid (see the module docstring).

    Attributes:
        origin: (3,) centre of voxel (0, 0, 0) in the cloud's frame [m].
        voxel: Edge of a voxel [m].
        values: (nx, ny, nz) signed distances at the voxel centres [m] (each node's d_i there).
        occupied: (nx, ny, nz) the voxels holding points.
        plane_of: (nx, ny, nz) the occupied voxel whose plane a node carries (-1: a constant).
        normals: (C, 3) unit normal and ``offsets`` (C,) ``n . m`` [m] of each occupied voxel's
            local plane (C occupied voxels).
    """

    def __init__(self, points: np.ndarray, voxel: float, padding: float):
        from scipy.ndimage import distance_transform_edt

        points = np.asarray(points, dtype=float)
        self.voxel = float(voxel)
        pad = int(np.ceil(padding / voxel)) + 1
        low = np.floor(points.min(axis=0) / voxel).astype(int) - pad
        shape = grid_shape(points, voxel, padding)
        if math.prod(shape) > MAX_GRID_VOXELS:
            raise ValueError(f"a distance grid of {' x '.join(map(str, shape))} voxels is too "
                             f"large (at most {MAX_GRID_VOXELS}): use a voxel larger than {voxel} m")
        self.origin = (low + 0.5) * voxel
        index = np.floor(points / voxel).astype(int) - low
        self.occupied = np.zeros(shape, dtype=bool)
        self.occupied[tuple(index.T)] = True
        # at every node: the distance to the surface patch of the nearest occupied voxel (the
        # transform's feature indices; an occupied node's own): to the centroid m of the points
        # nearest to that voxel's points, less half a voxel, the solid layer the voxels are to
        # the engines (m averages the scanner's noise: a voxel of a few outlying points does not
        # move the surface); near the surface, to the patch's plane
        nearest = distance_transform_edt(~self.occupied, sampling=voxel, return_distances=False,
                                         return_indices=True).astype(np.int32, copy=False)
        flat = np.ravel_multi_index(tuple(index.T), shape)
        cells, inverse = np.unique(flat, return_inverse=True)
        counts = np.bincount(inverse)
        centroid = np.column_stack([np.bincount(inverse, weights=points[:, a]) / counts
                                    for a in range(3)])
        self.normals, self.offsets, patch = _local_planes(points, centroid)
        cell_of = np.zeros(shape, dtype=np.int32)
        cell_of.flat[cells] = np.arange(len(cells), dtype=np.int32)
        owner = cell_of[nearest[0], nearest[1], nearest[2]]  # the nearest occupied voxel's cell
        del nearest
        squared = np.zeros(shape)
        for a in range(3):  # axis by axis: no (grid, 3) arrays at the grid limit
            along = np.arange(shape[a]) * voxel + self.origin[a]
            broadcast = [1, 1, 1]
            broadcast[a] = shape[a]
            squared += (along.reshape(broadcast) - patch[:, a][owner]) ** 2
        outside = np.sqrt(squared) - voxel / 2
        del squared
        band = outside < PLANE_BAND * voxel
        self.plane_of = np.where(band, owner, -1).astype(np.int32)
        del owner
        nodes = np.argwhere(band)
        cells_near = self.plane_of[band]
        n = self.normals[cells_near]
        along = np.einsum("ij,ij->i", n, nodes * voxel + self.origin) - self.offsets[cells_near]
        outside[band] = np.abs(along) - voxel / 2  # the node's own plane at the node
        self.values = np.ascontiguousarray(outside)
        self._shape = np.array(shape)
        self._compiled = is_compiled()

    def surface_mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """The boundary of the occupied voxels as a closed triangle mesh, ``(vertices (V, 3) [m],
        triangles (T, 3) int)`` in the cloud's frame, outward-facing: two triangles for every
        voxel face between an occupied and a free voxel (what an engine collides with as one
        static body instead of one cube per voxel)."""
        occupied = np.pad(self.occupied, 1)
        quads = []
        for axis in range(3):
            for step in (1, -1):
                exposed = occupied & ~np.roll(occupied, -step, axis=axis)
                cells = np.argwhere(exposed)  # in the padded grid
                if not len(cells):
                    continue
                base = cells.astype(np.int64)
                base[:, axis] += 1 if step > 0 else 0  # the face's plane
                u, v = [a for a in range(3) if a != axis]
                corners = np.repeat(base[:, None, :], 4, axis=1)
                corners[:, 1, u] += 1
                corners[:, 2, u] += 1
                corners[:, 2, v] += 1
                corners[:, 3, v] += 1
                # counter-clockwise seen from outside: (u, v, axis) right-handed for step > 0
                right_handed = (u, v) == ((axis + 1) % 3, (axis + 2) % 3)
                if (step > 0) != right_handed:
                    corners = corners[:, ::-1]
                quads.append(corners)
        if not quads:
            return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
        corners = np.concatenate(quads)  # (Q, 4, 3) corner indices of the padded grid
        keys, inverse = np.unique(corners.reshape(-1, 3), axis=0, return_inverse=True)
        inverse = inverse.reshape(-1, 4)
        triangles = np.concatenate([inverse[:, [0, 1, 2]], inverse[:, [0, 2, 3]]])
        vertices = (keys - 1) * self.voxel + self.origin - self.voxel / 2  # corner of voxel 0
        return vertices, triangles

    def occupied_boxes(self) -> tuple[np.ndarray, np.ndarray]:
        """The occupied voxels as fewer boxes with the same union: runs of occupied voxels
        along one grid axis (the axis that gives the fewest), ``(centres (B, 3), half extents
        (B, 3))`` [m] in the cloud's frame (an engine without concave meshes collides with
        them instead of one cube per voxel)."""
        best = None
        for axis in range(3):
            grid = np.moveaxis(self.occupied, axis, -1)  # runs along the last axis
            padded = np.pad(grid, [(0, 0), (0, 0), (1, 1)])
            step = np.diff(padded.astype(np.int8), axis=-1)
            starts = np.argwhere(step == 1)  # (i, j, first)
            ends = np.argwhere(step == -1)  # (i, j, one past the last), in the same order
            if best is None or len(starts) < len(best[1]):
                best = (axis, starts, ends[:, 2])
        axis, starts, stops = best
        if not len(starts):
            return np.zeros((0, 3)), np.zeros((0, 3))
        middle = np.empty((len(starts), 3))
        half = np.full((len(starts), 3), self.voxel / 2)
        others = [a for a in range(3) if a != axis]
        middle[:, others[0]] = starts[:, 0]
        middle[:, others[1]] = starts[:, 1]
        middle[:, axis] = (starts[:, 2] + stops - 1) / 2
        half[:, axis] = (stops - starts[:, 2]) * self.voxel / 2
        return middle * self.voxel + self.origin, half

    def occupied_centres(self) -> np.ndarray:
        """(M, 3) centres [m] of the occupied voxels (the cloud as cubes, for the engines)."""
        return np.argwhere(self.occupied) * self.voxel + self.origin

    def query(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(distance (P,) [m], gradient (P, 3))`` at points (P, 3) in the cloud's frame: the
        trilinear blend of the nodes' functions and its exact derivative (module docstring);
        ``+inf`` and zero outside the grid. The compiled kernel unless the reference implementation was chosen when the
        field was built (:mod:`wbmpc.jit`)."""
        points = np.ascontiguousarray(np.asarray(points, dtype=float).reshape(-1, 3))
        if self._compiled:
            distance = np.empty(len(points))
            gradient = np.empty((len(points), 3))
            _blend_kernel(self.values, self.plane_of, self.normals, self.offsets, self.origin,
                          self.voxel, points, distance, gradient)
            return distance, gradient
        return self.query_reference(points)

    def distances(self, points: np.ndarray) -> np.ndarray:
        """The distances (P,) [m] of :meth:`query` alone (no gradient: about half the work)."""
        points = np.ascontiguousarray(np.asarray(points, dtype=float).reshape(-1, 3))
        if self._compiled:
            distance = np.empty(len(points))
            _blend_distance_kernel(self.values, self.plane_of, self.normals, self.offsets,
                                   self.origin, self.voxel, points, distance)
            return distance
        return self.query_reference(points)[0]

    def query_reference(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`query` in numpy (what the compiled kernel is held to)."""
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        u = (points - self.origin) / self.voxel  # grid coordinates
        base = np.floor(u).astype(int)
        inside = np.all((base >= 0) & (base < self._shape - 1), axis=1)
        distance = np.full(len(points), np.inf)
        gradient = np.zeros((len(points), 3))
        if not inside.any():
            return distance, gradient
        x, b, f = points[inside], base[inside], u[inside] - base[inside]
        total = np.zeros(len(b))
        grad = np.zeros((len(b), 3))
        for i in (0, 1):
            for j in (0, 1):
                for k in (0, 1):
                    node = b + (i, j, k)
                    wx = f[:, 0] if i else 1 - f[:, 0]
                    wy = f[:, 1] if j else 1 - f[:, 1]
                    wz = f[:, 2] if k else 1 - f[:, 2]
                    sx, sy, sz = (1 if i else -1), (1 if j else -1), (1 if k else -1)
                    value, slope = self._node_functions(node, x)
                    weight = wx * wy * wz
                    total += weight * value
                    grad += weight[:, None] * slope
                    grad[:, 0] += sx * wy * wz * value / self.voxel
                    grad[:, 1] += wx * sy * wz * value / self.voxel
                    grad[:, 2] += wx * wy * sz * value / self.voxel
        distance[inside] = total
        gradient[inside] = grad
        return distance, gradient

    def _node_functions(self, node: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(d_i(x), grad d_i(x))`` of the nodes (M, 3) at points x (M, 3)."""
        cell = self.plane_of[node[:, 0], node[:, 1], node[:, 2]]
        value = self.values[node[:, 0], node[:, 1], node[:, 2]].copy()
        slope = np.zeros((len(node), 3))
        near = cell >= 0
        if near.any():
            n = self.normals[cell[near]]
            along = np.einsum("ij,ij->i", n, x[near]) - self.offsets[cell[near]]
            sign = np.where(along >= 0, 1.0, -1.0)
            value[near] = sign * along - self.voxel / 2
            slope[near] = sign[:, None] * n
        return value, slope


def _local_planes(points: np.ndarray, centres: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(normals (C, 3), offsets (C,), centroids (C, 3))``: the plane through the centroid m
    of the :data:`PLANE_POINTS` points nearest to each centre, normal along their least
    principal axis (offset ``n . m``), and m."""
    from scipy.spatial import cKDTree

    k = min(PLANE_POINTS, len(points))
    _, neighbours = cKDTree(points).query(centres, k=k)
    neighbours = np.asarray(neighbours).reshape(len(centres), k)
    near = points[neighbours]  # (C, k, 3)
    mean = near.mean(axis=1)
    spread = near - mean[:, None, :]
    covariance = np.einsum("cki,ckj->cij", spread, spread)
    _, axes = np.linalg.eigh(covariance)  # ascending eigenvalues
    normals = np.ascontiguousarray(axes[:, :, 0])
    return normals, np.einsum("ij,ij->i", normals, mean), mean


@inline_helper
def _node_function(values, plane_of, normals, offsets, voxel, cx, cy, cz, x0, x1, x2):
    """``(d_i(x), grad d_i)`` of node (cx, cy, cz) at x: its plane's distance on x's side less
    half a voxel, or its constant (zero gradient)."""
    cell = plane_of[cx, cy, cz]
    if cell < 0:
        return values[cx, cy, cz], 0.0, 0.0, 0.0
    n0, n1, n2 = normals[cell, 0], normals[cell, 1], normals[cell, 2]
    along = (n0 * x0 + n1 * x1 + n2 * x2) - offsets[cell]
    sign = 1.0 if along >= 0 else -1.0
    return sign * along - voxel / 2, sign * n0, sign * n1, sign * n2


@kernel
def _blend_kernel(values, plane_of, normals, offsets, origin, voxel, points, distance, gradient):
    """:meth:`DistanceField.query_reference` per point: the trilinear blend of the nodes'
    functions and its derivative; +inf and zero outside the grid."""
    nx, ny, nz = values.shape
    for p in range(points.shape[0]):
        x0, x1, x2 = points[p, 0], points[p, 1], points[p, 2]
        ux = (x0 - origin[0]) / voxel
        uy = (x1 - origin[1]) / voxel
        uz = (x2 - origin[2]) / voxel
        bx, by, bz = int(np.floor(ux)), int(np.floor(uy)), int(np.floor(uz))
        if bx < 0 or by < 0 or bz < 0 or bx >= nx - 1 or by >= ny - 1 or bz >= nz - 1:
            distance[p] = np.inf
            gradient[p, 0] = 0.0
            gradient[p, 1] = 0.0
            gradient[p, 2] = 0.0
            continue
        fx, fy, fz = ux - bx, uy - by, uz - bz
        total = 0.0
        g0 = 0.0
        g1 = 0.0
        g2 = 0.0
        for i in range(2):
            wx = fx if i else 1.0 - fx
            sx = 1.0 if i else -1.0
            for j in range(2):
                wy = fy if j else 1.0 - fy
                sy = 1.0 if j else -1.0
                for k in range(2):
                    wz = fz if k else 1.0 - fz
                    sz = 1.0 if k else -1.0
                    value, n0, n1, n2 = _node_function(values, plane_of, normals, offsets, voxel,
                                                       bx + i, by + j, bz + k, x0, x1, x2)
                    weight = wx * wy * wz
                    total += weight * value
                    g0 += weight * n0 + sx * wy * wz * value / voxel
                    g1 += weight * n1 + wx * sy * wz * value / voxel
                    g2 += weight * n2 + wx * wy * sz * value / voxel
        distance[p] = total
        gradient[p, 0] = g0
        gradient[p, 1] = g1
        gradient[p, 2] = g2


@kernel
def _blend_distance_kernel(values, plane_of, normals, offsets, origin, voxel, points, distance):
    """The distance of :func:`_blend_kernel` alone, the same operations in the same order."""
    nx, ny, nz = values.shape
    for p in range(points.shape[0]):
        x0, x1, x2 = points[p, 0], points[p, 1], points[p, 2]
        ux = (x0 - origin[0]) / voxel
        uy = (x1 - origin[1]) / voxel
        uz = (x2 - origin[2]) / voxel
        bx, by, bz = int(np.floor(ux)), int(np.floor(uy)), int(np.floor(uz))
        if bx < 0 or by < 0 or bz < 0 or bx >= nx - 1 or by >= ny - 1 or bz >= nz - 1:
            distance[p] = np.inf
            continue
        fx, fy, fz = ux - bx, uy - by, uz - bz
        total = 0.0
        for i in range(2):
            wx = fx if i else 1.0 - fx
            for j in range(2):
                wy = fy if j else 1.0 - fy
                for k in range(2):
                    wz = fz if k else 1.0 - fz
                    value = _node_function(values, plane_of, normals, offsets, voxel,
                                           bx + i, by + j, bz + k, x0, x1, x2)[0]
                    total += wx * wy * wz * value
        distance[p] = total
