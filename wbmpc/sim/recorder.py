"""The recorder of a trial: the poses scored in Table I, taken at requested times."""

from __future__ import annotations

import numpy as np

from ..model.lie import rotation_angle_deg
from ..model.robot import Robot
from ..tasks.reference import Reference
from .plant import PlantSample

__all__ = ["Recorder", "MotionLog", "tracking_errors"]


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
