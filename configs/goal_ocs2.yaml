# OCS2's mobile-manipulator test (ocs2_mobile_manipulator, testDummyMobileManipulator.cpp) as a
# goal task: the MabiMobile end effector is sent to a pose behind and to the right of the robot,
# turned by 141.7 deg about z, and must be within 1e-2 on every position axis [m] and every
# quaternion component after 10 s. World frame, base at the origin, the default arm
# configuration. OCS2 writes the goal quaternion as Eigen (w, x, y, z) = (0.33, 0, 0, 0.95);
# normalised and in this project's (x, y, z, w) order it is (0, 0, 0.9445, 0.3281).
# OCS2 tracks the MabiMobile's WRIST_2 frame (task.info: eeFrame "WRIST_2"), 0.18 m before the
# tool tip, and so does this config. (With the tool tip the goal is reached too, but it lies
# within 0.1-0.2 rad of the joint limits in every inverse-kinematics solution: the kinematic
# plant ends with WR_FLE 0.08 rad past its limit.)
# The goal is a half turn (179.7-180 deg) from the initial orientation (the tool points down,
# the goal's z axis up), so "the shortest turn" is decided by 1e-3 rad of difference in the
# start pose: PyBullet's resting base turns the other way than the kinematic plant and, with
# the reference jumping to the goal, runs the wrist into its joint limit and stalls 0.1 m short.
# The reference therefore ramps to the goal in 6 s (minimum jerk), turning positively about -x
# (turn_axis), the same way in every plant.
name: goal_ocs2
description: OCS2's mobile-manipulator goal test (10 s, 1e-2 per axis and quaternion component).
robot: mabi_mobile
end_effector_frame: WRIST_2
solvers: [riccati, slq]
mpc:
  horizon: 2.0
  steps: 20
  rate_hz: 100
  policy_rate_hz: 250
  twist_frame: world
  terminal_weight: 50.0
  max_iterations: 1
weights:
  end_effector: 10.0
  joint_position: 1.0e-3
  joint_velocity: 1.0e-3
  base_collision: 1.0e-3
  input: [1, 1, 1, 1, 1, 1, 1, 1]
barrier:
  delta: 0.1
simulation:
  engine: kinematic
  noise: ideal
  seeds: [0]
recording:
  poses: 200
trajectories:
  - name: behind_right
    frame: world
    tail_time: 2.0
    goal:
      position: [-0.5, -0.8, 0.6]
      quaternion: [0.0, 0.0, 0.9445, 0.3281]
      time_limit: 10.0
      transition: ramp
      ramp_time: 6.0
      turn_axis: [-1.0, 0.0, 0.0]
      tolerance: {position_m: 0.01, quaternion: 0.01}
gates:
  goal_success: true
  qp_failures: 0
# the joint barrier's delta, as the committed results were made (the default is 1e-4)
base_collision:
  delta: 0.1
# the committed results were made without the self-collision term (on by default)
self_collision: null
