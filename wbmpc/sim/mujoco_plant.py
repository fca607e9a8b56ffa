"""MuJoCo plant: the robot as a physical multibody in a second physics engine.

The same robot as the PyBullet plant, from the same URDF
(:attr:`~wbmpc.model.robot.Robot.description_urdf`, read by MuJoCo's URDF importer), completed
with MuJoCo's model-editing API (``mujoco.MjSpec``) where the importer stops:

- a free joint on the root link (the importer fixes the root to the world) and a ground plane;
- the base driven through its two wheels: a command (v [m/s], omega [rad/s]) becomes wheel
  speed targets ``(v -+ omega * track / 2) / radius`` held by velocity servos clipped at the
  URDF's effort limits; friction at the wheel contacts (cylinder on plane, friction 1) does the
  rest;
- castors: spheres on vertical prismatic joints with MuJoCo's own joint spring and damper
  (``suspension_stiffness``, ``suspension_damping``; integrated implicitly), in frictionless
  contact (``condim`` 1);
- arm joints: velocity servos clipped at the URDF's efforts times ``arm_effort_scale``; any
  other movable joint (a gripper's fingers) locked at 0 by an equality constraint;
- the robot's geoms collide with the ground only (like PyBullet, which does not collide a body
  with itself unless asked), the implicit-fast integrator at ``physics_hz``.

The velocity servos are the drives' cascade, computed every physics step from the state at its
start: the commanded rate ``qdot*`` is integrated into a position target ``q*`` and
``tau = clip(kp (q* - q) + kd (qdot* - qdot), -effort, effort)`` with ``kp = w^2 I_j``,
``kd = 2 w I_j`` (critically damped at ``w = servo_bandwidth`` = 300 rad/s about the effective
joint inertia ``I_j = 1 / (M^-1)_jj`` at the reset configuration) and anti-windup (a saturated servo's target is
moved back to what the limited torque holds). The integral of the command is what a velocity
interface of an industrial arm (e.g. UR's ``speedj``) tracks; PyBullet's velocity motors hold
the rate exactly up to the effort limit, a stiffer drive than this one. (MuJoCo's own
``velocity`` actuators are not used: with a force range and a gain high enough to hold the rate
under gravity, its implicit integrators give wrong accelerations once the force saturates.)

MuJoCo's body frames are the URDF's link frames, so the base pose needs no centre-of-mass
conversion. Simulation is deterministic for a given model and input sequence.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np

from ..errors import WbmpcError
import pinocchio as pin

from ..model.robot import Robot
from ..model.obstacles import Scene, voxel_centres
from ..model.urdf_assembly import assemble_urdf
from .estimator import StateEstimator
from .physical_robot import SteppedPhysicsPlant, castor_joints, joint_efforts

__all__ = ["MuJoCoPlant", "build_mujoco_model", "MUJOCO_MISSING"]

#: What to tell a user without MuJoCo.
MUJOCO_MISSING = ("the MuJoCo plant needs the mujoco package: pip install 'wbmpc[mujoco]' "
                  "(or pip install mujoco)")

_ROBOT_CONTYPE, _GROUND_CONTYPE = 2, 1  # robot geoms touch the ground, not each other


def _import_mujoco():
    try:
        import mujoco
    except ImportError as err:
        raise WbmpcError(MUJOCO_MISSING) from err
    return mujoco


def _set_coefficient(joint, name: str, value: float) -> None:
    """Set a joint's linear stiffness or damping: a scalar up to MuJoCo 3, the first of the
    polynomial coefficients (linear, then higher orders, kept at 0) from MuJoCo 4."""
    current = getattr(joint, name)
    if np.ndim(current):
        coefficients = np.zeros(np.shape(current))
        coefficients[0] = value
        setattr(joint, name, coefficients)
    else:
        setattr(joint, name, float(value))


def build_mujoco_model(robot: Robot, physics_hz: float = 1000.0, **options):
    """The compiled MuJoCo model (``mujoco.MjModel``) of :func:`build_mujoco_spec`."""
    spec = build_mujoco_spec(robot, physics_hz, **options)
    try:
        return spec.compile()
    except Exception as err:
        raise WbmpcError(f"MuJoCo cannot compile the model of {robot.spec.name!r}: {err}") from err


def build_mujoco_spec(robot: Robot, physics_hz: float = 1000.0,
                       suspension_stiffness: float = 50000.0, suspension_damping: float = 4000.0,
                       wheel_friction: float = 1.0, arm_effort_scale: float = 1.0):
    """The MuJoCo model description (``mujoco.MjSpec``) of the robot on a ground plane, with
    its servos.

    Actuators, in order: torque motors on the two wheels and the arm joints (spec order, control
    range the effort limits), then position servos on the held joints.

    Raises:
        WbmpcError: MuJoCo is missing, cannot load the URDF, or a driven joint has no effort.
    """
    mujoco = _import_mujoco()
    spec_robot = robot.spec
    compiler = ET.Element("mujoco")
    ET.SubElement(compiler, "compiler", strippath="false", discardvisual="true",
                  fusestatic="false", balanceinertia="true", autolimits="true", angle="radian")
    urdf = assemble_urdf(spec_robot, robot.spec_path, extra=compiler)
    try:
        spec = mujoco.MjSpec.from_file(str(urdf))
    except Exception as err:  # mujoco raises ValueError with the importer's message
        raise WbmpcError(f"MuJoCo cannot load {urdf} (robot {spec_robot.name!r}): {err}") from err
    spec.option.timestep = 1.0 / physics_hz
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.gravity = [0.0, 0.0, -9.81]
    base = spec.worldbody.first_body()
    if base is None or base.name != spec_robot.base_frame:
        raise WbmpcError(f"{urdf}: MuJoCo's root body is {getattr(base, 'name', None)!r}, "
                         f"not the base frame {spec_robot.base_frame!r}")
    base.add_freejoint(name="wbmpc_base")
    castors = set(castor_joints(robot))
    wheels = list(spec_robot.base.wheel_joints)
    castor_bodies = set()
    for joint in spec.joints:
        if joint.name in castors:
            _set_coefficient(joint, "stiffness", suspension_stiffness)
            joint.springref = 0.0
            _set_coefficient(joint, "damping", suspension_damping)
            castor_bodies.add(joint.parent.name)
        elif joint.type != mujoco.mjtJoint.mjJNT_FREE:
            _set_coefficient(joint, "damping", 0.0)
            joint.frictionloss = 0.0
        # the importer clamps a joint's actuator force at the URDF's effort; the servos below
        # carry the effort limits (times arm_effort_scale for the arm) themselves
        joint.actfrclimited = mujoco.mjtLimited.mjLIMITED_FALSE
    for geom in spec.geoms:
        geom.contype, geom.conaffinity = _ROBOT_CONTYPE, _GROUND_CONTYPE
        if geom.parent.name in castor_bodies:
            geom.condim, geom.priority = 1, 1  # frictionless ball contact
        else:
            geom.friction = [wheel_friction, 0.005, 0.0001]
    spec.worldbody.add_geom(name="ground", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0.0, 0.0, 1.0],
                            contype=_GROUND_CONTYPE, conaffinity=_ROBOT_CONTYPE,
                            friction=[1.0, 0.005, 0.0001])
    efforts = joint_efforts(robot)
    driven = [(name, efforts.get(name, 0.0)) for name in wheels]
    driven += [(name, arm_effort_scale * efforts.get(name, 0.0)) for name in spec_robot.arm_joints]
    missing = [name for name, effort in driven if not effort > 0]
    if missing:
        raise WbmpcError(f"{urdf}: joints {missing} need a positive <limit effort=...> to be "
                         "driven (the servo's torque limit)")
    for name, effort in driven:  # torque [N m] set by MuJoCoPlant's servo law every step
        actuator = spec.add_actuator(name=f"servo/{name}", target=name,
                                     trntype=mujoco.mjtTrn.mjTRN_JOINT)
        actuator.gaintype, actuator.biastype = mujoco.mjtGain.mjGAIN_FIXED, mujoco.mjtBias.mjBIAS_NONE
        actuator.gainprm[0] = 1.0  # a motor: force = ctrl
        actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        actuator.ctrlrange = [-effort, effort]
    held = [j.name for j in spec.joints if j.type != mujoco.mjtJoint.mjJNT_FREE
            and j.name not in castors and j.name not in wheels and j.name not in spec_robot.arm_joints]
    for name in held:  # locked at 0 by an equality constraint q = data[0] = 0
        lock = spec.add_equality(type=mujoco.mjtEq.mjEQ_JOINT, name1=name,
                                 objtype=mujoco.mjtObj.mjOBJ_JOINT)
        lock.data = np.zeros(len(lock.data))
    try:
        spec.compile()  # what the engine cannot read is found here, with the file named
    except Exception as err:
        raise WbmpcError(f"MuJoCo cannot compile the model of {spec_robot.name!r} "
                         f"({urdf}): {err}") from err
    return spec


def _effective_inertia(mujoco, model, data) -> np.ndarray:
    """Per degree of freedom, the inertia a torque on it alone meets with every other degree of
    freedom free: ``1 / (M(q)^-1)_jj`` [kg m^2 or kg] (after mj_forward). It is at most
    ``M_jj``; on a floating base, where the base gives way, it can be several times smaller, and
    servo gains sized on ``M_jj`` would make the explicit servo step unstable."""
    full = np.zeros((model.nv, model.nv))
    if hasattr(data, "qM"):  # MuJoCo 3: mj_fullM(m, dst, qM)
        mujoco.mj_fullM(model, full, data.qM)
    else:  # MuJoCo 4: mj_fullM(m, d, dst)
        mujoco.mj_fullM(model, data, full)
    return 1.0 / np.diag(np.linalg.inv(full))


class MuJoCoPlant(SteppedPhysicsPlant):
    """The robot in MuJoCo at a fixed physics rate (the Plant protocol).

    Attributes:
        model, data: MuJoCo's model and data.
        physics_dt: Physics step [s]; ``step_us`` the same in µs.
        time_us: Simulated time [µs] since :meth:`reset` (settling happens before 0).
        estimator: What the MPC is told (default: exact measurements).
        settle_time: Suspension settling before time 0 [s].
    """

    name = "mujoco"

    def __init__(self, robot: Robot, physics_hz: float = 1000.0,
                 suspension_stiffness: float = 50000.0, suspension_damping: float = 4000.0,
                 wheel_friction: float = 1.0, arm_effort_scale: float = 1.0,
                 estimator: StateEstimator | None = None, settle_time: float = 1.0,
                 servo_bandwidth: float = 300.0):
        mujoco = _import_mujoco()
        self._init_stepping(robot, physics_hz, estimator, settle_time, "MuJoCo")
        self._mj = mujoco
        self._spec = build_mujoco_spec(robot, physics_hz, suspension_stiffness, suspension_damping,
                                       wheel_friction, arm_effort_scale)
        self.model = self._spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        base_joint = m.joint("wbmpc_base")
        self._base_qpos = int(m.jnt_qposadr[base_joint.id])
        self._base_dof = int(m.jnt_dofadr[base_joint.id])
        spec = robot.spec
        self._arm_qpos = np.array([m.jnt_qposadr[m.joint(n).id] for n in spec.arm_joints])
        self._other_qpos = np.array([m.jnt_qposadr[j] for j in range(m.njnt)
                                     if j != base_joint.id and m.jnt_qposadr[j] not in self._arm_qpos],
                                    dtype=int)
        self.radius, self.track = spec.base.wheel_radius, spec.base.track_width
        servoed = list(spec.base.wheel_joints) + list(spec.arm_joints)
        self._servo_qpos = np.array([m.jnt_qposadr[m.joint(n).id] for n in servoed])
        self._servo_dof = np.array([m.jnt_dofadr[m.joint(n).id] for n in servoed])
        self._effort = m.actuator_ctrlrange[:len(servoed), 1].copy()
        self.servo_bandwidth = float(servo_bandwidth)
        self._kp = np.zeros(len(servoed))
        self._kd = np.zeros(len(servoed))
        self._rate = np.zeros(len(servoed))     # commanded joint rates [rad/s]
        self._target = np.zeros(len(servoed))   # integrated position targets [rad]
        self._state: np.ndarray | None = None

    # ------------------------------------------------------------------ state
    def place(self, q: np.ndarray) -> None:
        """Put the robot at configuration q ([base xyz, quat xyzw, arm]) at rest, as given."""
        d = self.data
        self._mj.mj_resetData(self.model, d)
        b = self._base_qpos
        d.qpos[b:b + 3] = q[:3]
        d.qpos[b + 3:b + 7] = [q[6], q[3], q[4], q[5]]  # MuJoCo quaternions are w x y z
        d.qpos[self._arm_qpos] = q[7:]
        d.qpos[self._other_qpos] = 0.0
        d.qvel[:] = 0.0
        self._mj.mj_forward(self.model, d)
        # servo gains from the effective joint inertia here: omega_n^2 I_j and 2 omega_n I_j
        inertia = _effective_inertia(self._mj, self.model, d)[self._servo_dof]
        self._kp = self.servo_bandwidth ** 2 * inertia
        self._kd = 2.0 * self.servo_bandwidth * inertia
        self._target = d.qpos[self._servo_qpos].copy()
        self._rate[:] = 0.0
        self._state = None

    def true_state(self) -> np.ndarray:
        """True configuration ``[base xyz (URDF frame), quat xyzw, arm q]`` (the plant's array:
        do not modify it)."""
        if self._state is None:
            qpos = self.data.qpos
            b = self._base_qpos
            q = np.empty(self.robot.nq)
            q[:3] = qpos[b:b + 3]
            w, x, y, z = qpos[b + 3:b + 7]
            norm = np.sqrt(w * w + x * x + y * y + z * z)
            q[3:7] = x / norm, y / norm, z / norm, w / norm
            q[7:] = qpos[self._arm_qpos]
            self._state = q
        return self._state

    def set_scene(self, scene: Scene) -> None:
        """Add the scene's obstacles as static geoms that collide with the robot (from now on,
        keeping the state: the model is recompiled in place)."""
        mujoco = self._mj
        kinds = {"box": mujoco.mjtGeom.mjGEOM_BOX, "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
                 "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER, "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
                 "plane": mujoco.mjtGeom.mjGEOM_PLANE, "mesh": mujoco.mjtGeom.mjGEOM_MESH,
                 "convex": mujoco.mjtGeom.mjGEOM_MESH}
        for obstacle in scene.obstacles:
            if obstacle.kind == "field":  # a point cloud: its occupied voxels, runs as boxes
                # (MuJoCo collides a mesh as its convex hull: no concave surface mesh here)
                voxel_centres(obstacle)  # the engines' voxel limit (the message names a voxel)
                x, y, z, w = pin.Quaternion(obstacle.placement.rotation).coeffs()
                for i, (centre, half) in enumerate(zip(*obstacle.field.occupied_boxes())):
                    self._spec.worldbody.add_geom(
                        name=f"obstacle/{obstacle.name}/{i}", type=mujoco.mjtGeom.mjGEOM_BOX,
                        size=half.tolist(), pos=obstacle.placement.act(centre), quat=[w, x, y, z],
                        contype=_GROUND_CONTYPE, conaffinity=_ROBOT_CONTYPE,
                        friction=[0.5, 0.005, 0.0001])
                continue
            s = obstacle.size
            size = {"box": [s[0] / 2, s[1] / 2, s[2] / 2] if len(s) == 3 else None,
                    "sphere": [s[0], 0, 0] if s else None,
                    "cylinder": [s[0], s[1] / 2, 0] if len(s) == 2 else None,
                    "capsule": [s[0], s[1] / 2, 0] if len(s) == 2 else None,
                    "plane": [0.0, 0.0, 1.0], "mesh": [0.0, 0.0, 0.0],
                    "convex": [0.0, 0.0, 0.0]}[obstacle.kind]
            x, y, z, w = pin.Quaternion(obstacle.placement.rotation).coeffs()
            extra = {}
            if obstacle.kind in ("mesh", "convex"):  # the hull's points: MuJoCo collides their hull, as coal
                mesh_name = f"obstacle_mesh/{obstacle.name}"
                points = np.array(obstacle.shape().points(), dtype=float)
                self._spec.add_mesh(name=mesh_name, uservert=points.ravel().tolist())
                extra = {"meshname": mesh_name}
            self._spec.worldbody.add_geom(
                name=f"obstacle/{obstacle.name}", type=kinds[obstacle.kind], size=size,
                pos=obstacle.placement.translation, quat=[w, x, y, z],
                contype=_GROUND_CONTYPE, conaffinity=_ROBOT_CONTYPE, friction=[0.5, 0.005, 0.0001],
                **extra)
        self.model, self.data = self._spec.recompile(self.model, self.data)
        mujoco.mj_forward(self.model, self.data)
        self._state = None

    def link_pose(self, link: str) -> tuple[np.ndarray, np.ndarray]:
        """World position and quaternion (x, y, z, w) of a link's URDF frame (a MuJoCo body)."""
        try:
            body = self.model.body(link)
        except KeyError:
            names = ", ".join(self.model.body(i).name for i in range(self.model.nbody))
            raise WbmpcError(f"the MuJoCo model has no link {link!r}; links: {names}") from None
        self._mj.mj_kinematics(self.model, self.data)  # xpos of mj_step is the pre-step state
        w, x, y, z = self.data.xquat[body.id]
        return self.data.xpos[body.id].copy(), np.array([x, y, z, w])

    # ------------------------------------------------------------------ actuation
    def command(self, u: np.ndarray) -> None:
        """Hold the input u = (v [m/s], omega [rad/s], arm rates [rad/s]) until the next command."""
        v, omega = float(u[0]), float(u[1])
        half = 0.5 * self.track * omega
        self._rate[0] = (v - half) / self.radius
        self._rate[1] = (v + half) / self.radius
        self._rate[2:] = u[2:]

    def step(self) -> None:
        """One physics step, the servo torques computed from the state at its start."""
        d = self.data
        q = d.qpos[self._servo_qpos]
        raw = self._kp * (self._target - q) + self._kd * (self._rate - d.qvel[self._servo_dof])
        torque = np.clip(raw, -self._effort, self._effort)
        saturated = torque != raw
        if saturated.any():  # anti-windup: the target stays where the limited torque can hold it
            back = q + (torque - self._kd * (self._rate - d.qvel[self._servo_dof])) / self._kp
            self._target = np.where(saturated, back, self._target)
        d.ctrl[:len(torque)] = torque
        self._target = self._target + self._rate * self.physics_dt
        self._mj.mj_step(self.model, d)
        self._state = None

    def arm_torques(self) -> np.ndarray:
        """The arm servos' torques [N m] of the last physics step (spec order)."""
        n_wheels = len(self.robot.spec.base.wheel_joints)
        return np.array(self.data.ctrl[n_wheels:n_wheels + self.robot.n_arm], dtype=float)

    def close(self) -> None:
        """Nothing to release (MuJoCo's model and data are plain memory)."""
