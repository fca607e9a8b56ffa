"""Forward kinematics and frame Jacobians of the end effector at every node of a horizon.

One pinocchio pass per node, stored in preallocated arrays, so that each cost term can be
evaluated for the whole horizon with vectorised numpy and no kinematics is computed twice.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .robot import Robot

__all__ = ["NodeKinematics"]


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
    """

    def __init__(self, robot: Robot, n_nodes: int):
        self.robot = robot
        self.n_nodes = n_nodes
        nv = robot.nv
        self.ee_position = np.zeros((n_nodes, 3))
        self.ee_rotation = np.zeros((n_nodes, 3, 3))
        self.base_position = np.zeros((n_nodes, 3))
        self.base_rotation = np.zeros((n_nodes, 3, 3))
        self.ee_jacobian_local = np.zeros((n_nodes, 6, nv))
        self.ee_position_jacobian = np.zeros((n_nodes, 3, nv))

    def compute(self, Q: np.ndarray, jacobians: bool = True) -> "NodeKinematics":
        """Fill the arrays for configurations ``Q`` (K x nq)."""
        model, data, fid = self.robot.model, self.robot.data, self.robot.ee_frame_id
        local = pin.ReferenceFrame.LOCAL
        for k in range(self.n_nodes):
            q = Q[k]
            if jacobians:
                pin.computeJointJacobians(model, data, q)  # also the joint placements oMi
            else:
                pin.forwardKinematics(model, data, q)
            placement = pin.updateFramePlacement(model, data, fid)
            if jacobians:
                self.ee_jacobian_local[k] = pin.getFrameJacobian(model, data, fid, local)
            self.ee_position[k] = placement.translation
            self.ee_rotation[k] = placement.rotation
            base = data.oMi[1]
            self.base_position[k] = base.translation
            self.base_rotation[k] = base.rotation
        if jacobians:
            np.matmul(self.ee_rotation, self.ee_jacobian_local[:, :3, :], out=self.ee_position_jacobian)
        return self
