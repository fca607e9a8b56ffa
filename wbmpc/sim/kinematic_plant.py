"""The kinematic plant: an ideal robot that executes the commanded velocities exactly.

It integrates the MPC's own model (paper eq. 1, exact zero-order hold), so it knows its motion
between physics steps: :meth:`KinematicPlant.sample` returns the state at any requested time.
Its measurement is exact unless it is given a :class:`~wbmpc.sim.estimator.StateEstimator`.
"""

from __future__ import annotations

import numpy as np

from ..control.mpc import check_state
from ..model.kinematic_model import KinematicModel, TwistFrame
from ..model.robot import Robot
from .estimator import StateEstimator
from .plant import PlantSample

__all__ = ["KinematicPlant"]


class KinematicPlant:
    """Exact integration of eq. (1) under the held command, in steps of ``step_us``.

    Attributes:
        model: The discrete kinematic model.
        step_us: Physics period [µs] (the loop's tick: by default 2000 µs, the gcd of the
            paper's MPC and policy periods for 100 Hz / 250 Hz).
        estimator: Optional measurement model; None: measurements are the true state.
        state: Current configuration (nq,); None before :meth:`reset`.
    """

    name = "kinematic"

    def __init__(self, robot_or_model: Robot | KinematicModel, step_us: int = 2000,
                 estimator: StateEstimator | None = None, twist_frame: TwistFrame = "world"):
        if not (isinstance(step_us, (int, np.integer)) and step_us >= 1):
            raise ValueError(f"step_us must be a whole number of microseconds >= 1, got {step_us!r}")
        model = robot_or_model if isinstance(robot_or_model, KinematicModel) else \
            KinematicModel(robot_or_model, twist_frame)
        self.model = model
        self.step_us = int(step_us)
        self.estimator = estimator
        self.state: np.ndarray | None = None
        self.time_us = 0
        self._u = np.zeros(model.nu)
        self._previous: tuple[np.ndarray, np.ndarray] | None = None  # (state, input) of the last step
        self._last_measurement: np.ndarray | None = None

    def reset(self, q: np.ndarray) -> np.ndarray:
        self.state = np.array(check_state(q, self.model.robot.nq, f"{self.name} plant: reset"))
        self.time_us = 0
        self._u = np.zeros(self.model.nu)
        self._previous = None
        if self.estimator is not None:
            self.estimator.observe(self.state)
        return self.state.copy()

    def _require_reset(self) -> np.ndarray:
        if self.state is None:
            raise RuntimeError(f"the {self.name} plant has no state yet: call reset(q) first")
        return self.state

    def command(self, u: np.ndarray) -> None:
        u = np.asarray(u, dtype=float)
        if u.shape != (self.model.nu,):
            raise ValueError(f"{self.name} plant: a command has {self.model.nu} values [v, omega, "
                             f"qdot_arm], got shape {u.shape}")
        self._u = u

    def advance_to(self, t_us: int) -> None:
        self._require_reset()
        dt = self.step_us * 1e-6
        while self.time_us < t_us:
            self._previous = (self.state, self._u)
            self.state = self.model.step(self.state, self._u, dt)
            self.time_us += self.step_us
            if self.estimator is not None:
                self.estimator.observe(self.state)

    def true_state(self) -> np.ndarray:
        return self._require_reset()

    def measured_state(self) -> np.ndarray:
        state = self._require_reset()
        if self.estimator is None:
            measurement = state.copy()
        else:
            measurement = self.estimator.estimate()
        self._last_measurement = measurement
        return measurement

    def sample(self, t: float) -> PlantSample:
        """The exact state at t [s] (the last step's start state moved under its held input)."""
        self._require_reset()
        t_now = self.time_us * 1e-6
        if t >= t_now or self._previous is None:
            state = self.model.step(self.state, self._u, max(t - t_now, 0.0))
        else:
            start, u = self._previous
            state = self.model.step(start, u, t - (self.time_us - self.step_us) * 1e-6)
        if self.estimator is None:
            return PlantSample(float(t), state, state)
        return PlantSample(float(t), state, self._last_measurement)

    def close(self) -> None:
        pass
