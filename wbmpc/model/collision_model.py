"""The robot's collision geometry on the MPC's joints: what coal checks and collision costs use.

The URDF's collision elements of the whole robot (:attr:`~wbmpc.model.robot.Robot.description_urdf`,
an attached arm included), on a pinocchio model reduced to the MPC's joints (free-flyer base +
arm; wheels, castors and fingers locked at 0). Primitives stay as they are; meshes become their
convex hulls (qhull through coal): a hull pair costs some 13 µs against milliseconds for raw
triangle meshes, and coal gives hulls a penetration depth, which it does not give BVH meshes.
"""

from __future__ import annotations

import coal
import pinocchio as pin

from ..errors import RobotModelError
from .robot import Robot

__all__ = ["robot_collision_model", "convex_hull", "PRIMITIVES"]

#: coal shapes used as they are.
PRIMITIVES = (coal.Box, coal.Cylinder, coal.Sphere, coal.Capsule, coal.Cone, coal.Ellipsoid)


def convex_hull(geometry, what: str):
    """The convex hull (coal ``ConvexBase``) of a coal mesh (``BVHModel``) or convex geometry.

    Raises:
        RobotModelError: the geometry is neither (``what`` names it in the message).
    """
    if isinstance(geometry, coal.ConvexBase):
        return geometry
    if not isinstance(geometry, coal.BVHModelBase):
        raise RobotModelError(f"{what} is a {type(geometry).__name__}, neither a primitive "
                              "nor a mesh")
    geometry.buildConvexHull(True, "Qt")
    return geometry.convex


def robot_collision_model(robot: Robot) -> tuple[pin.Model, pin.GeometryModel]:
    """``(model, geometry)``: the collision objects on a model with the MPC model's joints.

    Raises:
        RobotModelError: a collision mesh cannot be loaded, or the joints disagree with the
            MPC's model.
    """
    urdf = str(robot.description_urdf)
    full = pin.buildModelFromUrdf(urdf, pin.JointModelFreeFlyer())
    try:
        geom = pin.buildGeomFromUrdf(full, urdf, pin.GeometryType.COLLISION)
    except (ValueError, RuntimeError) as err:
        raise RobotModelError(f"{urdf}: pinocchio could not load the collision geometry "
                              f"(of {robot.spec_path}): {err}") from err
    for index, obj in enumerate(geom.geometryObjects):
        if not isinstance(obj.geometry, PRIMITIVES):
            obj.geometry = convex_hull(obj.geometry, f"{urdf}: collision object {obj.name!r}")
            geom.geometryObjects[index] = obj
    arm_joints = set(robot.spec.arm_joints)
    locked = [full.getJointId(n) for n in list(full.names)[2:] if n not in arm_joints]
    if locked:
        model, geom = pin.buildReducedModel(full, geom, locked, pin.neutral(full))
    else:
        model = full
    if list(model.names) != list(robot.model.names):
        raise RobotModelError("collision model and MPC model disagree on the joints")
    return model, geom
