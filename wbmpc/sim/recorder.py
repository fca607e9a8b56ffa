"""The recorder of a trial: the poses scored in Table I, taken at requested times."""

from __future__ import annotations

import numpy as np

from .plant import PlantSample

__all__ = ["Recorder", "MotionLog"]


class Recorder:
    """Logs a :class:`~wbmpc.sim.plant.PlantSample` for each requested time, in order.

    Attributes:
        targets: (M,) requested times [s], increasing.
        times: (M,) times [s] of the samples taken (a plant sampled at its physics steps stamps
            the step's time); ``true_states``, ``measured_states``: (M, nq).
        count: Number of samples taken so far.
    """

    def __init__(self, targets: np.ndarray, nq: int):
        self.targets = np.asarray(targets, dtype=float)
        self.times = np.empty(len(self.targets))
        self.true_states = np.empty((len(self.targets), nq))
        self.measured_states = np.empty((len(self.targets), nq))
        self.count = 0

    @property
    def complete(self) -> bool:
        return self.count == len(self.targets)

    def due(self, t: float) -> bool:
        """Whether the next requested time is at or before t [s] (to 1 ns)."""
        return self.count < len(self.targets) and self.targets[self.count] <= t + 1e-9

    @property
    def next_target(self) -> float:
        return float(self.targets[self.count])

    def record(self, sample: PlantSample) -> None:
        i = self.count
        self.times[i] = sample.time_s
        self.true_states[i] = sample.true_state
        self.measured_states[i] = sample.measured_state
        self.count += 1

    @property
    def finite(self) -> bool:
        return bool(np.all(np.isfinite(self.true_states[:self.count])))


class MotionLog:
    """The true configuration at a fixed rate over the whole trial, for replays.

    Takes ``plant.true_state()`` only (never a measurement: the estimator's noise stream is
    the same with or without a log).

    Attributes:
        rate_hz: Sampling rate [Hz]; ``times`` (M,) [s], ``states`` (M, nq): the samples taken.
    """

    def __init__(self, rate_hz: float, t_end: float, nq: int):
        self.rate_hz = float(rate_hz)
        n = int(np.floor(t_end * self.rate_hz + 1e-9)) + 1
        self.targets = np.arange(n) / self.rate_hz
        self._times = np.empty(n)
        self._states = np.empty((n, nq))
        self.count = 0

    def due(self, t: float) -> bool:
        """Whether the next sample is due at or before t [s] (to 1 ns)."""
        return self.count < len(self.targets) and self.targets[self.count] <= t + 1e-9

    def record(self, t: float, true_state: np.ndarray) -> None:
        self._times[self.count] = t
        self._states[self.count] = true_state
        self.count += 1

    @property
    def times(self) -> np.ndarray:
        return self._times[:self.count]

    @property
    def states(self) -> np.ndarray:
        return self._states[:self.count]
