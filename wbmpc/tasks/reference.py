"""Time-parametrised end-effector references: lines, circles, timed waypoints, goals, functions.

A :class:`Reference` maps times [s] to poses: positions [m] (K, 3) and rotation matrices
(K, 3, 3). A :class:`Trajectory` chains segments in time and remembers which interval is the
*recorded* one (the part of the task that is scored, e.g. the sprayed line). Before its
start and after its end a trajectory holds its first / last pose, so an MPC horizon that
runs past the end sees a standing target. Any Python function of time that returns a pose is
a reference too (:class:`FunctionReference`, :func:`as_reference`).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..jit import choose, helper, kernel
from ..model.lie_kernels import quat_exp3, quat_to_rot

__all__ = [
    "Reference",
    "FunctionReference",
    "as_reference",
    "pose_of",
    "Segment",
    "LineSegment",
    "CircleSegment",
    "WaypointSegment",
    "SplineSegment",
    "GoalSegment",
    "Trajectory",
    "smooth_speed_profile",
    "minimum_jerk_profile",
]


class Reference(ABC):
    """A pose reference ``t -> (p(t), R(t))``: positions [m] and rotation matrices, world frame.

    Attributes:
        t_end: When the task ends [s]: a closed loop run to the reference's end stops here
            (``inf``: a reference without an end; give the loop a duration).
        name: What the reference is called in reports.
    """

    t_end: float = math.inf
    name: str = ""

    @abstractmethod
    def sample(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions (K, 3) [m] and rotations (K, 3, 3) at ``times`` (K,) [s]."""

    def sample_into(self, times: np.ndarray, positions: np.ndarray, rotations: np.ndarray) -> None:
        """:meth:`sample` written into ``positions`` (K, 3) and ``rotations`` (K, 3, 3): the
        MPC's per-update sampling (a :class:`Trajectory` does it without new arrays)."""
        positions[:], rotations[:] = self.sample(times)

    def pose(self, t: float) -> pin.SE3:
        """The pose at time t [s]."""
        p, R = self.sample(np.array([float(t)]))
        return pin.SE3(R[0], p[0])

    def window(self, kind: str = "scored") -> tuple[float, float, str]:
        """The time interval [s] scored for ``kind`` and what it is, in words; a reference
        without segments scores from 0 to its end."""
        if kind not in ("scored", "path", "all"):
            raise ValueError(f"unknown window {kind!r}; valid: scored, path, all")
        return 0.0, self.t_end, "the whole reference"


def pose_of(value, what: str = "pose") -> tuple[np.ndarray, np.ndarray]:
    """``(position (3,) [m], rotation (3, 3))`` of a pose given as a ``pinocchio.SE3``, a 4x4
    homogeneous matrix, or a pair ``(position, rotation)`` with the rotation a 3x3 matrix or a
    unit quaternion (x, y, z, w).

    Raises:
        ValueError: not one of these, not finite, or a rotation that is not one (to 1e-6).
    """
    if isinstance(value, pin.SE3):
        p, R = np.array(value.translation), np.array(value.rotation)
    else:
        array = None
        if not isinstance(value, (tuple, list)):
            array = np.asarray(value, dtype=float)
        if array is not None and array.shape == (4, 4):
            p, R = array[:3, 3].copy(), array[:3, :3].copy()
        elif isinstance(value, (tuple, list)) and len(value) == 2:
            p = np.asarray(value[0], dtype=float).reshape(-1)
            rotation = np.asarray(value[1], dtype=float)
            if rotation.shape == (4,):
                norm = np.linalg.norm(rotation)
                if not norm > 0:
                    raise ValueError(f"{what}: the quaternion is zero")
                x, y, z, w = rotation / norm
                R = pin.Quaternion(w, x, y, z).toRotationMatrix()
            elif rotation.shape == (3, 3):
                R = rotation
            else:
                raise ValueError(f"{what}: a rotation is a 3x3 matrix or a quaternion (x, y, z, w), "
                                 f"got shape {rotation.shape}")
        else:
            raise ValueError(f"{what}: give a pinocchio.SE3, a 4x4 matrix or (position, rotation), "
                             f"got {type(value).__name__}")
    if p.shape != (3,):
        raise ValueError(f"{what}: a position has 3 values [m], got {p.size}")
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(R))):
        raise ValueError(f"{what}: not finite")
    if np.abs(R.T @ R - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0:
        raise ValueError(f"{what}: the rotation is not a rotation matrix (R^T R != I or det < 0)")
    return p, R


class FunctionReference(Reference):
    """A reference given as a Python function of time: ``pose = f(t)`` with t [s] and the pose
    in any form :func:`pose_of` takes (``pinocchio.SE3``, a 4x4 matrix, ``(p, R)`` or
    ``(p, quaternion xyzw)``). ``f`` is called once per node time of every MPC update, so
    keep it cheap.

    Attributes:
        function: The function.
        t_end: When the task ends [s] (inf: give the closed loop a duration).
    """

    def __init__(self, function, t_end: float = math.inf, name: str = ""):
        if not callable(function):
            raise TypeError(f"a reference function must be callable, got {type(function).__name__}")
        if not t_end > 0:
            raise ValueError(f"t_end must be positive [s], got {t_end}")
        self.function = function
        self.t_end = float(t_end)
        self.name = name or getattr(function, "__name__", "function")
        try:
            pose_of(function(0.0), f"reference {self.name!r} at t = 0")
        except ValueError:
            raise
        except Exception as err:  # its own error, where it is made
            raise ValueError(f"reference {self.name!r} fails at t = 0: {type(err).__name__}: "
                             f"{err}") from err

    def sample(self, times):
        times = np.atleast_1d(np.asarray(times, dtype=float))
        positions = np.empty((len(times), 3))
        rotations = np.empty((len(times), 3, 3))
        for k, t in enumerate(times.tolist()):
            positions[k], rotations[k] = pose_of(self.function(t), f"reference {self.name!r} at t = {t:g} s")
        return positions, rotations


def as_reference(reference) -> Reference:
    """``reference`` if it is a :class:`Reference`, a :class:`FunctionReference` of it if it is
    callable.

    Raises:
        TypeError: neither.
    """
    if isinstance(reference, Reference):
        return reference
    if callable(reference):
        return FunctionReference(reference)
    raise TypeError(f"a reference is a wbmpc.tasks.Reference or a function of time returning a "
                    f"pose, got {type(reference).__name__}")


def smooth_speed_profile(t: np.ndarray, length: float, speed: float, ramp_time: float) -> np.ndarray:
    """Arc length s(t) [m] for cruising at ``speed`` [m/s] with raised-cosine speed ramps.

    Speed rises as ``speed * (1 - cos(pi t / T_r)) / 2`` over ``T_r = ramp_time`` [s], cruises,
    and falls symmetrically; duration ``length / speed + T_r``. Acceleration is continuous.
    """
    v, Tr = speed, ramp_time
    T = length / v + Tr
    t = np.clip(np.asarray(t, dtype=float), 0.0, T)

    def ramp(tt):
        if Tr == 0:
            return np.zeros_like(tt)
        return v * (0.5 * tt - Tr / (2 * math.pi) * np.sin(math.pi * tt / Tr))

    s_ramp = 0.5 * v * Tr
    return np.where(
        t < Tr, ramp(t),
        np.where(t <= T - Tr, s_ramp + v * (t - Tr), length - ramp(T - t)),
    )


def minimum_jerk_profile(t: np.ndarray, length: float, duration: float) -> np.ndarray:
    """Arc length of a rest-to-rest minimum-jerk motion: ``L (10 tau^3 - 15 tau^4 + 6 tau^5)``."""
    tau = np.clip(np.asarray(t, dtype=float) / duration, 0.0, 1.0)
    return length * tau**3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)


class Segment(ABC):
    """A piece of a trajectory over local time ``[0, duration]``."""

    duration: float
    recorded: bool = False
    label: str = ""

    def record_window(self) -> tuple[float, float]:
        """Local time interval [s] scored when the segment is ``recorded`` (default: all)."""
        return (0.0, self.duration)

    @abstractmethod
    def positions(self, tau: np.ndarray) -> np.ndarray: ...

    @abstractmethod
    def rotations(self, tau: np.ndarray) -> np.ndarray: ...


@dataclass
class LineSegment(Segment):
    """Straight line from ``start`` to ``end`` [m] at constant orientation.

    ``profile="cruise"``: cruise ``speed`` [m/s] with raised-cosine ramps of ``ramp_time`` [s];
    ``profile="min_jerk"``: rest-to-rest minimum jerk over ``duration`` [s] (``speed`` unused).
    A zero-length line is a hold of ``duration``. With ``run_up=True`` (cruise only) the line
    is extended at both ends by the ramp distance ``speed * ramp_time / 2``, so the speed
    changes happen outside [start, end] and the record window is the constant-speed part,
    as a painter starts the stroke before opening the airbrush.
    """

    start: np.ndarray
    end: np.ndarray
    rotation: np.ndarray
    speed: float = 0.1
    ramp_time: float = 1.0
    profile: str = "cruise"
    duration: float = 0.0
    recorded: bool = False
    label: str = ""
    run_up: bool = False

    def __post_init__(self):
        self.start = np.asarray(self.start, dtype=float)
        self.end = np.asarray(self.end, dtype=float)
        self.scored_length = float(np.linalg.norm(self.end - self.start))
        if self.run_up and self.profile == "cruise" and self.scored_length > 0:
            direction = (self.end - self.start) / self.scored_length
            extension = 0.5 * self.speed * self.ramp_time
            self.start = self.start - extension * direction
            self.end = self.end + extension * direction
        self.length = float(np.linalg.norm(self.end - self.start))
        if self.profile == "cruise":
            if not self.speed > 0:
                raise ValueError("line speed must be positive")
            if self.length == 0:
                raise ValueError("a cruising line needs a non-zero length")
            self.ramp_time = min(self.ramp_time, self.length / self.speed)
            self.duration = self.length / self.speed + self.ramp_time
        elif self.profile == "min_jerk":
            if not self.duration > 0:
                raise ValueError("a minimum-jerk segment needs a positive duration")
        else:
            raise ValueError(f"unknown profile {self.profile!r}; valid: cruise, min_jerk")

    def record_window(self):
        if self.run_up and self.profile == "cruise":
            return (self.ramp_time, self.duration - self.ramp_time)
        return (0.0, self.duration)

    def arc_length(self, tau):
        if self.length == 0:
            return np.zeros_like(np.asarray(tau, dtype=float))
        if self.profile == "cruise":
            return smooth_speed_profile(tau, self.length, self.speed, self.ramp_time)
        return minimum_jerk_profile(tau, self.length, self.duration)

    def positions(self, tau):
        if self.length == 0:
            return np.broadcast_to(self.start, (len(tau), 3)).copy()
        s = self.arc_length(tau) / self.length
        return self.start + s[:, None] * (self.end - self.start)

    def rotations(self, tau):
        return np.broadcast_to(self.rotation, (len(tau), 3, 3)).copy()


@dataclass
class CircleSegment(Segment):
    """Circle (or arc) of ``radius`` [m] about ``center`` in the plane of unit axes (a1, a2).

    Starts at ``center + radius * a1`` and turns ``turns`` times towards ``a2`` with the cruise
    speed profile of :func:`smooth_speed_profile`; constant orientation.
    """

    center: np.ndarray
    radius: float
    axis_1: np.ndarray
    axis_2: np.ndarray
    rotation: np.ndarray
    speed: float = 0.1
    ramp_time: float = 1.0
    turns: float = 1.0
    recorded: bool = False
    label: str = ""

    def __post_init__(self):
        if not (self.radius > 0 and self.speed > 0 and self.turns > 0):
            raise ValueError("circle radius, speed and turns must be positive")
        self.center = np.asarray(self.center, float)
        self.axis_1 = np.asarray(self.axis_1, float) / np.linalg.norm(self.axis_1)
        a2 = np.asarray(self.axis_2, float)
        a2 = a2 - a2.dot(self.axis_1) * self.axis_1
        self.axis_2 = a2 / np.linalg.norm(a2)
        self.length = 2 * math.pi * self.radius * self.turns
        self.ramp_time = min(self.ramp_time, self.length / self.speed)
        self.duration = self.length / self.speed + self.ramp_time

    def positions(self, tau):
        phi = smooth_speed_profile(tau, self.length, self.speed, self.ramp_time) / self.radius
        return (self.center + self.radius * (np.cos(phi)[:, None] * self.axis_1
                                             + np.sin(phi)[:, None] * self.axis_2))

    def rotations(self, tau):
        return np.broadcast_to(self.rotation, (len(tau), 3, 3)).copy()


@dataclass
class _TimedPoses(Segment):
    """Fields shared by the waypoint segments: ``times`` [s] local (first 0, strictly
    increasing, at least two), ``positions_`` (M, 3) [m], ``quaternions`` (M, 4) as
    (x, y, z, w); ``duration`` is the last time [s]."""

    times: np.ndarray
    positions_: np.ndarray
    quaternions: np.ndarray
    recorded: bool = False
    label: str = ""

    def __post_init__(self):
        self.times = np.asarray(self.times, float)
        self.positions_ = np.asarray(self.positions_, float)
        if len(self.times) < 2 or self.times[0] != 0 or np.any(np.diff(self.times) <= 0):
            raise ValueError("waypoint times must start at 0 and increase strictly (>= 2 waypoints)")
        self.duration = float(self.times[-1])


@dataclass
class WaypointSegment(_TimedPoses):
    """Timed poses, linearly interpolated in position and by slerp in orientation.

    ``times`` [s] are local (first 0, strictly increasing), ``positions`` (M, 3) [m],
    ``quaternions`` (M, 4) as (x, y, z, w).
    """

    def __post_init__(self):
        super().__post_init__()
        from scipy.spatial.transform import Rotation, Slerp  # 0.5 s to import: on first use

        self._slerp = Slerp(self.times, Rotation.from_quat(np.asarray(self.quaternions, float)))

    def positions(self, tau):
        tau = np.clip(tau, 0.0, self.duration)
        return np.stack([np.interp(tau, self.times, self.positions_[:, i]) for i in range(3)], axis=1)

    def rotations(self, tau):
        return self._slerp(np.clip(tau, 0.0, self.duration)).as_matrix()


def _resting_spline(times: np.ndarray, values: np.ndarray):
    """The quintic spline through ``values`` (M, d) at ``times`` (M,) with zero first and second
    derivatives at both ends (scipy's ``make_interp_spline``, k = 5): C^4 between the ends, and
    C^2 where it meets a hold. Two points: the minimum-jerk polynomial between them."""
    from scipy.interpolate import make_interp_spline

    rest = [(1, np.zeros(values.shape[1])), (2, np.zeros(values.shape[1]))]
    return make_interp_spline(times, values, k=5, bc_type=(rest, rest))


@dataclass
class SplineSegment(_TimedPoses):
    r"""Timed poses joined by a smooth curve that starts and ends at rest.

    Position: the quintic spline through the waypoints with zero velocity and acceleration at
    the first and last one (:func:`_resting_spline`): C^4 along the path and C^2 where it meets
    the holds before and after it, so neither the velocity nor the acceleration steps.
    Orientation: the rotation relative to the first pose as a rotation vector
    ``r_i = log(R_0^T R_i)``, unwrapped from one waypoint to the next (each ``r_i`` the
    representative closest to ``r_{i-1}``), interpolated by the same kind of spline,
    ``R(t) = R_0 exp(r(t))``: it passes through every waypoint's orientation and starts and
    ends with zero angular velocity and acceleration.

    ``times`` [s] local (first 0, strictly increasing), ``positions_`` (M, 3) [m],
    ``quaternions`` (M, 4) as (x, y, z, w).
    """

    def __post_init__(self):
        super().__post_init__()
        from scipy.spatial.transform import Rotation

        rotations = Rotation.from_quat(np.asarray(self.quaternions, float))
        self._R0 = rotations[0]
        vectors = (self._R0.inv() * rotations).as_rotvec()
        for i in range(1, len(vectors)):  # unwrap: the representative nearest the previous one
            v = vectors[i]
            angle = np.linalg.norm(v)
            previous = np.linalg.norm(vectors[i - 1])
            if angle > 1e-12:
                axis = v / angle
            elif previous > 1e-12:  # the identity: 2 pi k about any axis; take the previous one's
                axis = vectors[i - 1] / previous
            else:
                continue
            candidates = [v + k * 2 * math.pi * axis for k in (-2, -1, 0, 1, 2)]
            vectors[i] = min(candidates, key=lambda c: np.linalg.norm(c - vectors[i - 1]))
        self._position = _resting_spline(self.times, self.positions_)
        self._rotvec = _resting_spline(self.times, vectors)
        self.length = float(np.sum(np.linalg.norm(np.diff(self.positions(
            np.linspace(0.0, self.duration, 200 * len(self.times))), axis=0), axis=1)))

    def positions(self, tau):
        return self._position(np.clip(tau, 0.0, self.duration))

    def rotations(self, tau):
        r = self._rotvec(np.clip(np.asarray(tau, float), 0.0, self.duration))
        return (self._R0 * type(self._R0).from_rotvec(r)).as_matrix()


@dataclass
class GoalSegment(Segment):
    r"""A pose to reach and hold: the reference jumps to the goal at the start (``transition``
    ``jump``), or moves there rest to rest in ``ramp_time`` [s] (``ramp``), then holds it until
    ``duration`` (the task's time limit) [s].

    The ramp is minimum jerk in position, :math:`p(s) = p_0 + s (p_g - p_0)`, and turns about
    one fixed axis with the same timing, :math:`R(s) = R_0 \exp(s\,[\omega]_\times)` with
    :math:`\exp([\omega]_\times) = R_0^\top R_g`: the shortest turn
    (:math:`\omega = \log(R_0^\top R_g)`, :math:`|\omega| \le \pi`), or, given
    ``turn_axis`` (world frame), the turn that is positive about it (the long way round if the
    shortest one is negative).
    """

    start: np.ndarray
    start_rotation: np.ndarray
    goal: np.ndarray
    goal_rotation: np.ndarray
    duration: float
    transition: str = "jump"
    ramp_time: float = 0.0
    turn_axis: np.ndarray | None = None
    recorded: bool = False
    label: str = ""

    def __post_init__(self):
        self.start = np.asarray(self.start, float)
        self.goal = np.asarray(self.goal, float)
        if not self.duration > 0:
            raise ValueError("a goal needs a positive time limit")
        if self.transition not in ("jump", "ramp"):
            raise ValueError(f"unknown goal transition {self.transition!r}; valid: jump, ramp")
        if self.transition == "ramp" and not 0 < self.ramp_time <= self.duration:
            raise ValueError("a goal ramp needs 0 < ramp_time <= time_limit")
        R0 = np.asarray(self.start_rotation, float)
        from scipy.spatial.transform import Rotation

        omega = Rotation.from_matrix(R0.T @ np.asarray(self.goal_rotation, float)).as_rotvec()
        if self.turn_axis is not None:
            axis_local = R0.T @ (np.asarray(self.turn_axis, float)
                                 / np.linalg.norm(self.turn_axis))
            angle = float(np.linalg.norm(omega))
            if angle > 0 and omega @ axis_local < 0:  # the other way round: 2 pi - angle
                omega = -(2 * np.pi - angle) / angle * omega
            elif angle == 0:
                omega = np.zeros(3)
        self.turn = omega
        self.length = float(np.linalg.norm(self.goal - self.start))

    def _progress(self, tau):
        tau = np.asarray(tau, float)
        if self.transition == "jump":
            return np.ones_like(tau)
        return minimum_jerk_profile(tau, 1.0, self.ramp_time)

    def positions(self, tau):
        s = self._progress(tau)
        return self.start + s[:, None] * (self.goal - self.start)

    def rotations(self, tau):
        s = np.clip(self._progress(tau), 0.0, 1.0)
        if self.transition == "jump":
            return np.broadcast_to(np.asarray(self.goal_rotation, float), (len(s), 3, 3)).copy()
        from scipy.spatial.transform import Rotation

        turns = Rotation.from_rotvec(s[:, None] * self.turn[None, :]).as_matrix()
        return np.einsum("ij,njk->nik", np.asarray(self.start_rotation, float), turns)


# ------------------------------------------------------------------ compiled sampling
# Every line, hold, circle and goal of a trajectory as one row of a table, sampled by one kernel.
_CRUISE, _MIN_JERK, _HOLD, _CIRCLE, _GOAL = 0.0, 1.0, 2.0, 3.0, 4.0
_ROW = 24  # kind, duration, a (3), b (3), c (3), length, speed, ramp, radius, rotation (9)


def _segment_row(segment: Segment) -> np.ndarray | None:
    """The table row of a segment, or None if the kernel cannot sample it."""
    row = np.zeros(_ROW)
    if isinstance(segment, LineSegment):
        if segment.length == 0:
            row[0] = _HOLD
        else:
            row[0] = _CRUISE if segment.profile == "cruise" else _MIN_JERK
        row[2:5], row[5:8] = segment.start, segment.end
        row[11:14] = segment.length, segment.speed, segment.ramp_time
        rotation = segment.rotation
    elif isinstance(segment, CircleSegment):
        row[0] = _CIRCLE
        row[2:5], row[5:8], row[8:11] = segment.center, segment.axis_1, segment.axis_2
        row[11:15] = segment.length, segment.speed, segment.ramp_time, segment.radius
        rotation = segment.rotation
    elif isinstance(segment, GoalSegment):
        # a: start, b: goal, c: the turn (rotation vector, start frame), ramp time (0: a jump);
        # rotation: the start's (a ramp) or the goal's (a jump)
        row[0] = _GOAL
        row[2:5], row[5:8], row[8:11] = segment.start, segment.goal, segment.turn
        ramp = segment.ramp_time if segment.transition == "ramp" else 0.0
        row[13] = ramp
        rotation = segment.start_rotation if ramp > 0 else segment.goal_rotation
    else:
        return None
    row[1] = segment.duration
    row[15:24] = np.asarray(rotation, float).ravel()
    return row


@helper
def _cruise_arc(t, length, v, ramp):
    """Compiled :func:`smooth_speed_profile` at one time."""
    T = length / v + ramp
    t = min(max(t, 0.0), T)
    s_ramp = 0.5 * v * ramp
    if t < ramp:
        return v * (0.5 * t - ramp / (2 * math.pi) * math.sin(math.pi * t / ramp))
    if t <= T - ramp:
        return s_ramp + v * (t - ramp)
    tt = T - t
    if ramp == 0:
        return length
    return length - v * (0.5 * tt - ramp / (2 * math.pi) * math.sin(math.pi * tt / ramp))


@helper
def _turn_rotation_into(rotation, v0, v1, v2, R, k):
    """``R[k] = rotation @ Exp(v)`` for the rotation vector v [rad] (``rotation``: the table
    row's 9 entries, row-major): pinocchio's quaternion exponential, its matrix written into
    ``R[k]`` and multiplied there."""
    x, y, z, w = quat_exp3(v0, v1, v2)
    turn = R[k]
    quat_to_rot(x, y, z, w, turn)
    m00, m01, m02 = turn[0, 0], turn[0, 1], turn[0, 2]
    m10, m11, m12 = turn[1, 0], turn[1, 1], turn[1, 2]
    m20, m21, m22 = turn[2, 0], turn[2, 1], turn[2, 2]
    for a in range(3):
        r0, r1, r2 = rotation[3 * a], rotation[3 * a + 1], rotation[3 * a + 2]
        turn[a, 0] = r0 * m00 + r1 * m10 + r2 * m20
        turn[a, 1] = r0 * m01 + r1 * m11 + r2 * m21
        turn[a, 2] = r0 * m02 + r1 * m12 + r2 * m22


@kernel
def _sample_table(table, boundaries, times, positions, rotations):
    n_seg = table.shape[0]
    for k in range(times.shape[0]):
        t = times[k]
        i = 0  # the last segment that starts at or before t (searchsorted, side="right", - 1)
        while i + 1 < n_seg and boundaries[i + 1] <= t:
            i += 1
        row = table[i]
        tau = min(max(t - boundaries[i], 0.0), row[1])
        kind = row[0]
        if kind == _HOLD:
            for a in range(3):
                positions[k, a] = row[2 + a]
        elif kind == _GOAL:
            ramp = row[13]
            s = 1.0  # a jump: at the goal at once
            if ramp > 0:
                x = min(max(tau / ramp, 0.0), 1.0)
                s = x ** 3 * (10.0 - 15.0 * x + 6.0 * x * x)
            for a in range(3):
                positions[k, a] = row[2 + a] + s * (row[5 + a] - row[2 + a])
            if ramp > 0:
                s = min(max(s, 0.0), 1.0)
                _turn_rotation_into(row[15:24], s * row[8], s * row[9], s * row[10], rotations, k)
                continue
        elif kind == _CIRCLE:
            phi = _cruise_arc(tau, row[11], row[12], row[13]) / row[14]
            c, s = math.cos(phi), math.sin(phi)
            for a in range(3):
                positions[k, a] = row[2 + a] + row[14] * (c * row[5 + a] + s * row[8 + a])
        else:
            length = row[11]
            if kind == _CRUISE:
                arc = _cruise_arc(tau, length, row[12], row[13])
            else:
                x = min(max(tau / row[1], 0.0), 1.0)
                arc = length * x ** 3 * (10.0 - 15.0 * x + 6.0 * x * x)
            s = arc / length
            for a in range(3):
                positions[k, a] = row[2 + a] + s * (row[5 + a] - row[2 + a])
        for a in range(3):
            for b in range(3):
                rotations[k, a, b] = row[15 + 3 * a + b]


class Trajectory(Reference):
    """Segments played one after the other from ``t_start`` [s]; holds the ends outside.

    Attributes:
        segments: The pieces, in order.
        boundaries: Start times of each segment and the end time, (len(segments) + 1,) [s].
        recorded_interval: ``(t_a, t_b)`` [s] spanning the segments marked ``recorded``.
    """

    def __init__(self, segments: list[Segment], t_start: float = 0.0, name: str = ""):
        if not segments:
            raise ValueError("a trajectory needs at least one segment")
        self.segments = list(segments)
        self.name = name
        durations = np.array([s.duration for s in self.segments])
        self.boundaries = t_start + np.concatenate([[0.0], np.cumsum(durations)])
        rec = [i for i, s in enumerate(self.segments) if s.recorded]
        if rec:
            first, last = self.segments[rec[0]], self.segments[rec[-1]]
            self.recorded_interval = (float(self.boundaries[rec[0]] + first.record_window()[0]),
                                      float(self.boundaries[rec[-1]] + last.record_window()[1]))
        else:
            self.recorded_interval = (float(self.boundaries[0]), float(self.boundaries[-1]))
        rows = [_segment_row(s) for s in self.segments]
        self._table = None if any(r is None for r in rows) else np.array(rows)
        self._sample_table = choose(_sample_table, self._reference_table)

    def _reference_table(self, table, boundaries, times, positions, rotations) -> None:
        """The reference of :func:`_sample_table`: the segments' numpy sampling."""
        positions[:], rotations[:] = self.sample(times)

    @property
    def t_end(self) -> float:
        return float(self.boundaries[-1])

    def window(self, kind: str = "scored") -> tuple[float, float, str]:
        """The time interval [s] scored for ``kind`` and what it is, in words:

        - ``scored``: the recorded segments' scored part (a line's constant-speed part with a
          run-up, a whole circle or waypoint path, a goal's time limit);
        - ``path``: the recorded segments whole (a line with its run-up and speed ramps);
        - ``all``: the whole trajectory, approach included.
        """
        rec = [s for s in self.segments if s.recorded]
        if kind == "all" or not rec:
            return float(self.boundaries[0]), self.t_end, "the whole trajectory"
        if kind == "path":
            indices = [i for i, s in enumerate(self.segments) if s.recorded]
            first, last = indices[0], indices[-1]
            return (float(self.boundaries[first]), float(self.boundaries[last + 1]),
                    f"the whole {rec[0].label} with its ramps")
        if kind != "scored":
            raise ValueError(f"unknown window {kind!r}; valid: scored, path, all")
        segment = rec[0]
        if isinstance(segment, LineSegment) and segment.run_up:
            what = "the constant-speed part of the line"
        elif isinstance(segment, GoalSegment):
            what = "the goal's time limit"
        else:
            what = f"the whole {segment.label}"
        return (*self.recorded_interval, what)

    def recorded_length(self) -> float:
        """Path length [m] of the recorded segments (lines and circles)."""
        return float(sum(getattr(s, "scored_length", getattr(s, "length", 0.0))
                         for s in self.segments if s.recorded))

    def sample_into(self, times, positions, rotations) -> None:
        """:meth:`sample` into the arrays (``times``: a float array), by a compiled kernel when
        every segment is a line, hold, circle or goal (waypoints and splines: numpy) and the
        compiled implementation was chosen at construction."""
        if self._table is None:
            positions[:], rotations[:] = self.sample(times)
            return
        self._sample_table(self._table, self.boundaries, times, positions, rotations)

    def sample(self, times):
        times = np.atleast_1d(np.asarray(times, dtype=float))
        index = np.clip(np.searchsorted(self.boundaries, times, side="right") - 1, 0, len(self.segments) - 1)
        positions = np.empty((len(times), 3))
        rotations = np.empty((len(times), 3, 3))
        for i in np.unique(index):
            mask = index == i
            segment = self.segments[i]
            tau = np.clip(times[mask] - self.boundaries[i], 0.0, segment.duration)
            positions[mask] = segment.positions(tau)
            rotations[mask] = segment.rotations(tau)
        return positions, rotations
