"""State-estimation model: what the MPC is told about the robot's state.

The real MabiMobile localises with a visual-inertial tracking camera, whose estimate of the
base pose is noisy, drifts with the distance travelled and arrives late; the arm's encoders
are nearly exact. :class:`StateEstimator` turns the plant's true state into such an estimate,
deterministically for a given seed:

- **latency**: the estimate at time t is built from the true state at ``t - latency``;
- **drift** (odometry error growing with the distance travelled d [m]): the estimated base
  displacement is the true one scaled by ``1 + s`` and rotated about the vertical by ``e``,
  with ``s ~ N(0, drift_per_distance)`` and ``e ~ N(0, drift_yaw_rad)`` drawn once per trial
  (a position error proportional to d: ~1 % of it at the default profile), plus a planar
  random walk of ``drift_walk_m`` per sqrt(metre) travelled; the estimated heading turns by
  ``e * d`` (``e`` per metre travelled); the estimated height drifts by ``h * d`` with
  ``h ~ N(0, vertical_drift_per_distance)`` (a visual-inertial odometry drifts in every axis:
  the sprayed line of a path commanded relative to the start drifts vertically);
- **noise**: white Gaussian noise on the base position (``position_noise_m`` per axis), on
  the base orientation (``orientation_noise_rad`` per axis, applied as a rotation) and on
  each encoder (``joint_noise_rad``), drawn at every estimate;
- **rate**: with ``rate_hz`` > 0 the base pose is a new camera frame only every ``1/rate_hz``
  s (whole physics steps); between frames the last one is held (the encoders stay fresh).

Profiles: ``ideal`` (all zero) and ``tracking_camera`` (``default`` is the same profile under
its older name, kept so that configs and results that name it stay as they are). Its figures, typical of a tracking camera
on a slow mobile base (e.g. the Intel RealSense T265 class used on the MabiMobile):
position noise 2 mm, orientation noise 0.1°, scale/heading drift 1 % of the distance
travelled, random walk 2 mm/sqrt(m), latency 5 ms; encoder noise 1e-4 rad (17-bit encoders
are ~5e-5 rad per count).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..model.lie import base_rotation, yaw_rotation

__all__ = ["NoiseProfile", "PROFILES", "StateEstimator"]

#: Standard normals drawn from the estimator's generator at a time.
_BLOCK = 4096


@dataclass(frozen=True)
class NoiseProfile:
    """Magnitudes of the estimation errors (see the module docstring). Units: m, rad, s.

    ``name`` is what reports call the profile.
    """

    name: str = "custom"
    position_noise_m: float = 0.0
    orientation_noise_rad: float = 0.0
    drift_per_distance: float = 0.0
    drift_yaw_rad: float = 0.0
    drift_walk_m: float = 0.0
    latency_s: float = 0.0
    joint_noise_rad: float = 0.0
    vertical_drift_per_distance: float = 0.0
    rate_hz: float = 0.0


def _tracking_camera(name: str) -> NoiseProfile:
    return NoiseProfile(name=name, position_noise_m=0.002, orientation_noise_rad=np.deg2rad(0.1),
                        drift_per_distance=0.01, drift_yaw_rad=0.01, drift_walk_m=0.002,
                        latency_s=0.005, joint_noise_rad=1e-4)


PROFILES = {
    "ideal": NoiseProfile(name="ideal"),
    "tracking_camera": _tracking_camera("tracking_camera"),
    "default": _tracking_camera("default"),
}


class StateEstimator:
    """Estimates ``[base position, base quaternion (x, y, z, w), arm q]`` from true states.

    Call :meth:`observe` with the true state at every physics step (in order), then
    :meth:`estimate` for the estimate at the latest time.
    """

    def __init__(self, profile: NoiseProfile, seed: int, physics_dt: float, n_arm: int):
        self.profile = profile
        self.rng = np.random.default_rng(seed)
        self.delay_steps = int(round(profile.latency_s / physics_dt))
        self._buffer: deque = deque(maxlen=self.delay_steps + 1)
        self.n_arm = n_arm
        self.scale = 1.0 + self.rng.normal(0.0, profile.drift_per_distance) if profile.drift_per_distance else 1.0
        self.yaw = self.rng.normal(0.0, profile.drift_yaw_rad) if profile.drift_yaw_rad else 0.0
        self.vertical = (self.rng.normal(0.0, profile.vertical_drift_per_distance)
                         if profile.vertical_drift_per_distance else 0.0)
        # a camera frame every `frame_steps` physics steps (0: every estimate is a new frame)
        self.frame_steps = int(round(1.0 / (profile.rate_hz * physics_dt))) if profile.rate_hz else 0
        self._steps = 0
        self._frame: tuple[int, np.ndarray] | None = None  # (step, base pose) of the last frame
        self.rotation = yaw_rotation(self.yaw)
        self._origin: np.ndarray | None = None
        self._last: np.ndarray | None = None
        self._walk = (0.0, 0.0)  # the random walk's planar offset [m] (floats: updated per step)
        self.distance = 0.0
        self._normals: list[float] = []  # standard normals drawn ahead from rng (see _draw)
        self._next = 0

    def _draw(self, scale: float, n: int) -> list[float]:
        """``rng.normal(0.0, scale, n)`` as floats, bit for bit, from standard normals drawn
        ahead in blocks: numpy computes ``loc + scale * z`` from the generator's next standard
        normals in turn, and a block of them is the same sequence (the rng has no other
        consumer). Per physics step this costs a few float operations instead of numpy's
        calls and temporaries."""
        if self._next + n > len(self._normals):
            self._normals = self._normals[self._next:] + self.rng.standard_normal(_BLOCK).tolist()
            self._next = 0
        z = self._normals[self._next:self._next + n]
        self._next += n
        return [0.0 + scale * v for v in z]

    def observe(self, x_true: np.ndarray) -> None:
        """Take the true state of the next physics step (copied)."""
        x = np.array(x_true, dtype=float)
        px, py = float(x[0]), float(x[1])
        if self._origin is None:
            self._origin = x[:3].copy()
            self._last = (px, py)
        dx, dy = px - self._last[0], py - self._last[1]
        step = math.sqrt(dx * dx + dy * dy)
        if step > 0 and self.profile.drift_walk_m:
            wx, wy = self._draw(self.profile.drift_walk_m * math.sqrt(step), 2)
            self._walk = (self._walk[0] + wx, self._walk[1] + wy)
        self.distance += step
        self._last = (px, py)
        self._buffer.append((x, self.distance))
        self._steps += 1

    @property
    def walk(self) -> np.ndarray:
        """The random walk's planar offset so far [m] (x, y, 0)."""
        return np.array([self._walk[0], self._walk[1], 0.0])

    def estimate(self) -> np.ndarray:
        """The estimate of the (delayed) true state, with drift and noise."""
        x, distance = self._buffer[0]  # the oldest kept state: `latency` ago
        x = x.copy()
        p = self.profile
        if self.frame_steps and self._frame is not None and \
                self._steps - self._frame[0] < self.frame_steps:
            x[:7] = self._frame[1]  # between camera frames: the last frame's base pose
            if p.joint_noise_rad:
                x[7:] += self._draw(p.joint_noise_rad, self.n_arm)
            return x
        # the base position in floats, as numpy would round it element by element:
        # origin + scale * (rotation @ displacement) + walk (+ noise)
        drifted = (self.rotation @ (x[:3] - self._origin)).tolist()
        origin, walk = self._origin.tolist(), (self._walk[0], self._walk[1], 0.0)
        position = [o + self.scale * d + w for o, d, w in zip(origin, drifted, walk)]
        if p.position_noise_m:
            position = [v + n for v, n in zip(position, self._draw(p.position_noise_m, 3))]
        if self.vertical:
            position[2] += self.vertical * distance
        x[:3] = position
        R = yaw_rotation(self.yaw * distance) @ base_rotation(x)
        if p.orientation_noise_rad:
            R = R @ pin.exp3(np.array(self._draw(p.orientation_noise_rad, 3)))
        x[3:7] = pin.Quaternion(R).coeffs()
        if self.frame_steps:
            self._frame = (self._steps, x[:7].copy())
        if p.joint_noise_rad:
            x[7:] += self._draw(p.joint_noise_rad, self.n_arm)
        return x
