# Franka Emika Panda (7 DOF, from the example-robot-data package, with its own mesh collision
# geometry) on the generic differential-drive base of ur5_diffdrive. Units: m, rad, s.
name: panda_diffdrive
description: Franka Panda arm (7 DOF) of example-robot-data on a differential-drive base.
urdf: ../ur5_diffdrive/base.urdf
arm:
  urdf: {package: example-robot-data, path: robots/panda_description/urdf/panda.urdf}
  mount_frame: arm_mount
base_frame: base_link
# the tool centre point between the fingertips (0.1034 m beyond the flange)
end_effector_frame: panda_hand_tcp
arm_joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, panda_joint7]
# Franka's "ready" pose: the hand in front of the arm's base, pointing down
initial_arm_configuration: [0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398]
base:
  footprint: [0.7, 0.55]
  reach: 0.85
  wheel_radius: 0.125
  track_width: 0.5
  wheel_joints: [LEFT_WHEEL_JOINT, RIGHT_WHEEL_JOINT]
input_limits:
  base_linear_velocity: 0.5
  base_angular_velocity: 0.5
  arm_joint_velocity: urdf
