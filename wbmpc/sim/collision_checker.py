"""Arm-base and arm-arm collision validation with coal (through pinocchio's geometry model).

The collision objects are the URDF's collision geometry (of the whole robot: an arm from a
second URDF included, :attr:`~wbmpc.model.robot.Robot.description_urdf`): primitives as they are,
meshes as their convex hulls (coal computes the hull with qhull; a hull pair costs some 13 µs
against milliseconds for the raw triangle meshes, and coal gives hulls a penetration depth,
which it does not give BVH meshes). Checked pairs:

- every arm link against every non-arm link (the base body, its wheels and castors),
- every pair of arm links that are not adjacent in the kinematic chain,

minus pairs already in contact at the robot's initial configuration (parts that touch by
construction, like a joint housing and the next link's cylinder). :meth:`CollisionChecker.clearance`
returns the minimum signed distance [m] over the pairs (negative: penetration depth),
:meth:`CollisionChecker.clearances` also the minimum over the arm-base pairs alone.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..model.collision_model import robot_collision_model
from ..model.robot import Robot

__all__ = ["CollisionChecker"]



def _attached_arm_root(robot: Robot) -> str | None:
    """The link the first arm joint turns against, for an arm attached from a second URDF
    (None for a single-URDF robot, whose arm-base pairs are all checked)."""
    if robot.spec.arm is None:
        return None
    import xml.etree.ElementTree as ET

    root = ET.parse(robot.description_urdf).getroot()
    for joint in root.findall("joint"):
        if joint.get("name") == robot.spec.arm_joints[0]:
            return joint.find("parent").get("link")
    return None


class CollisionChecker:
    """Minimum distance between the checked link pairs of a robot at a configuration.

    Attributes:
        pairs: ``(name_a, name_b)`` of every checked pair of collision objects.
        excluded: Pairs in contact at the initial configuration (not checked).
    """

    def __init__(self, robot: Robot):
        model, geom = robot_collision_model(robot)
        arm_joints = set(robot.spec.arm_joints)
        self.model, self.geom = model, geom
        self.data = model.createData()

        arm_joint_ids = {model.getJointId(n) for n in arm_joints}
        objects = geom.geometryObjects

        # the root link of an arm attached from a second URDF rides on the base body, but it is
        # the link the first arm joint turns against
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
        self.geom_data = pin.GeometryData(geom)
        distances = self._distances(robot.initial_configuration())
        self.excluded = [(objects[p.first].name, objects[p.second].name)
                         for p, d in zip(candidates, distances) if d <= 0.0]
        if self.excluded:
            geom.removeAllCollisionPairs()
            for pair, d in zip(candidates, distances):
                if d > 0.0:
                    geom.addCollisionPair(pair)
            self.geom_data = pin.GeometryData(geom)
        self.pairs = [(objects[p.first].name, objects[p.second].name) for p in geom.collisionPairs]
        #: per checked pair: True when it is an arm link against a base part
        on_base = [chain_index(obj) == 0 for obj in objects]
        self.arm_base = np.array([on_base[p.first] != on_base[p.second] for p in geom.collisionPairs],
                                 dtype=bool)
        # the same pairs split in two models, so that each query returns its own closest pair
        # (reading all 84 distance results back from Python costs 3x the queries themselves)
        self._split = []
        for keep in (self.arm_base, ~self.arm_base):
            part = geom.copy()
            part.removeAllCollisionPairs()
            for pair, kept in zip(geom.collisionPairs, keep):
                if kept:
                    part.addCollisionPair(pin.CollisionPair(pair.first, pair.second))
            self._split.append((part, pin.GeometryData(part)))

    def _distances(self, q: np.ndarray) -> np.ndarray:
        pin.computeDistances(self.model, self.data, self.geom, self.geom_data, np.asarray(q, float))
        return np.array([r.min_distance for r in self.geom_data.distanceResults])

    def distances(self, q: np.ndarray) -> np.ndarray:
        """Signed distance [m] of every checked pair (order of :attr:`pairs`)."""
        return self._distances(q)

    def link_distances(self, q: np.ndarray) -> dict[tuple[str, str], float]:
        """Minimum distance [m] per pair of links (over their collision objects)."""
        objects = self.geom.geometryObjects
        out: dict[tuple[str, str], float] = {}
        for pair, d in zip(self.geom.collisionPairs, self._distances(q)):
            a = self.model.frames[objects[pair.first].parentFrame].name
            b = self.model.frames[objects[pair.second].parentFrame].name
            out[(a, b)] = min(out.get((a, b), np.inf), float(d))
        return out

    def clearances(self, q: np.ndarray) -> tuple[float, float]:
        """``(all pairs, arm-base pairs only)``: minimum signed distances [m] at configuration q."""
        q = np.asarray(q, float)
        minima = []
        for part, part_data in self._split:
            if len(part.collisionPairs) == 0:
                minima.append(np.inf)
                continue
            index = pin.computeDistances(self.model, self.data, part, part_data, q)
            minima.append(float(part_data.distanceResults[index].min_distance))
        arm_base, others = minima
        return min(arm_base, others), arm_base

    def clearance(self, q: np.ndarray) -> float:
        """Minimum signed distance [m] over the checked pairs at configuration q."""
        # computeDistances returns the index of the closest pair
        index = pin.computeDistances(self.model, self.data, self.geom, self.geom_data,
                                     np.asarray(q, float))
        return float(self.geom_data.distanceResults[index].min_distance)
