"""The robot's collision geometry on the MPC's joints: what coal checks and collision costs use.

The URDF's collision elements of the whole robot (:attr:`~wbmpc.model.robot.Robot.description_urdf`,
an attached arm included), on a pinocchio model reduced to the MPC's joints (free-flyer base +
arm; wheels, castors and fingers locked at 0). Primitives stay as they are; meshes become their
convex hulls (qhull through coal): a hull pair costs some 13 µs against milliseconds for raw
triangle meshes, and coal gives hulls a penetration depth, which it does not give BVH meshes.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from ..errors import RobotModelError
from .robot import Robot

__all__ = ["robot_collision_model", "convex_hull", "PRIMITIVES", "CollisionPairs", "collision_pairs",
           "INVARIANT_TOLERANCE", "CLASSIFICATION_SAMPLES"]

#: A pair whose distance varies by less than this [m] over the sampled configurations is
#: invariant (no joint changes it).
INVARIANT_TOLERANCE = 1e-5
#: Arm configurations sampled to classify the pairs (uniform within the joint limits, clipped to
#: +-pi; seed 0).
CLASSIFICATION_SAMPLES = 256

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


def _attached_arm_root(robot: Robot) -> str | None:
    """The link the first arm joint turns against, for an arm attached from a second URDF
    (None for a single-URDF robot, whose arm-base pairs are all checked)."""
    if robot.spec.arm is None:
        return None
    root = ET.parse(robot.description_urdf).getroot()
    for joint in root.findall("joint"):
        if joint.get("name") == robot.spec.arm_joints[0]:
            return joint.find("parent").get("link")
    return None


@dataclass(frozen=True)
class CollisionPairs:
    """The robot's checked pairs of collision objects (see :func:`collision_pairs`).

    Attributes:
        model, geom: The collision model (:func:`robot_collision_model`), ``geom`` with the
            moving pairs registered as its collision pairs.
        names: ``(name_a, name_b)`` of each moving pair (``geom.collisionPairs`` order).
        arm_base: Per moving pair, True when it is an arm link against a base part.
        variation: Per moving pair, max - min of its distance [m] over the sampled
            configurations.
        invariant: ``{(name_a, name_b): distance [m]}`` of the pairs no joint moves.
        excluded: Pairs in contact at the initial configuration.
    """

    model: pin.Model
    geom: pin.GeometryModel
    names: list
    arm_base: np.ndarray
    variation: np.ndarray
    invariant: dict
    excluded: list


def _sample_configurations(robot: Robot, q0: np.ndarray) -> np.ndarray:
    """:data:`CLASSIFICATION_SAMPLES` configurations: q0 with the arm joints uniform within
    their limits (clipped to +-pi), seed 0."""
    rng = np.random.default_rng(0)
    lower = np.maximum(robot.arm_q_lower, -np.pi)
    upper = np.minimum(robot.arm_q_upper, np.pi)
    q = np.tile(q0, (CLASSIFICATION_SAMPLES, 1))
    q[:, 7:] = rng.uniform(lower, upper, size=(CLASSIFICATION_SAMPLES, len(lower)))
    return q


def collision_pairs(robot: Robot) -> CollisionPairs:
    """The pairs of collision objects that can come into contact: every arm link against every
    non-arm link (the base body, its wheels and castors) and every pair of arm links that are
    not adjacent in the kinematic chain; minus pairs in contact at the initial configuration
    (parts that touch by construction) and pairs whose distance no joint changes (invariant:
    it varies by less than :data:`INVARIANT_TOLERANCE` over :data:`CLASSIFICATION_SAMPLES`
    seeded configurations within the joint limits).

    Raises:
        RobotModelError: the collision model cannot be built (:func:`robot_collision_model`).
    """
    model, geom = robot_collision_model(robot)
    data = model.createData()
    arm_joint_ids = {model.getJointId(n) for n in robot.spec.arm_joints}
    objects = geom.geometryObjects
    # the root link of an arm attached from a second URDF rides on the base body, but it is the
    # link the first arm joint turns against
    arm_root = _attached_arm_root(robot)

    def frame_name(obj) -> str:
        return model.frames[obj.parentFrame].name

    def chain_index(obj) -> int:  # 0 for the base body (free-flyer), k for the k-th arm joint
        return obj.parentJoint - 1 if obj.parentJoint in arm_joint_ids else 0

    candidates = []
    for i in range(len(objects)):
        for j in range(i + 1, len(objects)):
            a, b = objects[i], objects[j]
            ia, ib = chain_index(a), chain_index(b)
            if ia == 0 and ib == 0:
                continue  # base parts against each other: one rigid body
            if ia and ib and abs(ia - ib) <= 1:
                continue  # adjacent arm links
            if {ia, ib} == {0, 1} and arm_root in (frame_name(a), frame_name(b)):
                continue  # an attached arm's own base link and its first link: adjacent
            candidates.append(pin.CollisionPair(i, j))
    for pair in candidates:
        geom.addCollisionPair(pair)
    geom_data = pin.GeometryData(geom)

    def distances(q):
        pin.computeDistances(model, data, geom, geom_data, np.asarray(q, float))
        return np.array([r.min_distance for r in geom_data.distanceResults])

    q0 = robot.initial_configuration()
    at_start = distances(q0)
    samples = np.array([distances(q) for q in _sample_configurations(robot, q0)])
    variation = samples.max(axis=0) - samples.min(axis=0)
    name = lambda p: (objects[p.first].name, objects[p.second].name)  # noqa: E731
    excluded = [name(p) for p, d in zip(candidates, at_start) if d <= 0.0]
    invariant = {name(p): float(d) for p, d, v in zip(candidates, at_start, variation)
                 if d > 0.0 and v < INVARIANT_TOLERANCE}
    geom.removeAllCollisionPairs()
    moving_variation = []
    for pair, d, v in zip(candidates, at_start, variation):
        if d > 0.0 and v >= INVARIANT_TOLERANCE:
            geom.addCollisionPair(pair)
            moving_variation.append(float(v))
    on_base = [chain_index(obj) == 0 for obj in objects]
    arm_base = np.array([on_base[p.first] != on_base[p.second] for p in geom.collisionPairs],
                        dtype=bool)
    return CollisionPairs(model, geom, [name(p) for p in geom.collisionPairs], arm_base,
                          np.array(moving_variation), invariant, excluded)
