"""Arm-base and arm-arm collision validation with coal (through pinocchio's geometry model).

The collision objects are the URDF's collision geometry (of the whole robot: an arm from a
second URDF included, :attr:`~wbmpc.model.robot.Robot.description_urdf`): primitives as they are,
meshes as their convex hulls (coal computes the hull with qhull; a hull pair costs some 13 µs
against milliseconds for the raw triangle meshes, and coal gives hulls a penetration depth,
which it does not give BVH meshes). Checked pairs:

- every arm link against every non-arm link (the base body, its wheels and castors),
- every pair of arm links that are not adjacent in the kinematic chain,

minus pairs already in contact at the robot's initial configuration (parts that touch by
construction, like a joint housing and the next link's cylinder), and minus the pairs whose
distance no joint changes: a shoulder cylinder spinning about its own axis above the base box is
at the same distance from it at every configuration, and as the closest pair it would hide every
other one. A pair counts as *invariant* when its distance varies by less than
:data:`INVARIANT_TOLERANCE` (10 µm) over :data:`CLASSIFICATION_SAMPLES` configurations drawn
(seeded, the same every run) uniformly within the arm's joint limits; invariant pairs are kept
with their distance in :attr:`CollisionChecker.invariant_pairs` and never queried again (they
cannot come into contact). :meth:`CollisionChecker.clearances` returns the closest arm-base pair
and the closest arm-arm pair (signed distances [m]; negative: penetration depth).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ..model.collision_model import robot_collision_model
from ..model.robot import Robot

__all__ = ["CollisionChecker", "Clearances", "INVARIANT_TOLERANCE", "CLASSIFICATION_SAMPLES"]

#: A pair whose distance varies by less than this [m] over the sampled configurations is
#: invariant (no joint changes it).
INVARIANT_TOLERANCE = 1e-5
#: Arm configurations sampled to classify the pairs (uniform within the joint limits, clipped to
#: +-pi; seed 0).
CLASSIFICATION_SAMPLES = 256


class Clearances(NamedTuple):
    """The closest moving pairs at one configuration: signed distances [m] and pair names
    (``"LINK_A_0 / LINK_B_0"``); ``inf`` and ``""`` for a group without pairs."""

    arm_base: float
    arm_base_pair: str
    arm_arm: float
    arm_arm_pair: str

    @property
    def overall(self) -> float:
        """The smaller of the two [m]."""
        return min(self.arm_base, self.arm_arm)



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
        pairs: ``(name_a, name_b)`` of every checked pair of collision objects (the moving
            pairs, queried at every check).
        arm_base: Per checked pair, True when it is an arm link against a base part.
        invariant_pairs: ``{(name_a, name_b): distance [m]}`` of the pairs no joint moves
            (not queried).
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
        q0 = robot.initial_configuration()
        at_start = self._distances(q0)
        samples = np.array([self._distances(q) for q in self._sample_configurations(robot, q0)])
        variation = samples.max(axis=0) - samples.min(axis=0)
        name = lambda p: (objects[p.first].name, objects[p.second].name)  # noqa: E731
        self.excluded = [name(p) for p, d in zip(candidates, at_start) if d <= 0.0]
        #: pairs no joint moves relative to each other: ``{(name_a, name_b): distance [m]}``
        self.invariant_pairs = {name(p): float(d) for p, d, v in zip(candidates, at_start, variation)
                                if d > 0.0 and v < INVARIANT_TOLERANCE}
        moving = [p for p, d, v in zip(candidates, at_start, variation)
                  if d > 0.0 and v >= INVARIANT_TOLERANCE]
        geom.removeAllCollisionPairs()
        for pair in moving:
            geom.addCollisionPair(pair)
        self.geom_data = pin.GeometryData(geom)
        self.pairs = [name(p) for p in geom.collisionPairs]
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
            names = []
            for pair, kept in zip(geom.collisionPairs, keep):
                if kept:
                    part.addCollisionPair(pin.CollisionPair(pair.first, pair.second))
                    names.append(" / ".join(name(pair)))
            self._split.append((part, pin.GeometryData(part), names))

    @staticmethod
    def _sample_configurations(robot: Robot, q0: np.ndarray) -> np.ndarray:
        """:data:`CLASSIFICATION_SAMPLES` configurations: q0 with the arm joints uniform within
        their limits (clipped to +-pi), seed 0."""
        rng = np.random.default_rng(0)
        lower = np.maximum(robot.arm_q_lower, -np.pi)
        upper = np.minimum(robot.arm_q_upper, np.pi)
        q = np.tile(q0, (CLASSIFICATION_SAMPLES, 1))
        q[:, 7:] = rng.uniform(lower, upper, size=(CLASSIFICATION_SAMPLES, len(lower)))
        return q

    def _distances(self, q: np.ndarray) -> np.ndarray:
        pin.computeDistances(self.model, self.data, self.geom, self.geom_data, np.asarray(q, float))
        return np.array([r.min_distance for r in self.geom_data.distanceResults])

    def distances(self, q: np.ndarray) -> np.ndarray:
        """Signed distance [m] of every checked pair (order of :attr:`pairs`)."""
        return self._distances(q)

    def link_distances(self, q: np.ndarray) -> dict[tuple[str, str], float]:
        """Minimum distance [m] per pair of links over their collision objects (the invariant
        pairs at their constant distance included)."""
        objects = self.geom.geometryObjects
        frame = {o.name: self.model.frames[o.parentFrame].name for o in objects}
        measured = zip(self.pairs, self._distances(q))
        out: dict[tuple[str, str], float] = {}
        for (a, b), d in [*measured, *self.invariant_pairs.items()]:
            key = (frame[a], frame[b])
            out[key] = min(out.get(key, np.inf), float(d))
        return out

    def clearances(self, q: np.ndarray) -> Clearances:
        """The closest arm-base and arm-arm pairs at configuration q (moving pairs only)."""
        q = np.asarray(q, float)
        closest = []
        for part, part_data, names in self._split:
            if not names:
                closest += [np.inf, ""]
                continue
            index = pin.computeDistances(self.model, self.data, part, part_data, q)
            closest += [float(part_data.distanceResults[index].min_distance), names[index]]
        return Clearances(*closest)

    def clearance(self, q: np.ndarray) -> float:
        """Minimum signed distance [m] over the checked (moving) pairs at configuration q."""
        # computeDistances returns the index of the closest pair
        index = pin.computeDistances(self.model, self.data, self.geom, self.geom_data,
                                     np.asarray(q, float))
        return float(self.geom_data.distanceResults[index].min_distance)
