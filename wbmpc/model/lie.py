"""Rotation helpers on the base pose, written once.

Configurations follow pinocchio's free-flyer layout ``q = [r (3), quaternion x y z w (4), ...]``.
Yaw is the rotation about world z; the *heading* of a base pose is its yaw alone (the frame with
x forward along the ground, y left, z up).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

__all__ = ["skew", "yaw_rotation", "yaw_quaternion", "base_rotation", "world_z_in_base",
           "heading_rotation", "pitch_deg", "normalize_base_quaternion", "rotation_angle_deg"]


def skew(a: np.ndarray) -> np.ndarray:
    """The cross-product matrix ``[a]_x`` with ``[a]_x b = a x b``."""
    x, y, z = a.tolist()
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def yaw_rotation(angle: float) -> np.ndarray:
    """``Rz(angle)`` [rad] as a 3x3 matrix."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def yaw_quaternion(angle: float) -> np.ndarray:
    """Quaternion (x, y, z, w) of ``Rz(angle)`` [rad]."""
    return np.array([0.0, 0.0, math.sin(angle / 2.0), math.cos(angle / 2.0)])


def base_rotation(q: np.ndarray) -> np.ndarray:
    """World rotation of the base, from the quaternion ``q[3:7]`` (x, y, z, w)."""
    return pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()


def world_z_in_base(q: np.ndarray) -> np.ndarray:
    """The world z axis in base coordinates, ``R^T e_z`` (the third row of R), from ``q[3:7]``."""
    x, y, z, w = q[3:7].tolist()
    return np.array([2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)])


def heading_rotation(q: np.ndarray) -> np.ndarray:
    """The yaw-only rotation of the base pose ``q`` (x forward, y left, z up)."""
    R = base_rotation(q)
    return yaw_rotation(np.arctan2(R[1, 0], R[0, 0]))


def pitch_deg(q: np.ndarray) -> float:
    """Pitch [deg] of the base (URDF rpy convention, positive: nose down)."""
    return float(np.rad2deg(pin.rpy.matrixToRpy(base_rotation(q))[1]))


def normalize_base_quaternion(q: np.ndarray) -> np.ndarray:
    """Rescale ``q[3:7]`` to unit length in place (after integration); returns ``q``."""
    q[3:7] /= math.sqrt(q[3:7] @ q[3:7])
    return q


def rotation_angle_deg(R_ref: np.ndarray, R: np.ndarray) -> float:
    """Angle [deg] of the relative rotation ``R_ref^T R`` (geodesic distance on SO(3))."""
    cos = 0.5 * (np.trace(R_ref.T @ R) - 1.0)
    return math.degrees(math.acos(min(1.0, max(-1.0, cos))))
