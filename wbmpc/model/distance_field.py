"""A signed distance field (an ESDF) from a point cloud, for scenes that come from a sensor.

The points are binned into a voxel grid of edge ``voxel`` [m] (padded by ``padding`` [m] on every
side); the occupied voxels are what the engines collide with. At every voxel centre x the field
is

    d(x) = |x - c(v*(x))| - voxel / 2,

where v*(x) is the occupied voxel nearest to x (scipy's exact Euclidean distance transform and
its feature indices) and c(v) the centroid of the points in v: the distance to the scanned
surface (the centroid averages the scanner's noise), less half a voxel, the solid layer the
voxels stand for. Between centres ``d`` and its gradient are the trilinear interpolant and its
exact derivative. Outside the grid the field is ``+inf`` (no obstacle within ``padding``). The
robot is queried as the spheres covering its collision objects
(:func:`~wbmpc.model.covering.covering_spheres`): a sphere of radius r at c is ``d(c) - r`` from
the cloud. A cloud is a surface: the space behind it is free.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..jit import is_compiled, kernel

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
#: the limit; the field keeps 9).
MAX_GRID_VOXELS = 8_000_000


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
        values: (nx, ny, nz) signed distances at the voxel centres [m].
        occupied: (nx, ny, nz) the voxels holding points.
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
        # at every node: the distance to the centroid of the points in the nearest occupied
        # voxel (the transform's feature indices; an occupied node's own), less half a voxel,
        # the solid layer the voxels are to the engines. The centroid averages the scanner's
        # noise and has none of the transform's voxel steps; the gradient points away from the
        # surface also inside the layer.
        nearest = distance_transform_edt(~self.occupied, sampling=voxel, return_distances=False,
                                         return_indices=True).astype(np.int32, copy=False)
        flat = np.ravel_multi_index(tuple(index.T), shape)
        cells, inverse = np.unique(flat, return_inverse=True)
        counts = np.bincount(inverse)
        centroid = [np.bincount(inverse, weights=points[:, a]) / counts for a in range(3)]
        cell_of = np.zeros(shape, dtype=np.int32)
        cell_of.flat[cells] = np.arange(len(cells), dtype=np.int32)
        owner = cell_of[nearest[0], nearest[1], nearest[2]]  # the nearest occupied voxel's cell
        del nearest
        squared = np.zeros(shape)
        for a in range(3):  # axis by axis: no (grid, 3) arrays at the grid limit
            along = np.arange(shape[a]) * voxel + self.origin[a]
            broadcast = [1, 1, 1]
            broadcast[a] = shape[a]
            squared += (along.reshape(broadcast) - centroid[a][owner]) ** 2
        outside = np.sqrt(squared) - voxel / 2
        del squared, owner
        values = outside
        self.values = np.ascontiguousarray(values)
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
        trilinear interpolant of the grid and its exact derivative; ``+inf`` and zero outside
        the grid. The compiled kernel unless the reference implementation was chosen when the
        field was built (:mod:`wbmpc.jit`)."""
        points = np.ascontiguousarray(np.asarray(points, dtype=float).reshape(-1, 3))
        if self._compiled:
            distance = np.empty(len(points))
            gradient = np.empty((len(points), 3))
            _trilinear_kernel(self.values, self.origin, self.voxel, points, distance, gradient)
            return distance, gradient
        return self.query_reference(points)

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
        b, f = base[inside], u[inside] - base[inside]
        v = self.values
        corners = np.empty((len(b), 2, 2, 2))
        for i in (0, 1):
            for j in (0, 1):
                for k in (0, 1):
                    corners[:, i, j, k] = v[b[:, 0] + i, b[:, 1] + j, b[:, 2] + k]
        fx, fy, fz = f[:, 0], f[:, 1], f[:, 2]
        # interpolate along z, then y, then x; the derivative of each step by the product rule
        c_z = corners[:, :, :, 0] * (1 - fz)[:, None, None] + corners[:, :, :, 1] * fz[:, None, None]
        dc_z = corners[:, :, :, 1] - corners[:, :, :, 0]
        c_yz = c_z[:, :, 0] * (1 - fy)[:, None] + c_z[:, :, 1] * fy[:, None]
        dc_yz_dy = c_z[:, :, 1] - c_z[:, :, 0]
        dc_yz_dz = dc_z[:, :, 0] * (1 - fy)[:, None] + dc_z[:, :, 1] * fy[:, None]
        distance[inside] = c_yz[:, 0] * (1 - fx) + c_yz[:, 1] * fx
        gradient[inside, 0] = c_yz[:, 1] - c_yz[:, 0]
        gradient[inside, 1] = dc_yz_dy[:, 0] * (1 - fx) + dc_yz_dy[:, 1] * fx
        gradient[inside, 2] = dc_yz_dz[:, 0] * (1 - fx) + dc_yz_dz[:, 1] * fx
        gradient[inside] /= self.voxel
        return distance, gradient


@kernel
def _trilinear_kernel(values, origin, voxel, points, distance, gradient):
    """:meth:`DistanceField.query_reference` per point: the grid's trilinear interpolant at each
    point and its derivative (z, then y, then x, as there); +inf and zero outside the grid."""
    nx, ny, nz = values.shape
    for p in range(points.shape[0]):
        ux = (points[p, 0] - origin[0]) / voxel
        uy = (points[p, 1] - origin[1]) / voxel
        uz = (points[p, 2] - origin[2]) / voxel
        bx, by, bz = int(np.floor(ux)), int(np.floor(uy)), int(np.floor(uz))
        if bx < 0 or by < 0 or bz < 0 or bx >= nx - 1 or by >= ny - 1 or bz >= nz - 1:
            distance[p] = np.inf
            gradient[p, 0] = 0.0
            gradient[p, 1] = 0.0
            gradient[p, 2] = 0.0
            continue
        fx, fy, fz = ux - bx, uy - by, uz - bz
        c_yz = np.empty(2)
        dy = np.empty(2)
        dz = np.empty(2)
        for i in range(2):
            c00 = values[bx + i, by, bz] * (1 - fz) + values[bx + i, by, bz + 1] * fz
            c01 = values[bx + i, by + 1, bz] * (1 - fz) + values[bx + i, by + 1, bz + 1] * fz
            d00 = values[bx + i, by, bz + 1] - values[bx + i, by, bz]
            d01 = values[bx + i, by + 1, bz + 1] - values[bx + i, by + 1, bz]
            c_yz[i] = c00 * (1 - fy) + c01 * fy
            dy[i] = c01 - c00
            dz[i] = d00 * (1 - fy) + d01 * fy
        distance[p] = c_yz[0] * (1 - fx) + c_yz[1] * fx
        gradient[p, 0] = (c_yz[1] - c_yz[0]) / voxel
        gradient[p, 1] = (dy[0] * (1 - fx) + dy[1] * fx) / voxel
        gradient[p, 2] = (dz[0] * (1 - fx) + dz[1] * fx) / voxel
