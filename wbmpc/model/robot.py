"""Robot descriptions: spec files, pinocchio models with a free-flyer base, validation.

A robot is a URDF plus a small spec file (``robot.yaml``) naming the base frame, the
end-effector frame, the arm joints, the base footprint and reach, and the input limits.
The pinocchio model has a free-flyer root joint (position + unit quaternion, the paper's full
base pose) followed by the arm joints; every other joint of the URDF (wheels, castors) is
locked at its neutral value because the kinematic MPC does not model it.

Configuration layout (pinocchio's): ``q = [r (3), quaternion x y z w (4), q_arm (n_arm)]``;
tangent layout: ``dq = [v_base_local (3), omega_base_local (3), dq_arm (n_arm)]``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from ..errors import RobotModelError
from ..resources import bundled_robot_names, robots_dir
from .lie import yaw_quaternion
from .urdf_assembly import (arm_urdf_path, assemble_urdf, package_search_dirs, resolve_mesh,
                            urdf_mesh_files)

if TYPE_CHECKING:  # pydantic is imported when a spec file is read, not with the package
    from .robot_spec import RobotSpec

__all__ = ["Robot", "load_robot", "resolve_robot_spec_path", "robot_description_files"]


def resolve_robot_spec_path(robot: str | Path, relative_to: Path | None = None) -> Path:
    """Turn a bundled robot name or a path (spec file or its folder) into a spec path."""
    text = str(robot)
    if text in bundled_robot_names():
        return robots_dir() / text / "robot.yaml"
    path = Path(text)
    if not path.is_absolute() and relative_to is not None:
        path = relative_to / path
    if path.is_dir():
        path = path / "robot.yaml"
    if not path.is_file():
        raise RobotModelError(
            f"unknown robot {text!r}: not a bundled robot ({', '.join(bundled_robot_names())}) "
            f"and no spec file at {path}"
        )
    return path


def _read_spec(path: Path) -> RobotSpec:
    from ..strict_model import model_from_yaml
    from .robot_spec import RobotSpec

    return model_from_yaml(path, RobotSpec, RobotModelError, "a robot spec")


def _build_urdf_model(urdf_path: Path, root_joint: pin.JointModel | None) -> pin.Model:
    if not urdf_path.is_file():
        raise RobotModelError(f"URDF file not found: {urdf_path}")
    try:
        if root_joint is None:
            return pin.buildModelFromUrdf(str(urdf_path))
        return pin.buildModelFromUrdf(str(urdf_path), root_joint)
    except (ValueError, RuntimeError) as err:
        raise RobotModelError(f"pinocchio could not parse {urdf_path}: {err}") from err


def _rpy_placement(xyz, rpy) -> pin.SE3:
    return pin.SE3(pin.rpy.rpyToMatrix(*rpy), np.asarray(xyz, dtype=float))


@dataclass
class Robot:
    """A validated mobile manipulator model for the kinematic MPC.

    Attributes:
        spec: The parsed spec file.
        spec_path: Where the spec was read from.
        model: pinocchio model, free-flyer root + arm joints only (immutable by convention).
        data: Scratch pinocchio data for single-threaded use by the owner of this robot.
        ee_frame_id: Frame id of the end effector (tool tip).
        base_frame_id: Frame id of the base frame.
        arm_q_lower, arm_q_upper: Arm joint position limits [rad], spec order.
        input_lower, input_upper: Input limits ``[v, omega, qdot_arm]`` [m/s, rad/s, rad/s].
    """

    spec: RobotSpec
    spec_path: Path
    model: pin.Model
    data: pin.Data = field(repr=False)
    ee_frame_id: int
    base_frame_id: int
    arm_q_lower: np.ndarray
    arm_q_upper: np.ndarray
    input_lower: np.ndarray
    input_upper: np.ndarray
    urdf_path: Path
    description_urdf: Path

    @property
    def nq(self) -> int:
        """Configuration size: 7 (base pose) + number of arm joints."""
        return self.model.nq

    @property
    def nv(self) -> int:
        """Tangent (state-error) size: 6 + number of arm joints."""
        return self.model.nv

    @property
    def n_arm(self) -> int:
        return len(self.spec.arm_joints)

    @property
    def nu(self) -> int:
        """Input size: forward speed, yaw rate, one rate per arm joint."""
        return 2 + self.n_arm

    def configuration(
        self,
        base_xyz=(0.0, 0.0, 0.0),
        base_yaw: float = 0.0,
        arm: np.ndarray | None = None,
    ) -> np.ndarray:
        """Configuration vector from a planar base pose [m, rad] and arm angles [rad]."""
        q = np.empty(self.nq)
        q[:3] = base_xyz
        q[3:7] = yaw_quaternion(base_yaw)
        q[7:] = self.spec.initial_arm_configuration if arm is None else arm
        return q

    def initial_configuration(self) -> np.ndarray:
        """Base at the world origin, arm at the spec's initial configuration."""
        return self.configuration()

    def end_effector_placement(self, q: np.ndarray) -> pin.SE3:
        """World placement ``oMf`` of the end-effector frame at configuration ``q``."""
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self.ee_frame_id].copy()

    def frame_placement(self, q: np.ndarray, frame: str) -> pin.SE3:
        """World placement of any frame by name (validated)."""
        fid = self.frame_id(frame)
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[fid].copy()

    def frame_id(self, name: str) -> int:
        """Frame id by name; raises :class:`RobotModelError` listing the valid names."""
        if not self.model.existFrame(name):
            names = ", ".join(f.name for f in self.model.frames)
            raise RobotModelError(f"robot {self.spec.name!r} has no frame {name!r}; frames: {names}")
        return self.model.getFrameId(name)


def load_robot(robot: str | Path, relative_to: Path | None = None,
               end_effector_frame: str | None = None,
               initial_arm_configuration: str | Sequence[float] | None = None) -> Robot:
    """Load and validate a robot by bundled name or spec path.

    ``end_effector_frame`` replaces the spec's end-effector frame (the frame the task is tracked
    with), e.g. a wrist frame instead of the tool tip. ``initial_arm_configuration`` replaces
    the spec's initial arm configuration: joint angles [rad], or the name of one of the spec's
    ``named_arm_configurations``.

    Raises:
        RobotModelError: the spec or URDF is missing or malformed, a named frame or joint
            does not exist (the message lists the valid ones), limits are not finite or not
            ordered, or the initial arm configuration violates them.
    """
    spec_path = resolve_robot_spec_path(robot, relative_to)
    spec = _read_spec(spec_path)
    if end_effector_frame is not None and end_effector_frame != spec.end_effector_frame:
        spec = spec.model_copy(update={"end_effector_frame": end_effector_frame})
    if initial_arm_configuration is not None:
        spec = spec.model_copy(update={"initial_arm_configuration": _named_or_given(
            spec, spec_path, initial_arm_configuration)})
    urdf_path = (spec_path.parent / spec.urdf).resolve()
    full = _build_urdf_model(urdf_path, pin.JointModelFreeFlyer())
    if spec.arm is not None:
        full = _attach_arm(full, spec, spec_path)

    joint_names = list(full.names)[1:]  # drop 'universe'
    missing = [j for j in spec.arm_joints if j not in joint_names]
    if missing:
        raise RobotModelError(
            f"{spec_path}: arm_joints {missing} not in the model; joints: {', '.join(joint_names[1:])}"
        )
    for frame in (spec.base_frame, spec.end_effector_frame):
        if not full.existFrame(frame):
            names = ", ".join(f.name for f in full.frames)
            which = "frame" if frame == end_effector_frame else f"{spec_path}: frame"
            raise RobotModelError(f"{which} {frame!r} not in the model of {spec.name!r}; "
                                  f"frames: {names}")

    locked = [full.getJointId(n) for n in joint_names[1:] if n not in spec.arm_joints]
    model = pin.buildReducedModel(full, locked, pin.neutral(full)) if locked else full
    kept = list(model.names)[2:]
    if tuple(kept) != tuple(spec.arm_joints):
        raise RobotModelError(
            f"{spec_path}: arm_joints must be listed in kinematic-tree order: {kept}"
        )
    for jid in range(2, model.njoints):
        if model.joints[jid].nq != 1 or model.joints[jid].nv != 1:
            raise RobotModelError(
                f"{spec_path}: arm joint {model.names[jid]!r} is not a 1-DOF revolute/prismatic joint"
            )
    base_frame = model.frames[model.getFrameId(spec.base_frame)]
    if base_frame.parentJoint != 1 or not base_frame.placement.isIdentity():
        raise RobotModelError(
            f"{spec_path}: base_frame {spec.base_frame!r} must be the root link of the URDF"
        )

    lower = np.array(model.lowerPositionLimit[7:], dtype=float)
    upper = np.array(model.upperPositionLimit[7:], dtype=float)
    vel = np.array(model.velocityLimit[6:], dtype=float)
    for name, lo, up, vmax in zip(spec.arm_joints, lower, upper, vel):
        if not (np.isfinite(lo) and np.isfinite(up)) or abs(lo) > 1e6 or abs(up) > 1e6:
            raise RobotModelError(f"{urdf_path}: joint {name!r} has no finite position limits")
        if not lo < up:
            raise RobotModelError(f"{urdf_path}: joint {name!r} has lower limit {lo} >= upper {up}")
        if spec.input_limits.arm_joint_velocity == "urdf" and not (np.isfinite(vmax) and vmax > 0):
            raise RobotModelError(f"{urdf_path}: joint {name!r} has no positive velocity limit")
    q0 = np.asarray(spec.initial_arm_configuration)
    outside = [n for n, q, lo, up in zip(spec.arm_joints, q0, lower, upper) if not lo <= q <= up]
    if outside:
        where = f"{spec_path}: " if initial_arm_configuration is None else ""
        raise RobotModelError(f"{where}initial_arm_configuration outside the limits of {outside}")

    arm_vel = (
        vel if spec.input_limits.arm_joint_velocity == "urdf"
        else np.full(len(spec.arm_joints), float(spec.input_limits.arm_joint_velocity))
    )
    input_upper = np.concatenate(
        [[spec.input_limits.base_linear_velocity, spec.input_limits.base_angular_velocity], arm_vel]
    )
    return Robot(
        spec=spec,
        spec_path=spec_path,
        model=model,
        data=model.createData(),
        ee_frame_id=model.getFrameId(spec.end_effector_frame),
        base_frame_id=model.getFrameId(spec.base_frame),
        arm_q_lower=lower,
        arm_q_upper=upper,
        input_lower=-input_upper,
        input_upper=input_upper,
        urdf_path=urdf_path,
        description_urdf=_description_urdf(spec, spec_path, urdf_path),
    )


def _named_or_given(spec: RobotSpec, spec_path: Path, given) -> tuple[float, ...]:
    """The arm angles [rad] a config asks to start from: a named configuration of the spec or
    the values themselves (one per arm joint)."""
    if isinstance(given, str):
        named = spec.named_arm_configurations
        if given not in named:
            valid = ", ".join(sorted(named)) or "none"
            raise RobotModelError(f"initial_arm_configuration: {spec_path} has no named arm "
                                  f"configuration {given!r}; named: {valid}")
        return tuple(named[given])
    values = tuple(float(v) for v in given)
    if len(values) != len(spec.arm_joints):
        raise RobotModelError(f"initial_arm_configuration: {len(values)} values for the "
                              f"{len(spec.arm_joints)} arm joints of {spec.name!r} "
                              f"({', '.join(spec.arm_joints)})")
    return values


def _description_urdf(spec: RobotSpec, spec_path: Path, urdf_path: Path) -> Path:
    """``urdf_path`` if the engines can load it as it is, else the assembled URDF (an arm from a
    second file, or package:// meshes); every mesh is checked to exist either way."""
    search = package_search_dirs(spec, spec_path)
    urdfs = [urdf_path] + ([arm_urdf_path(spec, spec_path)] if spec.arm is not None else [])
    for urdf in urdfs:
        urdf_mesh_files(urdf, search)
    if spec.arm is None and "package://" not in urdf_path.read_text():
        return urdf_path
    return assemble_urdf(spec, spec_path)


def _attach_arm(base_model: pin.Model, spec: RobotSpec, spec_path: Path) -> pin.Model:
    arm = spec.arm
    assert arm is not None
    arm_urdf = (spec_path.parent / arm.urdf) if isinstance(arm.urdf, str) else arm.urdf.resolve()
    arm_model = _build_urdf_model(Path(arm_urdf), None)
    if not base_model.existFrame(arm.mount_frame):
        names = ", ".join(f.name for f in base_model.frames)
        raise RobotModelError(f"{spec_path}: arm.mount_frame {arm.mount_frame!r} not in the base; frames: {names}")
    mount = _rpy_placement(arm.mount_xyz, arm.mount_rpy)
    # Frames whose names clash with the base's (both URDFs usually have a "base_link") are
    # renamed "arm/NAME" so pinocchio can merge the two trees; so is an arm link "world".
    base_names = {f.name for f in base_model.frames} | {"world"}  # as urdf_assembly does
    for index in range(len(arm_model.frames)):
        frame = arm_model.frames[index]
        if frame.name in base_names and frame.name != "universe":
            frame.name = f"arm/{frame.name}"
            arm_model.frames[index] = frame
    return pin.appendModel(base_model, arm_model, base_model.getFrameId(arm.mount_frame), mount)


def robot_description_files(robot: str | Path, relative_to: Path | None = None) -> list[Path]:
    """Every file a robot's model is read from: the spec, its URDFs and the mesh files they
    name that exist (relative to the URDF's folder); sorted, without duplicates.

    Raises:
        RobotModelError: the spec cannot be found or read.
    """
    import xml.etree.ElementTree as ET

    spec_path = resolve_robot_spec_path(robot, relative_to)
    spec = _read_spec(spec_path)
    urdfs = [(spec_path.parent / spec.urdf).resolve()]
    if spec.arm is not None:
        arm = spec.arm.urdf
        urdfs.append((spec_path.parent / arm).resolve() if isinstance(arm, str) else arm.resolve())
    files = {spec_path.resolve(), *urdfs}
    search = package_search_dirs(spec, spec_path)
    for urdf in urdfs:
        try:
            root = ET.parse(urdf).getroot()
        except (OSError, ET.ParseError):
            continue  # load_robot reports a broken URDF
        for mesh in root.iter("mesh"):
            try:
                files.add(resolve_mesh(mesh.get("filename", ""), urdf, search))
            except RobotModelError:
                continue  # load_robot reports a missing mesh
    return sorted(files)
