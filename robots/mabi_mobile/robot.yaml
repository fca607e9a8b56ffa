# MabiMobile robot specification for wbmpc. Units: m, rad, s.
name: mabi_mobile
description: Differential-drive base with passive castors carrying a Mabi Speedy 12 arm (Pankert & Hutter).
urdf: mabi_mobile.urdf
base_frame: base_link
end_effector_frame: ENDEFFECTOR
arm_joints: [SH_ROT, SH_FLE, EL_FLE, EL_ROT, WR_FLE, WR_ROT]
# Authors' default initial arm state: arm folded forward over the base, the tool z axis (the
# airbrush's axis) pointing straight down. A rest pose, not a spraying pose.
initial_arm_configuration: [0.0, -1.5707963268, -1.5707963268, 0.0, -1.5707963268, 0.0]
named_arm_configurations:
  # The tool z axis horizontal, along the base's forward axis (SH_FLE + EL_FLE + WR_FLE = -pi),
  # the arm in the vertical plane of the shoulder, elbow up: the tip at (0.950, -0.040, 0.697) m
  # in base_link, 0.75 m above the floor. The airbrush pointing at a wall in front of the robot
  # (configs/airbrush.yaml). Chosen for reach: from it a 1.5 m vertical stroke (0.3-1.8 m above
  # the floor) and 1.5 m horizontal strokes up to 0.9 m high stay within 2 mm (kinematic plant);
  # from a tip 1.0 m above base_link the 0.9 m-high stroke lagged by 15 mm at its ends.
  spray_forward: [0.0, -2.16, -2.02, 0.0, 1.0384073464, 0.0]
base:
  footprint: [0.8, 0.7]        # x (forward) by y extent of the base [m]
  reach: 1.1                   # planar end-effector reach from the base origin [m]
  wheel_radius: 0.15           # [m]
  track_width: 0.58            # distance between the two driven wheels [m]
  wheel_joints: [LEFT_WHEEL_JOINT, RIGHT_WHEEL_JOINT]
input_limits:
  # |v| [m/s], |omega| [rad/s] of the base, and |qdot| [rad/s] of every arm joint when
  # arm_joint_velocity is a number (otherwise the URDF's velocity limits are used).
  base_linear_velocity: 0.5
  base_angular_velocity: 0.5
  arm_joint_velocity: urdf
