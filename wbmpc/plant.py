"""Plants the closed loop runs against. The kinematic plant integrates eq. (1) exactly."""

from __future__ import annotations

import numpy as np

from .dynamics import KinematicModel

__all__ = ["KinematicPlant"]


class KinematicPlant:
    """An ideal robot that executes the commanded velocities exactly (zero-order hold).

    Attributes:
        state: Current configuration (nq,).
    """

    def __init__(self, model: KinematicModel, x0: np.ndarray):
        self.model = model
        self.state = np.array(x0, dtype=float)

    def step(self, u: np.ndarray, dt: float) -> np.ndarray:
        """Advance by dt [s] holding input u; returns the new state."""
        self.state = self.model.step(self.state, u, dt)
        return self.state

    def peek(self, u: np.ndarray, dt: float) -> np.ndarray:
        """State after dt [s] under u, without advancing (exact, for off-grid recording)."""
        return self.model.step(self.state, u, dt)
