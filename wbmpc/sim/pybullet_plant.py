"""PyBullet plant: the robot as a physical multibody, driven like the real one.

- The same URDF as the MPC's model, with a floating base on a ground plane.
- The base is driven through its two wheels: a command (v [m/s], omega [rad/s]) becomes wheel
  speed targets ``(v -+ omega * track / 2) / radius`` (left, right) held by velocity motors
  with the URDF's effort limits; friction at the wheel contacts does the rest.
- The castors are passive: frictionless spheres on vertical prismatic joints with a
  spring-damper (stiffness, damping) applied every physics step, so the base pitches as the
  arm moves the centre of mass (the reason the MPC estimates the full base pose).
- Arm joints are velocity-controlled with the URDF's effort limits times ``arm_effort_scale``
  (the URDF's efforts are rated torques; servo drives deliver peaks of 2-3x rated).

- :meth:`PyBulletPlant.reset` stands the robot on its wheels at the requested planar pose and
  lets the suspension settle for ``settle_time`` before time 0; the MPC is told the state through
  a :class:`~wbmpc.sim.estimator.StateEstimator` fed every physics step.

PyBullet reports a link's pose at its centre of mass; :meth:`PyBulletPlant.true_state` converts
the base to its URDF frame, the frame of the MPC's free-flyer. DIRECT mode (no window) is
deterministic run to run. The GUI is refused without a display: PyBullet's GUI mode ends the
process when it cannot open a window.
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import os
import sys

import numpy as np
import pinocchio as pin


@contextlib.contextmanager
def _native_output_silenced(fd: int):
    """The process's file descriptor ``fd`` (1: stdout, 2: stderr) on /dev/null for a while:
    PyBullet's C code prints its build time to stderr when its module loads and "No inertial
    data for link ..." to stdout for every link without one while it loads a URDF, between the
    tool's own lines. Python's streams are flushed first, C's stdio buffers before the
    descriptor is restored (else they would print at exit). ``wbmpc --verbose`` (the
    environment variable ``WBMPC_VERBOSE``) keeps them."""
    if os.environ.get("WBMPC_VERBOSE"):  # wbmpc --verbose: the engine's lines are wanted
        yield
        return
    sys.stdout.flush()
    sys.stderr.flush()
    try:
        saved = os.dup(fd)
    except OSError:  # no file descriptor 1 (an embedding host): nothing to silence
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, fd)
        yield
    finally:
        _libc_fflush()
        os.dup2(saved, fd)
        os.close(saved)
        os.close(devnull)


def _libc_fflush() -> None:
    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):  # no C library to flush
        pass


with _native_output_silenced(2):  # its build time
    import pybullet  # noqa: E402

from ..errors import WbmpcError
from ..model.robot import Robot
from ..model.obstacles import Scene, voxel_centres
from .estimator import StateEstimator
from .physical_robot import SteppedPhysicsPlant, castor_joints

__all__ = ["PyBulletPlant", "gui_available"]


def gui_available() -> bool:
    """Whether a display is there for PyBullet's GUI (X11 or Wayland)."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


#: Triangles per static mesh body of a point cloud (at most 3 vertices each: within PyBullet's
#: per-shape vertex limit).
_MESH_TRIANGLES = 40_000

class PyBulletPlant(SteppedPhysicsPlant):
    """The robot in PyBullet at a fixed physics rate.

    Attributes:
        physics_dt: Physics step [s]; ``step_us`` the same in µs.
        time_us: Simulated time [µs] since :meth:`reset` (settling happens before 0).
        client: PyBullet client id (one per plant; closed by :meth:`close`).
        body: The robot's body id.
        estimator: What the MPC is told (default: exact measurements).
        settle_time: Suspension settling before time 0 [s].
    """

    name = "pybullet"

    def __init__(self, robot: Robot, physics_hz: float = 1000.0, gui: bool = False,
                 suspension_stiffness: float = 50000.0, suspension_damping: float = 4000.0,
                 wheel_friction: float = 1.0, arm_effort_scale: float = 1.0,
                 base_acceleration_limit: float | None = None,
                 estimator: StateEstimator | None = None, settle_time: float = 1.0):
        if gui and not gui_available():
            raise WbmpcError("--gui needs a display (DISPLAY is not set); PyBullet's GUI would "
                             "end the process. Run without --gui (DIRECT mode).")
        self._init_stepping(robot, physics_hz, estimator, settle_time, "PyBullet")
        self.client = pybullet.connect(pybullet.GUI if gui else pybullet.DIRECT)
        c = self.client
        pybullet.resetSimulation(physicsClientId=c)
        pybullet.setGravity(0, 0, -9.81, physicsClientId=c)
        pybullet.setTimeStep(self.physics_dt, physicsClientId=c)
        pybullet.setPhysicsEngineParameter(numSolverIterations=20, physicsClientId=c)
        plane = pybullet.createCollisionShape(pybullet.GEOM_PLANE, physicsClientId=c)
        self.ground = pybullet.createMultiBody(0, plane, physicsClientId=c)
        pybullet.changeDynamics(self.ground, -1, lateralFriction=1.0, physicsClientId=c)
        urdf = str(robot.description_urdf)
        if not os.path.isfile(urdf):
            raise WbmpcError(f"URDF not found: {urdf}")
        try:
            with _native_output_silenced(1):
                self.body = pybullet.loadURDF(
                    urdf, [0, 0, 0.0],
                    flags=pybullet.URDF_USE_INERTIA_FROM_FILE | pybullet.URDF_USE_IMPLICIT_CYLINDER,
                    physicsClientId=c)
        except pybullet.error as err:
            raise WbmpcError(f"PyBullet cannot load {urdf}: {err}") from err
        self.joint_index = {}
        self.link_index = {pybullet.getBodyInfo(self.body, physicsClientId=c)[0].decode(): -1}
        for j in range(pybullet.getNumJoints(self.body, physicsClientId=c)):
            info = pybullet.getJointInfo(self.body, j, physicsClientId=c)
            self.joint_index[info[1].decode()] = j
            self.link_index[info[12].decode()] = j
        spec = robot.spec
        self.arm = [self.joint_index[n] for n in spec.arm_joints]
        self.arm_effort = arm_effort_scale * np.array(
            [pybullet.getJointInfo(self.body, j, physicsClientId=c)[10] for j in self.arm])
        self.wheels = [self.joint_index[n] for n in spec.base.wheel_joints]
        self.wheel_effort = np.array([pybullet.getJointInfo(self.body, j, physicsClientId=c)[10] for j in self.wheels])
        if np.any(self.wheel_effort <= 0):
            raise WbmpcError(f"{robot.description_urdf}: the wheel joints {list(spec.base.wheel_joints)} "
                             "need a positive <limit effort=...> (the drive torque, N m); "
                             f"got {self.wheel_effort.tolist()}")
        self.castors = [self.joint_index[n] for n in castor_joints(robot)]
        # joints neither arm, wheel nor castor (e.g. a gripper's fingers): held where the MPC's
        # model locks them (0)
        self.held = [j for j in self.joint_index.values()
                     if j not in self.arm + self.wheels + self.castors
                     and pybullet.getJointInfo(self.body, j, physicsClientId=c)[2] != pybullet.JOINT_FIXED]
        self.stiffness, self.damping = suspension_stiffness, suspension_damping
        for j in self.castors:
            check_castor_damping(robot, pybullet.getJointInfo(self.body, j, physicsClientId=c)[1].decode(),
                                 pybullet.getDynamicsInfo(self.body, j, physicsClientId=c)[0],
                                 suspension_damping, self.physics_dt)
        self.radius, self.track = spec.base.wheel_radius, spec.base.track_width
        inertial = pybullet.getDynamicsInfo(self.body, -1, physicsClientId=c)
        self._com_in_base = (inertial[3], inertial[4])  # base COM frame in the URDF base frame
        self._base_in_com = pybullet.invertTransform(*self._com_in_base)
        self._state: np.ndarray | None = None  # the true state at the current step, read once
        # the arm's and the castors' joints, read in one call with the true state; the castors'
        # (position, velocity) are what the next step's springs act on
        self._read_joints, self._n_arm = self.arm + self.castors, len(self.arm)
        self._castor_states: tuple = ()
        for j in self.wheels:
            pybullet.changeDynamics(self.body, j, lateralFriction=wheel_friction, rollingFriction=0.0,
                                    spinningFriction=0.0, physicsClientId=c)
        for j in self.castors:  # passive: no motor, frictionless contact
            pybullet.setJointMotorControl2(self.body, j, pybullet.VELOCITY_CONTROL, force=0.0,
                                           physicsClientId=c)
            pybullet.changeDynamics(self.body, j, lateralFriction=0.0, rollingFriction=0.0,
                                    spinningFriction=0.0, jointDamping=0.0, physicsClientId=c)
        for j in range(-1, pybullet.getNumJoints(self.body, physicsClientId=c)):
            pybullet.changeDynamics(self.body, j, linearDamping=0.0, angularDamping=0.0,
                                    physicsClientId=c)
        for j in self.held:
            effort = pybullet.getJointInfo(self.body, j, physicsClientId=c)[10]
            pybullet.setJointMotorControl2(self.body, j, pybullet.POSITION_CONTROL, targetPosition=0.0,
                                           force=effort if effort > 0 else 100.0, physicsClientId=c)
        # the drive controller ramps wheel speeds at most at this rate [rad/s^2]
        self._wheel_rate = (None if base_acceleration_limit is None
                            else base_acceleration_limit / self.radius * self.physics_dt)
        self._wheel_goal = np.zeros(2)
        self._wheel_target = np.zeros(2)
        self._arm_forces, self._wheel_forces = self.arm_effort.tolist(), self.wheel_effort.tolist()
        #: the scene's obstacles by name: PyBullet body ids (a point cloud: a list of them)
        self.obstacles: dict[str, int | list[int]] = {}

    # ------------------------------------------------------------------ state
    def place(self, q: np.ndarray) -> None:
        """Put the robot at configuration q ([base xyz, quat xyzw, arm]) at rest, as given."""
        c = self.client
        pos, orn = pybullet.multiplyTransforms(q[:3], q[3:7], *self._com_in_base, physicsClientId=c)
        pybullet.resetBasePositionAndOrientation(self.body, pos, orn, physicsClientId=c)
        pybullet.resetBaseVelocity(self.body, [0, 0, 0], [0, 0, 0], physicsClientId=c)
        for j, value in zip(self.arm, q[7:]):
            pybullet.resetJointState(self.body, j, float(value), 0.0, physicsClientId=c)
        for j in self.wheels + self.castors + self.held:
            pybullet.resetJointState(self.body, j, 0.0, 0.0, physicsClientId=c)
        self._state = None

    def true_state(self) -> np.ndarray:
        """True configuration ``[base xyz (URDF frame), quat xyzw, arm q]``, read from PyBullet
        once per physics step (the array is the plant's: do not modify it)."""
        if self._state is None:
            c = self.client
            com_pos, com_orn = pybullet.getBasePositionAndOrientation(self.body, physicsClientId=c)
            pos, orn = pybullet.multiplyTransforms(com_pos, com_orn, *self._base_in_com,
                                                   physicsClientId=c)
            norm = math.sqrt(orn[0] * orn[0] + orn[1] * orn[1] + orn[2] * orn[2] + orn[3] * orn[3])
            joints = pybullet.getJointStates(self.body, self._read_joints, physicsClientId=c)
            n_arm = self._n_arm
            self._castor_states = joints[n_arm:]
            self._arm_joint_states = joints[:n_arm]
            self._state = np.array([*pos, orn[0] / norm, orn[1] / norm, orn[2] / norm,
                                    orn[3] / norm, *[s[0] for s in joints[:n_arm]]])
        return self._state

    def arm_torques(self) -> np.ndarray:
        """The arm motors' torques [N m] of the last physics step (spec order): PyBullet's
        applied motor torque of each velocity motor."""
        self.true_state()
        return np.array([s[3] for s in self._arm_joint_states])

    def set_scene(self, scene: Scene) -> None:
        """Add the scene's obstacles as static bodies (from now on): contact is PyBullet's."""
        c = self.client
        for obstacle in scene.obstacles:
            s = obstacle.size
            x, y, z, w = pin.Quaternion(obstacle.placement.rotation).coeffs()
            if obstacle.kind == "field":  # a point cloud: the occupied voxels' surface, static
                voxel_centres(obstacle)  # the engines' voxel limit (the message names a voxel)
                vertices, triangles = obstacle.field.surface_mesh()
                bodies = []
                for chunk in range(0, len(triangles), _MESH_TRIANGLES):
                    # a concave triangle mesh (BVH); PyBullet takes some 130 000 vertices per shape
                    part = triangles[chunk:chunk + _MESH_TRIANGLES]
                    used, local = np.unique(part, return_inverse=True)
                    shape = pybullet.createCollisionShape(
                        pybullet.GEOM_MESH, vertices=vertices[used].tolist(),
                        indices=local.astype(int).ravel().tolist(),
                        flags=pybullet.GEOM_FORCE_CONCAVE_TRIMESH, physicsClientId=c)
                    bodies.append(pybullet.createMultiBody(
                        0, shape, basePosition=list(obstacle.placement.translation),
                        baseOrientation=[x, y, z, w], physicsClientId=c))
                self.obstacles[obstacle.name] = bodies
                continue
            if obstacle.kind == "box":
                shape = pybullet.createCollisionShape(pybullet.GEOM_BOX, halfExtents=[v / 2 for v in s],
                                                      physicsClientId=c)
            elif obstacle.kind == "sphere":
                shape = pybullet.createCollisionShape(pybullet.GEOM_SPHERE, radius=s[0], physicsClientId=c)
            elif obstacle.kind == "cylinder":
                shape = pybullet.createCollisionShape(pybullet.GEOM_CYLINDER, radius=s[0], height=s[1],
                                                      physicsClientId=c)
            elif obstacle.kind == "capsule":
                shape = pybullet.createCollisionShape(pybullet.GEOM_CAPSULE, radius=s[0], height=s[1],
                                                      physicsClientId=c)
            elif obstacle.kind in ("mesh", "convex"):  # the hull's points (any format coal reads; PyBullet's
                # own STL reader takes binary files only and crashes on ASCII ones)
                points = np.array(obstacle.shape().points(), dtype=float)
                shape = pybullet.createCollisionShape(pybullet.GEOM_MESH, vertices=points.tolist(),
                                                      physicsClientId=c)
            else:  # plane: the half-space below the local x-y plane
                shape = pybullet.createCollisionShape(pybullet.GEOM_PLANE, planeNormal=[0, 0, 1],
                                                      physicsClientId=c)
            body = pybullet.createMultiBody(0, shape, basePosition=list(obstacle.placement.translation),
                                            baseOrientation=[x, y, z, w], physicsClientId=c)
            self.obstacles[obstacle.name] = body
        self._state = None

    def link_pose(self, link: str) -> tuple[np.ndarray, np.ndarray]:
        """World position and quaternion (x, y, z, w) of a link's URDF frame."""
        c = self.client
        index = self.link_index[link]
        if index == -1:
            q = self.true_state()
            return q[:3], q[3:7]
        s = pybullet.getLinkState(self.body, index, computeForwardKinematics=True, physicsClientId=c)
        return np.array(s[4]), np.array(s[5])

    # ------------------------------------------------------------------ actuation
    def command(self, u: np.ndarray) -> None:
        """Hold the input u = (v [m/s], omega [rad/s], arm rates [rad/s]) until the next command."""
        c = self.client
        v, omega = float(u[0]), float(u[1])
        half = 0.5 * self.track * omega
        self._wheel_goal[:] = [(v - half) / self.radius, (v + half) / self.radius]
        if self._wheel_rate is None:
            self._set_wheels(self._wheel_goal)
        pybullet.setJointMotorControlArray(self.body, self.arm, pybullet.VELOCITY_CONTROL,
                                           targetVelocities=np.asarray(u[2:], dtype=float).tolist(),
                                           forces=self._arm_forces, physicsClientId=c)

    def _set_wheels(self, targets) -> None:
        self._wheel_target[:] = targets
        pybullet.setJointMotorControlArray(self.body, self.wheels, pybullet.VELOCITY_CONTROL,
                                           targetVelocities=self._wheel_target.tolist(),
                                           forces=self._wheel_forces, physicsClientId=self.client)

    def step(self) -> None:
        """One physics step, with the wheel-speed ramps and the castor springs applied."""
        c = self.client
        if self._wheel_rate is not None and np.any(self._wheel_target != self._wheel_goal):
            delta = np.clip(self._wheel_goal - self._wheel_target, -self._wheel_rate, self._wheel_rate)
            self._set_wheels(self._wheel_target + delta)
        if self._state is None:
            self.true_state()  # the castors' states come with it
        forces = [-self.stiffness * s[0] - self.damping * s[1] for s in self._castor_states]
        pybullet.setJointMotorControlArray(self.body, self.castors, pybullet.TORQUE_CONTROL,
                                           forces=forces, physicsClientId=c)
        pybullet.stepSimulation(physicsClientId=c)
        self._state = None

    def close(self) -> None:
        if self.client is not None and pybullet.isConnected(self.client):
            pybullet.disconnect(self.client)
        self.client = None

    def __del__(self):  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass


def check_castor_damping(robot: Robot, joint: str, mass: float, damping: float, dt: float) -> None:
    """Refuse a castor spring-damper the explicit step makes unstable.

    The damper force ``-d * zdot`` is applied once per physics step, which damps the castor's
    own velocity by the factor ``1 - d dt / m`` per step: beyond ``d dt / m = 2`` it grows
    instead (a castor of 1.5 kg at d = 4000 N s/m, 1 kHz: 2.7, the robot jumps off the ground).

    Raises:
        WbmpcError: ``d dt / m >= 1.9``, naming the castor, its mass and what would work.
    """
    ratio = damping * dt / max(mass, 1e-12)
    if ratio >= 1.9:
        raise WbmpcError(
            f"robot {robot.spec.name!r}: castor {joint!r} ({mass:g} kg) is unstable at "
            f"simulation.suspension_damping = {damping:g} N s/m and {1 / dt:g} Hz "
            f"(damping * dt / mass = {ratio:.2f} >= 1.9): lower the damping below "
            f"{1.9 * mass / dt:g}, raise simulation.physics_hz, or give the castor more mass")
