"""Checks of the true state during a trial: collisions (coal) with the robot itself and with
the scene's obstacles, joint limits, base pitch."""

from __future__ import annotations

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
        min_clearance: Smallest signed distance [m] over every checked pair so far.
        min_arm_base_clearance: The same over the arm-base pairs alone [m].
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
        self.min_clearance = float("inf")
        self.min_arm_base_clearance = float("inf")
        self.collision_steps = 0
        self.max_violation = 0.0
        self.max_pitch_deg = 0.0

    def check(self, q: np.ndarray) -> None:
        """Update every figure with the true configuration q."""
        arm = q[7:]
        self.max_violation = max(self.max_violation, float(np.max(self.lower - arm)),
                                 float(np.max(arm - self.upper)))
        self.max_pitch_deg = max(self.max_pitch_deg, abs(pitch_deg(q)))
        if self.checker is not None:
            clearance, arm_base = self.checker.clearances(q)
            self.min_clearance = min(self.min_clearance, clearance)
            self.min_arm_base_clearance = min(self.min_arm_base_clearance, arm_base)
            self.collision_steps += clearance <= 0.0
        if self.scene is not None:
            closest = self.scene.closest(q)
            if closest is not None:
                if closest.distance < self.min_env_clearance:
                    self.min_env_clearance = closest.distance
                    self.closest_env_pair = f"{closest.robot_object} / {closest.obstacle}"
                self.env_collision_steps += closest.distance <= 0.0

    @property
    def collided(self) -> bool:
        return self.collision_steps > 0 or self.env_collision_steps > 0

    def collision_metrics(self) -> dict:
        """The collision and joint-limit columns of a trial's row."""
        checked = self.checker is not None
        return {"min_clearance_m": self.min_clearance if checked else float("nan"),
                "min_arm_base_clearance_m": self.min_arm_base_clearance if checked else float("nan"),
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
