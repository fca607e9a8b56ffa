"""Checks of the true state during a trial: collisions (coal) with the robot itself and with
the scene's obstacles, joint limits, base pitch."""

from __future__ import annotations

import math
from operator import sub

import numpy as np

from ..model.lie import pitch_deg
from ..model.robot import Robot
from ..model.scene import SceneDistances
from .collision_checker import CollisionChecker

__all__ = ["TrialMonitor"]


class TrialMonitor:
    """Watches the true state at every policy step.

    Attributes:
        checker: coal distance queries (None: collisions are not checked, e.g. a robot whose
            collision model is not supported; the collision figures are then NaN / -1).
        min_arm_base_clearance: Smallest signed distance [m] so far over the arm-base pairs that
            some joint moves (see :class:`CollisionChecker`), with the closest pair's names in
            ``closest_arm_base_pair``.
        min_self_clearance: The same over the arm-arm pairs [m] (``closest_self_pair``).
        collision_steps: Checks with a clearance <= 0 (contact or penetration).
        max_violation: Largest joint-limit violation [rad] (0 inside the limits).
        max_pitch_deg: Largest absolute base pitch [deg].
    """

    def __init__(self, robot: Robot, checker: CollisionChecker | None = None,
                 scene: SceneDistances | None = None):
        self.checker = checker
        self.scene = scene
        self.min_env_clearance = float("inf")
        self.env_collision_steps = 0
        self.closest_env_pair = ""
        self.lower, self.upper = robot.arm_q_lower, robot.arm_q_upper
        self._lower, self._upper = self.lower.tolist(), self.upper.tolist()
        self.min_arm_base_clearance = float("inf")
        self.closest_arm_base_pair = ""
        self.min_self_clearance = float("inf")
        self.closest_self_pair = ""
        self.collision_steps = 0
        self.max_violation = 0.0
        self.max_pitch_deg = 0.0

    def check(self, q: np.ndarray) -> None:
        """Update every figure with the true configuration q (finite: the closed loop stops at
        a non-finite state before it is checked)."""
        arm = q[7:].tolist()
        self.max_violation = max(self.max_violation, *map(max, map(sub, self._lower, arm),
                                                          map(sub, arm, self._upper)))
        x, y = float(q[3]), float(q[4])
        if x != 0.0 or y != 0.0:  # a yaw-only base quaternion has no pitch
            # |pitch| is at most the tilt of the base's z axis, 2 asin(|(x, y)|) (unit
            # quaternion; 1e-9 deg for the rounding): only a tilt above the maximum can raise it
            tilt_deg = math.degrees(2.0 * math.asin(min(1.0, math.sqrt(x * x + y * y))))
            if tilt_deg + 1e-9 >= self.max_pitch_deg:
                self.max_pitch_deg = max(self.max_pitch_deg, abs(pitch_deg(q)))
        if self.checker is not None:
            # only pairs that could lower a running minimum or be in contact are computed
            # (sphere and motion bounds: CollisionChecker.clearances_within)
            closest = self.checker.clearances_within(q, self.min_arm_base_clearance,
                                                     self.min_self_clearance)
            if closest.arm_base < self.min_arm_base_clearance:
                self.min_arm_base_clearance = closest.arm_base
                self.closest_arm_base_pair = closest.arm_base_pair
            if closest.arm_arm < self.min_self_clearance:
                self.min_self_clearance = closest.arm_arm
                self.closest_self_pair = closest.arm_arm_pair
            self.collision_steps += closest.overall <= 0.0
        if self.scene is not None:
            # only pairs that could lower the running minimum or be in contact are computed
            closest = self.scene.closest(q, within=max(self.min_env_clearance, 0.0),
                                         witness_points=False, motion_bound=True)
            if closest is not None:
                if closest.distance < self.min_env_clearance:
                    self.min_env_clearance = closest.distance
                    self.closest_env_pair = f"{closest.robot_object} / {closest.obstacle}"
                self.env_collision_steps += closest.distance <= 0.0

    @property
    def collided(self) -> bool:
        return self.collision_steps > 0 or self.env_collision_steps > 0

    def collision_metrics(self) -> dict:
        """The collision and joint-limit columns of a trial's row: ``min_clearance_m`` is the
        smaller of the arm-base and the arm-arm (self) clearance [m]."""
        checked = self.checker is not None
        nan = float("nan")
        return {"min_clearance_m": min(self.min_arm_base_clearance, self.min_self_clearance)
                if checked else nan,
                "min_arm_base_clearance_m": self.min_arm_base_clearance if checked else nan,
                "closest_arm_base_pair": self.closest_arm_base_pair,
                "min_self_clearance_m": self.min_self_clearance if checked else nan,
                "closest_self_pair": self.closest_self_pair,
                "collision_steps": int(self.collision_steps) if checked else -1,
                "max_joint_limit_violation_rad": max(self.max_violation, 0.0),
                **self.environment_metrics()}

    def environment_metrics(self) -> dict:
        """The obstacle columns (none without a scene): the smallest robot-obstacle signed
        distance [m], the checks in contact, and the pair that came closest."""
        if self.scene is None:
            return {}
        return {"min_env_clearance_m": self.min_env_clearance,
                "env_collision_steps": int(self.env_collision_steps),
                "closest_env_pair": self.closest_env_pair}
