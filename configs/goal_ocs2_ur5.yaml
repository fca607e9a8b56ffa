# The OCS2 goal test of configs/goal_ocs2.yaml for the UR5 on a differential-drive base (OCS2's
# ridgeback_ur5 case of the same test uses this goal too, tracking tool0 as here). Kinematic
# plant (the arm comes from a second URDF; wbmpc merges the two for the physics plants).
name: goal_ocs2_ur5
description: OCS2's goal test for the UR5 on a differential-drive base (10 s, 1e-2 per axis and quaternion component).
robot: ur5_diffdrive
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
