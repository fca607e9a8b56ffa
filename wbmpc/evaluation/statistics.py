"""Tracking accuracy in the paper's Table I form, and the pooled timing statistics, once."""

from __future__ import annotations

import numpy as np

from ..model.lie import rotation_angle_deg
from ..model.robot import Robot
from ..tasks.reference import Reference

__all__ = ["tracking_errors", "table1_statistics", "median_p95"]


def tracking_errors(robot: Robot, reference: Reference, times: np.ndarray, states: np.ndarray):
    """Position [m] and rotation [deg] errors of the end effector at ``states`` vs ``reference``.

    Returns ``(position_errors (M,), rotation_errors (M,), ee_positions (M, 3), reference (M, 3))``
    for the first M = len(states) times; the rotation error is the geodesic angle of
    ``R_ref^T R``.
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


def median_p95(*samples) -> tuple[float, float]:
    """Median and 95th percentile of the pooled samples (arrays or lists); NaN, NaN if empty."""
    parts = [np.asarray(s, dtype=float).ravel() for s in samples]
    values = np.concatenate(parts) if parts else np.zeros(0)
    if len(values) == 0:
        return float("nan"), float("nan")
    return float(np.median(values)), float(np.percentile(values, 95))
