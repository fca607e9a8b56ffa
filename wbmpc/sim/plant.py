"""The Plant protocol: what the closed loop needs of the thing it controls.

A plant holds the robot's true state, takes a held command ``u = [v, omega, qdot_arm]``, advances
in whole physics steps of ``step_us`` microseconds of simulated time, and says what the MPC is
told about the state (``measured_state``: a new measurement, with the plant's estimation model).
Three plants implement it: :class:`~wbmpc.sim.kinematic_plant.KinematicPlant` (exact integration
of the MPC's own model), :class:`~wbmpc.sim.pybullet_plant.PyBulletPlant` and
:class:`~wbmpc.sim.mujoco_plant.MuJoCoPlant` (physics). A physics plant also has
``set_scene(scene)``, which adds a :class:`~wbmpc.model.obstacles.Scene`'s obstacles as static
bodies the robot can hit (the kinematic plant has no contact: the trial monitor finds it).
"""

from __future__ import annotations

from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

from .estimator import StateEstimator

__all__ = ["Plant", "PlantSample", "period_us"]


class PlantSample(NamedTuple):
    """What a recorder logs for a requested time.

    Attributes:
        time_s: The time [s] the sample refers to.
        true_state: (nq,) the true configuration then.
        measured_state: (nq,) what the plant's measurement said then.
    """

    time_s: float
    true_state: np.ndarray
    measured_state: np.ndarray


@runtime_checkable
class Plant(Protocol):
    """A simulated robot in simulated time (integer microseconds).

    Attributes:
        name: The plant's name (``kinematic``, ``pybullet``).
        step_us: Physics period [µs]; the closed loop ticks at this period, and the MPC and policy
            periods must be whole multiples of it.
        time_us: Simulated time [µs] of the current state (0 after :meth:`reset`).
        estimator: The measurement model behind :meth:`measured_state` (None: exact).
    """

    name: str
    step_us: int
    time_us: int
    estimator: StateEstimator | None

    def reset(self, q: np.ndarray) -> np.ndarray:
        """Start at configuration q (nq,) at time 0 and return the true state then.

        A physical plant stands the robot on the ground at q's planar pose and lets it settle
        before time 0, so the returned state may differ from q.
        """
        ...

    def command(self, u: np.ndarray) -> None:
        """Hold the input u [m/s, rad/s, rad/s...] from now until the next command."""
        ...

    def advance_to(self, t_us: int) -> None:
        """Advance in whole physics steps until the simulated time reaches ``t_us`` [µs]."""
        ...

    def true_state(self) -> np.ndarray:
        """The true configuration (nq,) now: ``[base xyz, quaternion xyzw, arm q]``."""
        ...

    def measured_state(self) -> np.ndarray:
        """A new measurement of the configuration now (each call is a new measurement)."""
        ...

    def sample(self, t: float) -> PlantSample:
        """The sample for a time t [s] within the last physics step (``time - step < t <= time``).

        A plant that knows its motion between steps returns the state at t; one that only knows
        its state at the steps returns the current true state and last measurement, with the
        current time.
        """
        ...

    def close(self) -> None:
        """Release what the plant holds (a physics client); idempotent."""
        ...


def period_us(rate_hz: float, what: str) -> int:
    """The period [µs] of a rate [Hz]; raises ``ValueError`` naming ``what`` if not whole."""
    period = 1e6 / rate_hz
    if abs(period - round(period)) > 1e-6:
        raise ValueError(f"{what} = {rate_hz} Hz has no whole-microsecond period")
    return int(round(period))
