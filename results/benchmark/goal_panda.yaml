# The OCS2 goal test of configs/goal_ocs2_ur5.yaml for the Panda (7 joints) on a differential-drive
# base, kinematic plant: what `wbmpc bench` times for a robot with another number of arm joints
# (docs/benchmarks.md). Only the robot, its input weights and the names differ. On the way the
# arm grazes its base (by 3 mm at the paper's base-collision weight: status collision); the
# update's timing is what this config is for.
name: goal_panda
description: the OCS2 goal for the Panda on a diff-drive base (bench only).
robot: panda_diffdrive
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
  input: [1, 1, 1, 1, 1, 1, 1, 1, 1]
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
