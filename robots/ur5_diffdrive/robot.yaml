# UR5 (from the example-robot-data package) on a generic differential-drive base.
# Units: m, rad, s.
name: ur5_diffdrive
description: UR5 arm of example-robot-data mounted on a differential-drive base.
urdf: base.urdf
arm:
  urdf: {package: example-robot-data, path: robots/ur_description/urdf/ur5_robot.urdf}
  mount_frame: arm_mount
base_frame: base_link
end_effector_frame: tool0
arm_joints: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint, wrist_3_joint]
initial_arm_configuration: [0.0, -1.9, 1.9, -1.5707963268, -1.5707963268, 0.0]
base:
  footprint: [0.7, 0.55]
  reach: 0.95
  wheel_radius: 0.125
  track_width: 0.5
  wheel_joints: [LEFT_WHEEL_JOINT, RIGHT_WHEEL_JOINT]
input_limits:
  base_linear_velocity: 0.5
  base_angular_velocity: 0.5
  arm_joint_velocity: 1.0
