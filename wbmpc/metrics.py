"""Tracking accuracy in the paper's Table I form."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from .reference import Reference
from .robot import Robot

__all__ = ["tracking_errors", "table1_statistics", "rotation_angle_deg"]


def rotation_angle_deg(R_ref: np.ndarray, R: np.ndarray) -> float:
    """Angle [deg] of the relative rotation ``R_ref^T R`` (geodesic distance on SO(3))."""
    cos = 0.5 * (np.trace(R_ref.T @ R) - 1.0)
    return math.degrees(math.acos(min(1.0, max(-1.0, cos))))


def tracking_errors(robot: Robot, reference: Reference, times: np.ndarray, states: np.ndarray):
    """Position [m] and rotation [deg] errors of the end effector at ``states`` vs ``reference``.

    Returns ``(position_errors (M,), rotation_errors (M,), ee_positions (M, 3), reference (M, 3))``
    for the first M = len(states) times.
    """
    M = len(states)
    p_ref, R_ref = reference.sample(times[:M])
    pos_err = np.empty(M)
    rot_err = np.empty(M)
    ee = np.empty((M, 3))
    for i, q in enumerate(states):
        placement = robot.end_effector_placement(q)
        ee[i] = placement.translation
        pos_err[i] = np.linalg.norm(placement.translation - p_ref[i])
        rot_err[i] = rotation_angle_deg(R_ref[i], placement.rotation)
    return pos_err, rot_err, ee, p_ref


def table1_statistics(position_errors: np.ndarray, rotation_errors: np.ndarray) -> dict[str, float]:
    """Mean and (population) standard deviation of the errors, the paper's Table I columns."""
    if len(position_errors) == 0:
        nan = float("nan")
        return {"mu_pos_m": nan, "sigma_pos_m": nan, "mu_rot_deg": nan, "sigma_rot_deg": nan,
                "max_pos_m": nan}
    return {
        "mu_pos_m": float(np.mean(position_errors)),
        "sigma_pos_m": float(np.std(position_errors)),
        "mu_rot_deg": float(np.mean(rotation_errors)),
        "sigma_rot_deg": float(np.std(rotation_errors)),
        "max_pos_m": float(np.max(position_errors)),
    }
