"""Forward kinematics and frame Jacobians of the end effector at every node of a horizon.

Stored in preallocated arrays, so that each cost term can be evaluated for the whole horizon at
once and no kinematics is computed twice. Two implementations fill the same arrays:

- the reference: one pinocchio pass per node (``computeJointJacobians``,
  ``updateFramePlacement``, ``getFrameJacobian``);
- the compiled one (the default, see :mod:`wbmpc.jit`): a numba kernel over all nodes on a
  :class:`KinematicChain` read from the same pinocchio model, for any number of 1-DOF revolute
  or prismatic arm joints about any axis. With ``oMi`` the joint placements,

      oMi[j] = oMi[parent(j)] * jointPlacement[j] * exp6(S_j q_j),

  and the end effector's LOCAL Jacobian column of a joint j that supports it is
  ``Ad(oMf^-1 oMi[j]) S_j`` (the free flyer's six columns are ``Ad(oMf^-1 oMb)``), which is
  what pinocchio computes; the two agree to rounding (tested to 1e-12).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import numpy as np
import pinocchio as pin

from ..errors import RobotModelError
from ..jit import helper, implementation, kernel
from .lie_kernels import quat_to_rot
from .robot import Robot

__all__ = ["KinematicChain", "NodeKinematics", "chain_placements_kernel"]

#: Joint motion kinds of :class:`KinematicChain`: revolute about x, y, z, about any axis, prismatic.
_RX, _RY, _RZ, _REVOLUTE, _PRISMATIC = 0, 1, 2, 3, 4


@dataclass(frozen=True)
class KinematicChain:
    """The joints of a robot's pinocchio model as arrays for the compiled kinematics.

    Joint indices are pinocchio's: 0 the universe, 1 the free-flyer base, 2.. the arm joints.

    Attributes:
        parents: (nj,) parent joint of each joint.
        placement_R, placement_p: (nj, 3, 3), (nj, 3): each joint's placement in its parent.
        subspace: (nj, 6) motion subspace ``S_j`` (linear, angular) in the joint's frame.
        kind: (nj,) motion kind (revolute about x / y / z / any axis, prismatic).
        q_index, v_index: (nj,) index of the joint's coordinate in q and in the tangent.
        supports: (nj,) whether the joint moves the end-effector frame.
        frame_joint: Parent joint of the end-effector frame; frame_R, frame_p its placement.
    """

    parents: np.ndarray
    placement_R: np.ndarray
    placement_p: np.ndarray
    subspace: np.ndarray
    kind: np.ndarray
    q_index: np.ndarray
    v_index: np.ndarray
    supports: np.ndarray
    frame_joint: int
    frame_R: np.ndarray
    frame_p: np.ndarray

    @classmethod
    def from_robot(cls, robot: Robot) -> "KinematicChain":
        model = robot.model
        nj = model.njoints
        if not model.jointPlacements[1].isIdentity():
            raise RobotModelError(f"robot {robot.spec.name!r}: the free-flyer root must sit at the "
                                  "world origin for the compiled kinematics")
        data = model.createData()
        pin.computeJointJacobians(model, data, pin.neutral(model))
        subspace = np.zeros((nj, 6))
        kind = np.zeros(nj, dtype=np.int64)
        for j in range(2, nj):
            S = pin.getJointJacobian(model, data, j, pin.ReferenceFrame.LOCAL)[:, model.idx_vs[j]]
            subspace[j] = S
            linear, angular = S[:3], S[3:]
            if np.linalg.norm(angular) > 0.5 and np.linalg.norm(linear) < 1e-12:
                axis = np.flatnonzero(np.abs(angular) == 1.0)
                kind[j] = axis[0] if len(axis) == 1 and np.abs(angular).sum() == 1.0 else _REVOLUTE
            elif np.linalg.norm(angular) < 1e-12:
                kind[j] = _PRISMATIC
            else:
                raise RobotModelError(f"robot {robot.spec.name!r}: joint {model.names[j]!r} is "
                                      "neither revolute nor prismatic")
        frame = model.frames[robot.ee_frame_id]
        supports = np.zeros(nj, dtype=np.bool_)
        j = frame.parentJoint
        while j > 0:
            supports[j] = True
            j = model.parents[j]
        return cls(
            parents=np.array(model.parents, dtype=np.int64),
            placement_R=np.array([np.array(model.jointPlacements[j].rotation) for j in range(nj)]),
            placement_p=np.array([np.array(model.jointPlacements[j].translation) for j in range(nj)]),
            subspace=subspace, kind=kind,
            q_index=np.array(model.idx_qs, dtype=np.int64), v_index=np.array(model.idx_vs, dtype=np.int64),
            supports=supports, frame_joint=int(frame.parentJoint),
            frame_R=np.array(frame.placement.rotation), frame_p=np.array(frame.placement.translation),
        )


@helper
def _joint_placements(q, parents, placement_R, placement_p, subspace, kind, q_index, oR, op, Rm, RR):
    """World placements (oR (nj, 3, 3), op (nj, 3)) of every joint at configuration q:
    ``oMi[j] = oMi[parent] * jointPlacement[j] * exp6(S_j q_j)``; Rm, RR are (3, 3) scratch."""
    nj = parents.shape[0]
    quat_to_rot(q[3], q[4], q[5], q[6], oR[1])
    op[1, 0], op[1, 1], op[1, 2] = q[0], q[1], q[2]
    for j in range(2, nj):
        x = q[q_index[j]]
        for a in range(3):
            for b in range(3):
                Rm[a, b] = 1.0 if a == b else 0.0
        t0 = t1 = t2 = 0.0
        kd = kind[j]
        if kd == 4:  # prismatic
            t0, t1, t2 = subspace[j, 0] * x, subspace[j, 1] * x, subspace[j, 2] * x
        else:
            c, s = np.cos(x), np.sin(x)
            if kd == 0:
                Rm[1, 1], Rm[1, 2], Rm[2, 1], Rm[2, 2] = c, -s, s, c
            elif kd == 1:
                Rm[0, 0], Rm[0, 2], Rm[2, 0], Rm[2, 2] = c, s, -s, c
            elif kd == 2:
                Rm[0, 0], Rm[0, 1], Rm[1, 0], Rm[1, 1] = c, -s, s, c
            else:  # Rodrigues about a unit axis
                ax, ay, az = subspace[j, 3], subspace[j, 4], subspace[j, 5]
                C = 1.0 - c
                Rm[0, 0] = c + ax * ax * C
                Rm[0, 1] = ax * ay * C - az * s
                Rm[0, 2] = ax * az * C + ay * s
                Rm[1, 0] = ay * ax * C + az * s
                Rm[1, 1] = c + ay * ay * C
                Rm[1, 2] = ay * az * C - ax * s
                Rm[2, 0] = az * ax * C - ay * s
                Rm[2, 1] = az * ay * C + ax * s
                Rm[2, 2] = c + az * az * C
        # liMi = placement * (Rm, t);  oMi = oMparent * liMi
        P = placement_R[j]
        for a in range(3):
            for b in range(3):
                RR[a, b] = P[a, 0] * Rm[0, b] + P[a, 1] * Rm[1, b] + P[a, 2] * Rm[2, b]
        lp0 = placement_p[j, 0] + P[0, 0] * t0 + P[0, 1] * t1 + P[0, 2] * t2
        lp1 = placement_p[j, 1] + P[1, 0] * t0 + P[1, 1] * t1 + P[1, 2] * t2
        lp2 = placement_p[j, 2] + P[2, 0] * t0 + P[2, 1] * t1 + P[2, 2] * t2
        pa = parents[j]
        Rp = oR[pa]
        for a in range(3):
            for b in range(3):
                oR[j, a, b] = Rp[a, 0] * RR[0, b] + Rp[a, 1] * RR[1, b] + Rp[a, 2] * RR[2, b]
            op[j, a] = op[pa, a] + Rp[a, 0] * lp0 + Rp[a, 1] * lp1 + Rp[a, 2] * lp2


@kernel
def chain_placements_kernel(Q, parents, placement_R, placement_p, subspace, kind, q_index, oR, op):
    """:func:`_joint_placements` at every row of Q (K, nq) into oR (K, nj, 3, 3), op (K, nj, 3)."""
    Rm = np.empty((3, 3))
    RR = np.empty((3, 3))
    for k in range(Q.shape[0]):
        _joint_placements(Q[k], parents, placement_R, placement_p, subspace, kind, q_index,
                          oR[k], op[k], Rm, RR)


@kernel
def chain_kinematics_kernel(Q, n_nodes, jacobians, parents, placement_R, placement_p, subspace,
                            kind, q_index, v_index, supports, frame_joint, frame_R, frame_p,
                            ee_position, ee_rotation, base_position, base_rotation, J_local,
                            J_position):
    """:meth:`NodeKinematics.compute` over the first ``n_nodes`` rows of Q, into the output
    arrays (the Jacobians only with ``jacobians``)."""
    nj = parents.shape[0]
    nv = J_local.shape[2]
    oR = np.zeros((nj, 3, 3))
    op = np.zeros((nj, 3))
    Rm = np.empty((3, 3))
    RR = np.empty((3, 3))
    for k in range(n_nodes):
        _joint_placements(Q[k], parents, placement_R, placement_p, subspace, kind, q_index,
                          oR, op, Rm, RR)
        Rf = ee_rotation[k]
        Rp = oR[frame_joint]
        for a in range(3):
            for b in range(3):
                Rf[a, b] = Rp[a, 0] * frame_R[0, b] + Rp[a, 1] * frame_R[1, b] + Rp[a, 2] * frame_R[2, b]
            ee_position[k, a] = (op[frame_joint, a] + Rp[a, 0] * frame_p[0] + Rp[a, 1] * frame_p[1]
                                 + Rp[a, 2] * frame_p[2])
        for a in range(3):
            base_position[k, a] = op[1, a]
            for b in range(3):
                base_rotation[k, a, b] = oR[1, a, b]
        if not jacobians:
            continue
        J = J_local[k]
        for a in range(6):
            for b in range(nv):
                J[a, b] = 0.0
        # columns: Ad(oMf^-1 oMj) S_j; the free flyer's S is the identity (its body twist)
        for j in range(1, nj):
            if not supports[j]:
                continue
            # R_fj = Rf^T R_j,  p_fj = Rf^T (p_j - p_f)
            for a in range(3):
                for b in range(3):
                    RR[a, b] = Rf[0, a] * oR[j, 0, b] + Rf[1, a] * oR[j, 1, b] + Rf[2, a] * oR[j, 2, b]
            d0 = op[j, 0] - ee_position[k, 0]
            d1 = op[j, 1] - ee_position[k, 1]
            d2 = op[j, 2] - ee_position[k, 2]
            p0 = Rf[0, 0] * d0 + Rf[1, 0] * d1 + Rf[2, 0] * d2
            p1 = Rf[0, 1] * d0 + Rf[1, 1] * d1 + Rf[2, 1] * d2
            p2 = Rf[0, 2] * d0 + Rf[1, 2] * d1 + Rf[2, 2] * d2
            if j == 1:
                for b in range(3):
                    # linear part: [R, [p]x R]; angular: [0, R]
                    J[0, b], J[1, b], J[2, b] = RR[0, b], RR[1, b], RR[2, b]
                    J[3, b + 3], J[4, b + 3], J[5, b + 3] = RR[0, b], RR[1, b], RR[2, b]
                    J[0, b + 3] = p1 * RR[2, b] - p2 * RR[1, b]
                    J[1, b + 3] = p2 * RR[0, b] - p0 * RR[2, b]
                    J[2, b + 3] = p0 * RR[1, b] - p1 * RR[0, b]
                continue
            col = v_index[j]
            sv0, sv1, sv2 = subspace[j, 0], subspace[j, 1], subspace[j, 2]
            sw0, sw1, sw2 = subspace[j, 3], subspace[j, 4], subspace[j, 5]
            w0 = RR[0, 0] * sw0 + RR[0, 1] * sw1 + RR[0, 2] * sw2
            w1 = RR[1, 0] * sw0 + RR[1, 1] * sw1 + RR[1, 2] * sw2
            w2 = RR[2, 0] * sw0 + RR[2, 1] * sw1 + RR[2, 2] * sw2
            J[0, col] = RR[0, 0] * sv0 + RR[0, 1] * sv1 + RR[0, 2] * sv2 + (p1 * w2 - p2 * w1)
            J[1, col] = RR[1, 0] * sv0 + RR[1, 1] * sv1 + RR[1, 2] * sv2 + (p2 * w0 - p0 * w2)
            J[2, col] = RR[2, 0] * sv0 + RR[2, 1] * sv1 + RR[2, 2] * sv2 + (p0 * w1 - p1 * w0)
            J[3, col], J[4, col], J[5, col] = w0, w1, w2
        for a in range(3):
            for b in range(nv):
                J_position[k, a, b] = Rf[a, 0] * J[0, b] + Rf[a, 1] * J[1, b] + Rf[a, 2] * J[2, b]


def _reference_node_kinematics(robot: Robot, kin: "NodeKinematics", Q: np.ndarray,
                               jacobians: bool) -> None:
    """:meth:`NodeKinematics.compute` by pinocchio: one pass per node (``computeJointJacobians``
    or ``forwardKinematics``, ``updateFramePlacement``, ``getFrameJacobian`` in LOCAL)."""
    model, data, fid = robot.model, robot.data, robot.ee_frame_id
    local = pin.ReferenceFrame.LOCAL
    for k in range(kin.n_nodes):
        q = Q[k]
        if jacobians:
            pin.computeJointJacobians(model, data, q)  # also the joint placements oMi
        else:
            pin.forwardKinematics(model, data, q)
        placement = pin.updateFramePlacement(model, data, fid)
        if jacobians:
            kin.ee_jacobian_local[k] = pin.getFrameJacobian(model, data, fid, local)
        kin.ee_position[k] = placement.translation
        kin.ee_rotation[k] = placement.rotation
        base = data.oMi[1]
        kin.base_position[k] = base.translation
        kin.base_rotation[k] = base.rotation
    if jacobians:
        np.matmul(kin.ee_rotation, kin.ee_jacobian_local[:, :3, :], out=kin.ee_position_jacobian)


def _compiled_node_kinematics(chain: KinematicChain, kin: "NodeKinematics", Q: np.ndarray,
                              jacobians: bool) -> None:
    """:meth:`NodeKinematics.compute` by :func:`chain_kinematics_kernel`."""
    c = chain
    chain_kinematics_kernel(Q, kin.n_nodes, jacobians, c.parents, c.placement_R, c.placement_p,
                            c.subspace, c.kind, c.q_index, c.v_index, c.supports, c.frame_joint,
                            c.frame_R, c.frame_p, kin.ee_position, kin.ee_rotation,
                            kin.base_position, kin.base_rotation, kin.ee_jacobian_local,
                            kin.ee_position_jacobian)


class NodeKinematics:
    """End-effector and base placements (and Jacobians) at ``n_nodes`` configurations.

    Attributes:
        ee_position: (K, 3) end-effector position in world [m].
        ee_rotation: (K, 3, 3) end-effector orientation in world.
        base_position: (K, 3) base origin in world [m].
        base_rotation: (K, 3, 3) base orientation in world.
        ee_jacobian_local: (K, 6, nv) end-effector frame Jacobian in the LOCAL frame, i.e.
            ``[R^T dp/dx ; dtheta/dx]`` with respect to the tangent perturbation ``x (+) dx``.
        ee_position_jacobian: (K, 3, nv) ``dp/dx`` in world axes [m per tangent unit].
        implementation: ``"compiled"`` or ``"reference"`` (:func:`wbmpc.jit.implementation` at
            construction).
        chain: The :class:`KinematicChain` of the compiled kernel (None on the reference path).
    """

    def __init__(self, robot: Robot, n_nodes: int):
        self.robot = robot
        self.n_nodes = n_nodes
        self.implementation = implementation()
        if self.implementation == "compiled":
            self.chain = KinematicChain.from_robot(robot)
            self._compute = partial(_compiled_node_kinematics, self.chain)
        else:
            self.chain = None
            self._compute = partial(_reference_node_kinematics, robot)
        nv = robot.nv
        self.ee_position = np.zeros((n_nodes, 3))
        self.ee_rotation = np.zeros((n_nodes, 3, 3))
        self.base_position = np.zeros((n_nodes, 3))
        self.base_rotation = np.zeros((n_nodes, 3, 3))
        self.ee_jacobian_local = np.zeros((n_nodes, 6, nv))
        self.ee_position_jacobian = np.zeros((n_nodes, 3, nv))

    @property
    def compiled(self) -> bool:
        return self.implementation == "compiled"

    def compute(self, Q: np.ndarray, jacobians: bool = True) -> "NodeKinematics":
        """Fill the arrays for configurations ``Q`` (K x nq)."""
        if Q.shape[0] < self.n_nodes:
            raise ValueError(f"{Q.shape[0]} configurations for {self.n_nodes} nodes")
        self._compute(self, Q, jacobians)
        return self
