"""Timed end-effector poses from a file (a CAD export, a recorded demonstration).

Two formats, eight values per pose, ``time [s], x, y, z [m], qx, qy, qz, qw``:

- **CSV**: one pose per row, comma-separated; an optional header row naming the columns
  ``time,x,y,z,qx,qy,qz,qw``;
- **NPZ** (numpy): arrays ``time`` (M,), ``position`` (M, 3) and ``quaternion`` (M, 4), or one
  array ``poses`` (M, 8).

Times must increase strictly (they are shifted to start at 0), every value must be finite, and
each quaternion must have unit norm to within 1e-3 (it is then normalised). Every problem is
reported as ``FILE:ROW:COLUMN: what is wrong`` (rows of a CSV counted as in the file, the header
included; columns from 1 in the order above).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["COLUMNS", "PathData", "PathFileError", "read_poses"]

COLUMNS = ("time", "x", "y", "z", "qx", "qy", "qz", "qw")
MAX_POSES = 100_000
_UNIT_TOLERANCE = 1e-3


class PathFileError(ValueError):
    """A poses file that cannot be used; the message names the file, row and column."""


@dataclass(frozen=True)
class PathData:
    """Poses read from a file: ``times`` (M,) [s] from 0, ``positions`` (M, 3) [m],
    ``quaternions`` (M, 4) unit, (x, y, z, w)."""

    times: np.ndarray
    positions: np.ndarray
    quaternions: np.ndarray


def read_poses(path: str | Path) -> PathData:
    """Read and check a poses file (see the module docstring).

    Raises:
        PathFileError: the file is missing, unreadable or malformed.
    """
    path = Path(path)
    if not path.is_file():
        raise PathFileError(f"{path}: poses file not found")
    if path.suffix.lower() == ".npz":
        rows, numbers = _read_npz(path)
    else:
        rows, numbers = _read_csv(path)
    if len(numbers) < 2:  # the row where the second pose should be
        missing_row = rows[-1] + 1 if rows else 1
        raise PathFileError(f"{path}:{missing_row}:1: needs at least 2 poses, has {len(numbers)}")
    if len(numbers) > MAX_POSES:
        raise PathFileError(f"{path}: {len(numbers)} poses; at most {MAX_POSES}")
    data = np.array(numbers, dtype=float)
    for i, (row, values) in enumerate(zip(rows, data)):
        for col, value in enumerate(values):
            if not math.isfinite(value):
                raise PathFileError(f"{path}:{row}:{col + 1}: {COLUMNS[col]} is {value} (must be finite)")
        if i and not values[0] > data[i - 1, 0]:
            raise PathFileError(f"{path}:{row}:1: time {values[0]:g} s does not increase "
                                f"(the row before has {data[i - 1, 0]:g} s)")
        norm = float(np.linalg.norm(values[4:8]))
        if abs(norm - 1.0) > _UNIT_TOLERANCE:
            raise PathFileError(f"{path}:{row}:5: quaternion (qx, qy, qz, qw) has norm {norm:.6g}; "
                                "it must be a unit quaternion")
    quaternions = data[:, 4:8] / np.linalg.norm(data[:, 4:8], axis=1, keepdims=True)
    return PathData(times=data[:, 0] - data[0, 0], positions=data[:, 1:4].copy(), quaternions=quaternions)


def _read_csv(path: Path) -> tuple[list[int], list[list[float]]]:
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise PathFileError(f"{path}: cannot read: {err}") from err
    rows, numbers = [], []
    for line_no, fields in enumerate(csv.reader(text.splitlines()), start=1):
        if not fields or all(not f.strip() for f in fields):
            continue
        cells = [f.strip() for f in fields]
        if not numbers and not rows and [c.lower() for c in cells] == list(COLUMNS):
            continue  # the header
        if len(cells) != len(COLUMNS):
            raise PathFileError(f"{path}:{line_no}:1: expected {len(COLUMNS)} values "
                                f"({','.join(COLUMNS)}), got {len(cells)}")
        values = []
        for col, cell in enumerate(cells):
            try:
                values.append(float(cell))
            except ValueError:
                raise PathFileError(f"{path}:{line_no}:{col + 1}: {COLUMNS[col]} is not a number "
                                    f"(got {cell[:40]!r})") from None
        rows.append(line_no)
        numbers.append(values)
    return rows, numbers


def _read_npz(path: Path) -> tuple[list[int], list[list[float]]]:
    try:
        with np.load(path, allow_pickle=False) as archive:
            arrays = {name: np.asarray(archive[name]) for name in archive.files}
    except (OSError, ValueError) as err:
        raise PathFileError(f"{path}: cannot read as .npz: {err}") from err
    if "poses" in arrays:
        poses = arrays["poses"]
        if poses.ndim != 2 or poses.shape[1] != len(COLUMNS):
            raise PathFileError(f"{path}: array 'poses' has shape {poses.shape}, expected (M, 8)")
    elif {"time", "position", "quaternion"} <= arrays.keys():
        time_, pos, quat = arrays["time"], arrays["position"], arrays["quaternion"]
        if time_.ndim != 1 or pos.shape != (len(time_), 3) or quat.shape != (len(time_), 4):
            raise PathFileError(f"{path}: arrays time {time_.shape}, position {pos.shape}, quaternion "
                                f"{quat.shape}; expected (M,), (M, 3), (M, 4)")
        poses = np.column_stack([time_, pos, quat])
    else:
        raise PathFileError(f"{path}: expected arrays 'time', 'position', 'quaternion' or 'poses'; "
                            f"found {sorted(arrays)}")
    if not np.issubdtype(poses.dtype, np.number):
        raise PathFileError(f"{path}: the poses are not numbers (dtype {poses.dtype})")
    return list(range(1, len(poses) + 1)), poses.astype(float).tolist()
