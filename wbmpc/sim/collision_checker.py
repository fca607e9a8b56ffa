"""Arm-base and arm-arm collision validation with coal (through pinocchio's geometry model).

The pairs are chosen in :func:`~wbmpc.model.collision_model.collision_pairs` (the
self-collision cost uses the same). The collision objects are the URDF's collision geometry (of the whole robot: an arm from a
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

from ..model.collision_model import (CLASSIFICATION_SAMPLES, INVARIANT_TOLERANCE,
                                      collision_pairs)
from ..model.robot import Robot

__all__ = ["CollisionChecker", "Clearances", "INVARIANT_TOLERANCE", "CLASSIFICATION_SAMPLES"]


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
        pairs = collision_pairs(robot)
        model, geom = pairs.model, pairs.geom
        self.model, self.geom = model, geom
        self.data = model.createData()
        self.geom_data = pin.GeometryData(geom)
        self.pairs = pairs.names
        self.arm_base = pairs.arm_base
        self.invariant_pairs = pairs.invariant
        self.excluded = pairs.excluded
        objects = geom.geometryObjects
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
                    names.append(f"{objects[pair.first].name} / {objects[pair.second].name}")
            self._split.append((part, pin.GeometryData(part), names))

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
