"""Checks of the true state during a trial: collisions (coal) with the robot itself and with
the scene's obstacles, joint limits, base pitch."""

from __future__ import annotations

import math

import numpy as np

from ..model.lie import pitch_deg
from ..model.robot import Robot
from ..model.scene_distances import RunningDistance, SceneDistances
from ..model.self_distances import RunningClearances, SelfDistances
from ..model.obstacles import Scene

__all__ = ["TrialMonitor"]


def _figure(read):
    """A monitor figure: reading it first runs the pending checks (:meth:`TrialMonitor.flush`)."""
    def get(monitor):
        monitor.flush()
        return read(monitor)
    return property(get)


class TrialMonitor:
    """Watches the true state at every policy step.

    :meth:`check` keeps the configuration, and the checks run in order, in batches of up to
    :attr:`BATCH` configurations (:meth:`flush`, also on the first read of a figure): the
    collision checks then take one compiled call per check that needs coal, not one per check
    (:meth:`SelfDistances.scan`, :meth:`SceneDistances.scan`). The figures are those of
    checking each configuration as it comes.

    Attributes:
        checker: coal distance queries (None: collisions are not checked, e.g. a robot whose
            collision model is not supported; the collision figures are then NaN / -1).
        min_arm_base_clearance: Smallest signed distance [m] so far over the arm-base pairs that
            some joint moves (see :class:`SelfDistances`), with the closest pair's names in
            ``closest_arm_base_pair``.
        min_self_clearance: The same over the arm-arm pairs [m] (``closest_self_pair``).
        collision_steps: Checks with a clearance <= 0 (contact or penetration).
        max_violation: Largest joint-limit violation [rad] (0 inside the limits).
        max_pitch_deg: Largest absolute base pitch [deg].
    """

    #: Configurations kept before the checks run.
    BATCH = 4096

    min_env_clearance = _figure(lambda m: m._env.distance)
    env_collision_steps = _figure(lambda m: m._env.contacts)
    closest_env_pair = _figure(lambda m: m._env.pair)
    min_arm_base_clearance = _figure(lambda m: m._self.arm_base)
    closest_arm_base_pair = _figure(lambda m: m._self.arm_base_pair)
    min_self_clearance = _figure(lambda m: m._self.arm_arm)
    closest_self_pair = _figure(lambda m: m._self.arm_arm_pair)
    collision_steps = _figure(lambda m: m._self.contacts)
    max_violation = _figure(lambda m: m._max_violation)
    max_pitch_deg = _figure(lambda m: m._max_pitch_deg)

    def __init__(self, robot: Robot, checker: SelfDistances | None = None,
                 scene: SceneDistances | None = None):
        self.checker = checker
        self.scene = scene
        self._pending: list[np.ndarray] = []
        self.lower, self.upper = robot.arm_q_lower, robot.arm_q_upper
        self._self = RunningClearances()
        self._env = RunningDistance()
        self._max_violation = 0.0
        self._max_pitch_deg = 0.0

    @classmethod
    def for_robot(cls, robot: Robot, scene: Scene | None = None,
                  self_collision: bool = True) -> "TrialMonitor":
        """A monitor of ``robot``: its arm-base and arm-arm clearances (``self_collision``) and,
        with a ``scene``, its clearance to the obstacles."""
        return cls(robot, SelfDistances(robot) if self_collision else None,
                   SceneDistances(robot, scene) if scene else None)

    def check(self, q: np.ndarray) -> None:
        """Check the true configuration q (finite: the closed loop stops at a non-finite state
        before it is checked); the checks run in order when :attr:`BATCH` are pending."""
        self._pending.append(q.copy())
        if len(self._pending) >= self.BATCH:
            self.flush()

    def flush(self) -> None:
        """Run the pending checks, in order, into every figure."""
        if not self._pending:
            return
        Q = np.array(self._pending)
        self._pending = []
        arm = Q[:, 7:]  # a difference is exact elementwise: the maximum is the per-check one's
        self._max_violation = max(self._max_violation,
                                  float((self.lower - arm).max(initial=-np.inf)),
                                  float((arm - self.upper).max(initial=-np.inf)))
        for q in Q:
            x, y = float(q[3]), float(q[4])
            if x != 0.0 or y != 0.0:  # a yaw-only base quaternion has no pitch
                # |pitch| is at most the tilt of the base's z axis, 2 asin(|(x, y)|) (unit
                # quaternion; 1e-9 deg for the rounding): only a tilt above the maximum can
                # raise it
                tilt_deg = math.degrees(2.0 * math.asin(min(1.0, math.sqrt(x * x + y * y))))
                if tilt_deg + 1e-9 >= self._max_pitch_deg:
                    self._max_pitch_deg = max(self._max_pitch_deg, abs(pitch_deg(q)))
        if self.checker is not None:
            # only pairs that could lower a running minimum or be in contact are computed
            # (sphere and motion bounds: SelfDistances.clearances_within)
            self.checker.scan(Q, self._self)
        if self.scene is not None:
            self.scene.scan(Q, self._env)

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
