"""The kinematic plant: an ideal robot that executes the commanded velocities exactly.

It integrates the MPC's own model (paper eq. 1, exact zero-order hold), so it knows its motion
between physics steps: :meth:`KinematicPlant.sample` returns the state at any requested time.
Its measurement is exact unless it is given a :class:`~wbmpc.sim.estimator.StateEstimator`.
"""

from __future__ import annotations

import numpy as np

from ..model.kinematic_model import KinematicModel
from .estimator import StateEstimator
from .plant import PlantSample

__all__ = ["KinematicPlant"]


class KinematicPlant:
    """Exact integration of eq. (1) under the held command, in steps of ``step_us``.

    Attributes:
        model: The discrete kinematic model.
        step_us: Physics period [µs] (the loop's tick: by default the gcd of the MPC and policy
            periods, 2000 µs for 100 Hz / 250 Hz).
        estimator: Optional measurement model; None: measurements are the true state.
        state: Current configuration (nq,).
    """

    name = "kinematic"

    def __init__(self, model: KinematicModel, step_us: int, estimator: StateEstimator | None = None):
        if step_us < 1:
            raise ValueError("the physics step must be at least 1 µs")
        self.model = model
        self.step_us = int(step_us)
        self.estimator = estimator
        self.state = np.zeros(model.robot.nq)
        self.time_us = 0
        self._u = np.zeros(model.nu)
        self._previous: tuple[np.ndarray, np.ndarray] | None = None  # (state, input) of the last step
        self._last_measurement: np.ndarray | None = None

    def reset(self, q: np.ndarray) -> np.ndarray:
        self.state = np.array(q, dtype=float)
        self.time_us = 0
        self._u = np.zeros(self.model.nu)
        self._previous = None
        if self.estimator is not None:
            self.estimator.observe(self.state)
        return self.state.copy()

    def command(self, u: np.ndarray) -> None:
        self._u = np.asarray(u, dtype=float)

    def advance_to(self, t_us: int) -> None:
        dt = self.step_us * 1e-6
        while self.time_us < t_us:
            self._previous = (self.state, self._u)
            self.state = self.model.step(self.state, self._u, dt)
            self.time_us += self.step_us
            if self.estimator is not None:
                self.estimator.observe(self.state)

    def true_state(self) -> np.ndarray:
        return self.state

    def measured_state(self) -> np.ndarray:
        if self.estimator is None:
            measurement = self.state.copy()
        else:
            measurement = self.estimator.estimate()
        self._last_measurement = measurement
        return measurement

    def sample(self, t: float) -> PlantSample:
        """The exact state at t [s] (the last step's start state moved under its held input)."""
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
