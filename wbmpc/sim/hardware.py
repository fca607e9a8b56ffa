"""Hardware error sources: what makes a real robot track worse than the model the MPC plans with.

A :class:`HardwareProfile` names the error sources of one robot, each a physical model with its
own parameters (every one off unless the profile states it); :class:`HardwarePlant` puts them
between the closed loop and any plant (kinematic, PyBullet, MuJoCo), so the same sources act
the same way in every engine:

- ``servo``: the arm drives. A command leaves the policy, reaches the drive after
  ``latency_s`` plus the drive's ``dead_time_s`` (rounded to whole physics steps) and the joint
  rate follows it through a first-order velocity loop of bandwidth ``bandwidth_hz``:
  ``qdot' = 2 pi f (u_delayed - qdot)``, discretised exactly per physics step
  (``alpha = 1 - exp(-2 pi f dt)``). A velocity step reaches 63 % after ``1 / (2 pi f)``; a
  stroke at speed v lags its command by about ``v (latency + dead time + 1 / (2 pi f))``.
- ``encoders``: each arm encoder reads whole counts of ``2 pi / 2**bits`` rad.
- ``calibration``: the robot differs from its model by amounts sampled per seed (the MPC does
  not know them): each encoder's zero offset (``joint_offset_rad``, σ per joint: the
  encoder reads ``q + e``), each arm joint's origin (``link_length_m``, σ per axis: link
  lengths and joint positions), the arm's mounting on the base (``mount_position_m``,
  ``mount_rotation_rad``) and the tool centre point (``tool_position_m``,
  ``tool_rotation_rad``). The true tool pose comes from the perturbed model
  (:class:`TrueKinematics`).
- ``compliance``: joint stiffness ``k`` [N m/rad] between motor and link. The encoders sit on
  the motors; the links sit ``tau / k`` behind them, with ``tau`` the joint torque the drive
  applies (PyBullet's and MuJoCo's motor torque: gravity and the arm's own dynamics; in the
  kinematic plant the static gravity torque ``g(q)`` from pinocchio, with the base's pitch).
  Quasi-static: the springs' own resonance is not simulated.
- ``base``: the base's drive: a delay and bandwidth on ``(v, omega)`` as for the arm, wheel
  radius and track width errors (relative σ, sampled per seed: ``v (1 + e_r)``,
  ``omega (1 + e_r) / (1 + e_b)``) and a longitudinal slip (a fraction of the commanded
  speed lost). The physics plants' castor springs are always there.
- ``localisation``: the tracking camera the MPC's base pose comes from
  (:class:`~wbmpc.sim.estimator.StateEstimator`): noise, drift per distance travelled
  (planar, heading and vertical), a random walk, latency and frame rate.

Every source draws from its own seeded stream (``(seed, source)``; the camera's is its
estimator's own ``seed``), so a source's samples are the same whether it acts alone or with the
others: the budget's cases differ by the sources only.
"""

from __future__ import annotations

import math
from collections import deque
from pathlib import Path

import numpy as np
import pinocchio as pin
from pydantic import Field

from ..errors import WbmpcError
from ..model.robot import Robot
from ..strict_model import StrictModel, model_from_yaml
from .estimator import NoiseProfile, StateEstimator
from .plant import PlantSample

__all__ = ["SOURCES", "ServoModel", "EncoderModel", "CalibrationModel", "ComplianceModel",
           "BaseDriveModel", "LocalisationModel", "HardwareSections", "HardwareProfile",
           "CalibrationSample", "TrueKinematics", "HardwarePlant", "AnchoredReference",
           "load_hardware_profile"]

#: The error sources, in the order reports list them.
SOURCES = ("servo", "encoders", "calibration", "compliance", "base", "localisation")

class ServoModel(StrictModel):
    """The arm drives' velocity loop and the command path to them."""

    bandwidth_hz: float = Field(0.0, ge=0, le=10_000,
                                description="velocity-loop bandwidth [Hz] (first order); 0: ideal")
    dead_time_s: float = Field(0.0, ge=0, le=1.0, description="the drive's own dead time [s]")
    latency_s: float = Field(0.0, ge=0, le=1.0,
                             description="command latency from the policy to the drive [s]")


class EncoderModel(StrictModel):
    """The arm's joint encoders."""

    bits: int = Field(ge=4, le=40, description="resolution: 2**bits counts per revolution")


class CalibrationModel(StrictModel):
    """Standard deviations of the differences between the robot and its model (sampled per
    seed)."""

    joint_offset_rad: float = Field(0.0, ge=0, le=0.5, description="encoder zero offset σ [rad]")
    link_length_m: float = Field(0.0, ge=0, le=0.1,
                                 description="σ per axis of each arm joint's origin [m]")
    mount_position_m: float = Field(0.0, ge=0, le=0.1, description="arm mount position σ [m]")
    mount_rotation_rad: float = Field(0.0, ge=0, le=0.5, description="arm mount rotation σ [rad]")
    tool_position_m: float = Field(0.0, ge=0, le=0.1, description="tool centre point position σ [m]")
    tool_rotation_rad: float = Field(0.0, ge=0, le=0.5, description="tool axis rotation σ [rad]")


class ComplianceModel(StrictModel):
    """Joint stiffness between each arm motor (and its encoder) and its link."""

    stiffness_nm_per_rad: tuple[float, ...] = Field(
        min_length=1, description="one value per arm joint, or one for all [N m/rad]")

    def per_joint(self, n_arm: int) -> np.ndarray:
        """(n_arm,) stiffness [N m/rad]; raises ``WbmpcError`` for a wrong count or value."""
        values = self.stiffness_nm_per_rad
        if len(values) not in (1, n_arm):
            raise WbmpcError(f"{len(values)} values for {n_arm} arm joints (give one per joint, "
                             "or one for all)")
        if min(values) <= 0:
            raise WbmpcError(f"every stiffness must be positive, got {list(values)}")
        return np.full(n_arm, values[0]) if len(values) == 1 else np.array(values, dtype=float)


class BaseDriveModel(StrictModel):
    """The base's drive: its response to (v, omega) and what the wheels really do."""

    bandwidth_hz: float = Field(0.0, ge=0, le=10_000, description="drive bandwidth [Hz]; 0: ideal")
    dead_time_s: float = Field(0.0, ge=0, le=1.0, description="dead time incl. latency [s]")
    wheel_radius_error: float = Field(0.0, ge=0, le=0.2, description="relative σ of the wheel radius")
    track_width_error: float = Field(0.0, ge=0, le=0.2, description="relative σ of the track width")
    slip: float = Field(0.0, ge=0, lt=0.5,
                        description="longitudinal slip: the fraction of the commanded speed lost")


class LocalisationModel(StrictModel):
    """The tracking camera's base-pose estimate (see :mod:`wbmpc.sim.estimator`)."""

    position_noise_m: float = Field(0.0, ge=0, le=1.0, description="white noise σ per axis [m]")
    orientation_noise_deg: float = Field(0.0, ge=0, le=45.0, description="white noise σ per axis [deg]")
    drift_per_distance: float = Field(0.0, ge=0, le=1.0,
                                      description="σ of the scale error of the displacement [m/m]")
    heading_drift_deg_per_m: float = Field(0.0, ge=0, le=90.0,
                                           description="σ of the heading drift [deg per m travelled]")
    vertical_drift_per_distance: float = Field(0.0, ge=0, le=1.0,
                                               description="σ of the height drift [m per m travelled]")
    random_walk_m: float = Field(0.0, ge=0, le=1.0, description="planar random walk [m/sqrt(m)]")
    latency_s: float = Field(0.0, ge=0, le=1.0, description="estimate latency [s]")
    rate_hz: float = Field(0.0, ge=0, le=100_000, description="pose frame rate [Hz]; 0: every estimate")
    encoder_noise_rad: float = Field(0.0, ge=0, le=0.1, description="white noise σ per encoder [rad]")

    def noise_profile(self, name: str) -> NoiseProfile:
        return NoiseProfile(name=name, position_noise_m=self.position_noise_m,
                            orientation_noise_rad=math.radians(self.orientation_noise_deg),
                            drift_per_distance=self.drift_per_distance,
                            drift_yaw_rad=math.radians(self.heading_drift_deg_per_m),
                            drift_walk_m=self.random_walk_m, latency_s=self.latency_s,
                            joint_noise_rad=self.encoder_noise_rad,
                            vertical_drift_per_distance=self.vertical_drift_per_distance,
                            rate_hz=self.rate_hz)


class HardwareSections(StrictModel):
    """One section per error source (:data:`SOURCES`; a section left out is an ideal part):
    what a profile file and a config's ``hardware:`` section share."""

    servo: ServoModel | None = None
    encoders: EncoderModel | None = None
    calibration: CalibrationModel | None = None
    compliance: ComplianceModel | None = None
    base: BaseDriveModel | None = None
    localisation: LocalisationModel | None = None


class HardwareProfile(HardwareSections):
    """The error sources of one robot."""

    name: str = "custom"
    description: str = ""

    @property
    def sources(self) -> tuple[str, ...]:
        """The sources this profile models, in :data:`SOURCES` order."""
        return tuple(s for s in SOURCES if getattr(self, s) is not None)

    def only(self, sources) -> "HardwareProfile":
        """This profile with every source not in ``sources`` ideal."""
        return self.model_copy(update={s: None for s in SOURCES if s not in set(sources)})


def load_hardware_profile(path: Path) -> HardwareProfile:
    """A hardware profile file (YAML, the :class:`HardwareProfile` keys).

    Raises:
        WbmpcError: the file is missing, not YAML, or not a profile (``FILE: field: problem``).
    """
    try:
        return model_from_yaml(path, HardwareProfile, WbmpcError, "a hardware profile")
    except OSError as err:
        raise WbmpcError(f"{path}: cannot read the hardware profile: {err.strerror}") from err


def _stream(seed: int, source: str) -> np.random.Generator:
    """The seeded generator of one source (independent of the others)."""
    return np.random.default_rng([int(seed), 29, SOURCES.index(source)])


class CalibrationSample:
    """One robot's calibration errors, drawn from a :class:`CalibrationModel`.

    Attributes:
        joint_offsets: (n_arm,) encoder zero offsets [rad] (the encoder reads ``q + offset``).
        joint_origins: (n_arm, 3) errors of the arm joints' origins [m], each in its parent
            link's frame (the first joint's is the mount's).
        mount: (6,) the mount's position [m] and rotation vector [rad] errors, in the base frame.
        tool: (6,) the tool centre point's position [m] and rotation vector [rad] errors, in the
            tool frame.
    """

    def __init__(self, model: CalibrationModel, n_arm: int, rng: np.random.Generator):
        self.joint_offsets = rng.normal(0.0, model.joint_offset_rad, n_arm)
        self.joint_origins = rng.normal(0.0, model.link_length_m, (n_arm, 3))
        self.joint_origins[0] = 0.0  # the first joint's origin is the mount's
        self.mount = np.concatenate((rng.normal(0.0, model.mount_position_m, 3),
                                     rng.normal(0.0, model.mount_rotation_rad, 3)))
        self.tool = np.concatenate((rng.normal(0.0, model.tool_position_m, 3),
                                    rng.normal(0.0, model.tool_rotation_rad, 3)))


class TrueKinematics:
    """The robot as it is: the model with a :class:`CalibrationSample`'s geometry errors.

    ``end_effector_placement(q)`` is the true tool pose at the links' configuration ``q``
    (what an external measurement of the tool sees).
    """

    def __init__(self, robot: Robot, sample: CalibrationSample):
        self.robot = robot
        model = pin.Model(robot.model)
        for i, name in enumerate(robot.spec.arm_joints):
            jid = model.getJointId(name)
            if i == 0:
                error = pin.SE3(pin.exp3(sample.mount[3:]), sample.mount[:3])
            else:
                error = pin.SE3(np.eye(3), sample.joint_origins[i])
            model.jointPlacements[jid] = error * model.jointPlacements[jid]
        frame = model.frames[robot.ee_frame_id]
        frame.placement = frame.placement * pin.SE3(pin.exp3(sample.tool[3:]), sample.tool[:3])
        model.frames[robot.ee_frame_id] = frame
        self.model, self.data = model, model.createData()
        self.ee_frame_id = robot.ee_frame_id

    def end_effector_placement(self, q: np.ndarray) -> pin.SE3:
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self.ee_frame_id].copy()


class AnchoredReference:
    """A reference moved to start at another pose: the controller's path, as it was commanded
    relative to the robot's estimate of its initial tool pose, laid from the true initial tool
    pose (what the painted line is measured against).

    ``sample(t)`` is ``(p(t) + p1 - p0, R(t) R0^T R1)`` for the controller's reference
    ``(p, R)`` anchored at ``(p0, R0)`` and the true start ``(p1, R1)``.
    """

    def __init__(self, reference, believed_start: pin.SE3, true_start: pin.SE3):
        self.reference = reference
        self.offset = true_start.translation - believed_start.translation
        self.rotation = believed_start.rotation.T @ true_start.rotation

    def sample(self, times):
        p, R = self.reference.sample(times)
        return p + self.offset, R @ self.rotation

    def __getattr__(self, name):  # t_end, window, segments: the controller reference's
        return getattr(self.reference, name)


class _CommandPath:
    """A dead time of ``delay`` physics steps and a first-order lag of bandwidth ``f`` [Hz],
    per physics step of ``dt`` [s], on ``size`` inputs."""

    def __init__(self, size: int, delay_s: float, bandwidth_hz: float, dt: float):
        self.delay = int(round(delay_s / dt))
        self.alpha = 1.0 - math.exp(-2.0 * math.pi * bandwidth_hz * dt) if bandwidth_hz > 0 else 1.0
        self.size = size
        self.reset()

    def reset(self) -> None:
        self._queue = deque([np.zeros(self.size)] * (self.delay + 1), maxlen=self.delay + 1)
        self.output = np.zeros(self.size)

    def step(self, command: np.ndarray) -> np.ndarray:
        """The output during the next physics step, given the command held now."""
        self._queue.append(command)
        delayed = self._queue[0]
        self.output = self.output + self.alpha * (delayed - self.output)
        return self.output


class HardwarePlant:
    """Any plant with a :class:`HardwareProfile`'s error sources (the Plant protocol).

    ``inner`` must have been built with ``estimator`` (this plant's localisation: the one it
    feeds at every physics step). The true state (:meth:`true_state`, the samples) is the
    links' configuration (behind the joint springs); ``kinematics`` gives the true tool pose.

    Attributes:
        inner: The plant it wraps; ``profile``: the sources; ``kinematics``: a
            :class:`TrueKinematics` (``calibration``) or the robot.
        joint_offsets: (n_arm,) encoder zero offsets [rad] (0 without ``calibration``).
        encoder_step: An encoder count [rad] (0: continuous readings).
        base_scale: (v, omega) factors of the wheels' radius, track and slip errors.
    """

    def __init__(self, inner, robot: Robot, profile: HardwareProfile, seed: int):
        self.inner, self.robot, self.profile = inner, robot, profile
        self.name = inner.name
        self.step_us = inner.step_us
        dt = self.step_us * 1e-6
        n = robot.n_arm
        self._arm_path = self._base_path = None
        if profile.servo is not None:
            s = profile.servo
            self._arm_path = _CommandPath(n, s.latency_s + s.dead_time_s, s.bandwidth_hz, dt)
        self.base_scale = np.ones(2)
        if profile.base is not None:
            b = profile.base
            self._base_path = _CommandPath(2, b.dead_time_s, b.bandwidth_hz, dt)
            rng = _stream(seed, "base")
            e_r, e_b = rng.normal(0.0, b.wheel_radius_error), rng.normal(0.0, b.track_width_error)
            self.base_scale = np.array([(1 + e_r) * (1 - b.slip), (1 + e_r) * (1 - b.slip) / (1 + e_b)])
        self.joint_offsets = np.zeros(n)
        self.kinematics = robot
        if profile.calibration is not None:
            sample = CalibrationSample(profile.calibration, n, _stream(seed, "calibration"))
            self.joint_offsets = sample.joint_offsets
            self.kinematics = TrueKinematics(robot, sample)
        self.encoder_step = 2 * math.pi / 2 ** profile.encoders.bits if profile.encoders is not None else 0.0
        self.stiffness = profile.compliance.per_joint(n) if profile.compliance is not None else None
        model = robot.model
        self._arm_v = np.array([model.joints[model.getJointId(j)].idx_v for j in robot.spec.arm_joints])
        self._gravity_data = model.createData()
        self._command = np.zeros(robot.nu)
        self._stepped = self._arm_path is not None or self._base_path is not None
        self._state: np.ndarray | None = None
        self._state_time = -1
        self._last_measurement: np.ndarray | None = None

    # -------------------------------------------------------------- protocol
    @property
    def time_us(self) -> int:
        return self.inner.time_us

    @property
    def estimator(self) -> StateEstimator | None:
        return self.inner.estimator

    def reset(self, q: np.ndarray) -> np.ndarray:
        for path in (self._arm_path, self._base_path):
            if path is not None:
                path.reset()
        self._command = np.zeros(self.robot.nu)
        self.inner.reset(q)
        self._state = None
        return self.true_state().copy()

    def command(self, u: np.ndarray) -> None:
        self._command = np.array(u, dtype=float)
        if not self._stepped:
            self.inner.command(self._motor_command(self._command[:2], self._command[2:]))

    def _motor_command(self, base: np.ndarray, arm: np.ndarray) -> np.ndarray:
        return np.concatenate((base * self.base_scale, arm))

    def advance_to(self, t_us: int) -> None:
        if not self._stepped:
            self.inner.advance_to(t_us)
            return
        while self.inner.time_us < t_us:
            u = self._command
            base = self._base_path.step(u[:2]) if self._base_path is not None else u[:2]
            arm = self._arm_path.step(u[2:]) if self._arm_path is not None else u[2:]
            self.inner.command(self._motor_command(base, arm))
            self.inner.advance_to(self.inner.time_us + self.step_us)

    def true_state(self) -> np.ndarray:
        """The links' configuration now (the motors' less the joint springs' deflection)."""
        if self._state is None or self._state_time != self.inner.time_us:
            self._state = self._links(self.inner.true_state(), self._drive_torques())
            self._state_time = self.inner.time_us
        return self._state

    def measured_state(self) -> np.ndarray:
        """The inner plant's estimate (the camera, the motor-side encoders), with the encoders'
        zero offsets and counts."""
        x = np.array(self.inner.measured_state(), dtype=float)
        x[7:] += self.joint_offsets
        if self.encoder_step:
            x[7:] = np.round(x[7:] / self.encoder_step) * self.encoder_step
        self._last_measurement = x
        return x

    def sample(self, t: float) -> PlantSample:
        s = self.inner.sample(t)
        if s.time_s == self.inner.time_us * 1e-6:
            true = self.true_state()
        else:  # a kinematic plant's state between its steps: the static deflection there
            true = self._links(s.true_state, None)
        return PlantSample(s.time_s, true, self._last_measurement)

    def close(self) -> None:
        self.inner.close()

    def __getattr__(self, name):  # set_scene, link_pose, ...: the inner plant's
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)

    # -------------------------------------------------------------- compliance
    def _drive_torques(self) -> np.ndarray | None:
        """The arm motors' torques [N m] now, from the engine where it has them."""
        if self.stiffness is None:
            return None
        reader = getattr(self.inner, "arm_torques", None)
        return reader() if reader is not None else None

    def gravity_torques(self, q: np.ndarray) -> np.ndarray:
        """``g(q)`` of the arm joints [N m]: the torques that hold the arm still at q (base
        orientation included)."""
        g = pin.computeGeneralizedGravity(self.robot.model, self._gravity_data, q)
        return g[self._arm_v]

    def _links(self, q_motors: np.ndarray, torques: np.ndarray | None) -> np.ndarray:
        if self.stiffness is None:
            return q_motors
        if torques is None:
            torques = self.gravity_torques(q_motors)
        q = np.array(q_motors, dtype=float)
        q[7:] -= torques / self.stiffness
        return q
