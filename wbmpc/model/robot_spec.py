"""The robot spec file (``robot.yaml``): what a URDF does not say about a mobile manipulator.

It names the base frame, the end-effector frame and the arm joints, gives the base footprint,
reach and wheels, and the input limits. An arm may come from a second URDF (:class:`ArmAttachment`),
and a URDF may ship inside an installed Python distribution (:class:`PackageFile`).
"""

from __future__ import annotations

import importlib.metadata
from pathlib import Path
from typing import Literal

from pydantic import Field, model_validator

from ..errors import RobotModelError
from ..strict_model import StrictModel

__all__ = ["PackageFile", "ArmAttachment", "BaseSpec", "InputLimitSpec", "RobotSpec"]


class PackageFile(StrictModel):
    """A file shipped inside an installed Python distribution (e.g. example-robot-data)."""

    package: str
    path: str

    def resolve(self) -> Path:
        try:
            dist = importlib.metadata.distribution(self.package)
        except importlib.metadata.PackageNotFoundError as err:
            raise RobotModelError(
                f"robot file {self.path!r} lives in the Python package {self.package!r}, "
                f"which is not installed: pip install {self.package}"
            ) from err
        # cmeel wheels (pinocchio's ecosystem) install data under cmeel.prefix/share/NAME/
        for prefix in ("", f"cmeel.prefix/share/{self.package}/"):
            candidate = Path(str(dist.locate_file(prefix + self.path)))
            if candidate.is_file():
                return candidate
        raise RobotModelError(f"package {self.package!r} has no file {self.path!r}")


class ArmAttachment(StrictModel):
    """An arm from its own URDF, rigidly attached to a frame of the base URDF."""

    urdf: PackageFile | str
    mount_frame: str
    mount_xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    mount_rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


class BaseSpec(StrictModel):
    """Geometry of the differential-drive base."""

    footprint: tuple[float, float] = Field(description="x (forward) and y extent [m]")
    reach: float = Field(gt=0, description="planar end-effector reach from the base origin [m]")
    wheel_radius: float = Field(gt=0, description="[m]")
    track_width: float = Field(gt=0, description="distance between the driven wheels [m]")
    wheel_joints: tuple[str, str] | None = None

    @model_validator(mode="after")
    def _positive_footprint(self):
        if min(self.footprint) <= 0:
            raise ValueError("footprint extents must be positive")
        return self


class InputLimitSpec(StrictModel):
    """Symmetric input limits: |v| [m/s], |omega| [rad/s], |qdot| [rad/s] or 'urdf'."""

    base_linear_velocity: float = Field(gt=0)
    base_angular_velocity: float = Field(gt=0)
    arm_joint_velocity: float | Literal["urdf"] = "urdf"


class RobotSpec(StrictModel):
    """Contents of a ``robot.yaml`` spec file."""

    name: str
    description: str = ""
    urdf: str
    arm: ArmAttachment | None = None
    package_dirs: tuple[str, ...] = Field(
        (), description="folders holding the ROS packages that package:// mesh URIs name "
                        "(relative to the robot.yaml); ROS_PACKAGE_PATH is searched after them")
    base_frame: str
    end_effector_frame: str
    arm_joints: tuple[str, ...]
    initial_arm_configuration: tuple[float, ...]
    named_arm_configurations: dict[str, tuple[float, ...]] = Field(
        {}, description="arm configurations [rad] a config can start from by name "
                        "(its initial_arm_configuration)")
    base: BaseSpec
    input_limits: InputLimitSpec

    @model_validator(mode="after")
    def _lengths(self):
        if len(self.initial_arm_configuration) != len(self.arm_joints):
            raise ValueError(
                f"initial_arm_configuration has {len(self.initial_arm_configuration)} values "
                f"for {len(self.arm_joints)} arm_joints"
            )
        for name, values in self.named_arm_configurations.items():
            if len(values) != len(self.arm_joints):
                raise ValueError(f"named_arm_configurations.{name} has {len(values)} values "
                                 f"for {len(self.arm_joints)} arm_joints")
        return self
