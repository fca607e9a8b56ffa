"""Tracking accuracy in the paper's Table I form, and the pooled timing statistics, once."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..model.lie import rotation_angle_deg
from ..model.robot import Robot
from ..sim.recorder import tracking_errors
from ..tasks.reference import GoalSegment

__all__ = ["tracking_errors", "table1_statistics", "goal_metrics", "goal_reached",
           "quaternion_component_error", "median_p95"]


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


def quaternion_component_error(rotation: np.ndarray, target: np.ndarray) -> float:
    """Largest component difference [-] of the unit quaternions of two rotation matrices,
    ``max_i |q_i - s q*_i|`` with the sign ``s = sign(q . q*)`` that makes them nearest (q and
    -q are the same rotation); OCS2's goal test bounds it by 1e-2 (about 1.1 deg about one axis)."""
    q = pin.Quaternion(rotation).coeffs()
    q_target = pin.Quaternion(target).coeffs()
    sign = 1.0 if float(q @ q_target) >= 0 else -1.0
    return float(np.max(np.abs(q - sign * q_target)))


def goal_metrics(robot: Robot, goal: GoalSegment, times: np.ndarray, states: np.ndarray,
                 time_limit: float, tolerance, contact: bool) -> dict:
    """The figures of a goal task from the recorded (true) states at ``times`` [s].

    With ``p(t)``, ``R(t)`` the end-effector pose, ``p*``, ``R*`` the goal and ``p_0`` the start:

    - ``goal_pos_axis_m`` = ``max_i |p_i(T) - p*_i|`` [m] and ``goal_quat_comp`` =
      :func:`quaternion_component_error` of ``R(T)``, ``R*``, at the recorded pose nearest the
      time limit ``T`` (the last pose of the scored window);
    - ``goal_pos_m`` [m], ``goal_rot_deg`` [deg]: the same pose's distance and geodesic angle;
    - ``goal_settle_s`` [s]: the first recorded time from which every pose up to ``T`` is within
      the tolerance band (``tolerance.position_m`` per axis, ``tolerance.quaternion`` per
      component); NaN if the pose at ``T`` is not (resolution: the recording interval);
    - ``goal_overshoot_m`` [m]: how far the end effector passed the goal along the approach
      direction, ``max_t max(0, (p(t) - p*) . d)``, ``d = (p* - p_0) / |p* - p_0|``;
    - ``ee_path_m``, ``base_path_m`` [m]: lengths of the polylines through the recorded
      end-effector and base positions (the tail included);
    - ``goal_success``: within the tolerance at ``T`` and no contact.
    """
    times = np.asarray(times, float)
    placements = [robot.end_effector_placement(q) for q in states]
    positions = np.array([m.translation for m in placements]).reshape(-1, 3)
    in_limit = times <= time_limit + 1e-9
    if not np.any(in_limit):
        nan = float("nan")
        return {"goal_pos_axis_m": nan, "goal_quat_comp": nan, "goal_pos_m": nan,
                "goal_rot_deg": nan, "goal_settle_s": nan, "goal_overshoot_m": nan,
                "ee_path_m": nan, "base_path_m": nan, "goal_success": False}
    axis_err = np.max(np.abs(positions - goal.goal), axis=1)
    quat_err = np.array([quaternion_component_error(m.rotation, goal.goal_rotation) for m in placements])
    inside = (axis_err <= tolerance.position_m) & (quat_err <= tolerance.quaternion)
    k = int(np.flatnonzero(in_limit)[-1])  # the pose at the time limit
    settle = float("nan")
    if inside[k]:
        outside = np.flatnonzero(~inside[:k + 1])
        settle = float(times[outside[-1] + 1] if len(outside) else times[0])
    approach = goal.goal - goal.start
    length = float(np.linalg.norm(approach))
    overshoot = (float(max(0.0, np.max((positions - goal.goal) @ (approach / length))))
                 if length > 1e-9 else 0.0)
    base = np.asarray(states)[:, :3]
    return {
        "goal_pos_axis_m": float(axis_err[k]),
        "goal_quat_comp": float(quat_err[k]),
        "goal_pos_m": float(np.linalg.norm(positions[k] - goal.goal)),
        "goal_rot_deg": float(rotation_angle_deg(goal.goal_rotation, placements[k].rotation)),
        "goal_settle_s": settle,
        "goal_overshoot_m": overshoot,
        "ee_path_m": float(np.sum(np.linalg.norm(np.diff(positions, axis=0), axis=1))),
        "base_path_m": float(np.sum(np.linalg.norm(np.diff(base, axis=0), axis=1))),
        "goal_success": bool(inside[k] and not contact),
    }


def goal_reached(value) -> bool:
    """Whether a ``goal_success`` cell says yes: a record's bool, or a table's cell read back from
    CSV (True, "True", 1, 1.0)."""
    return str(value).strip().lower() in ("true", "1", "1.0")


def median_p95(*samples) -> tuple[float, float]:
    """Median and 95th percentile of the pooled samples (arrays or lists); NaN, NaN if empty."""
    parts = [np.asarray(s, dtype=float).ravel() for s in samples]
    values = np.concatenate(parts) if parts else np.zeros(0)
    if len(values) == 0:
        return float("nan"), float("nan")
    return float(np.median(values)), float(np.percentile(values, 95))
