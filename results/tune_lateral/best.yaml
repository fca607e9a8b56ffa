# The best point of the sweep of configs/tune_lateral.yaml: point 22 (weights.end_effector = 94.06125045557381, weights.joint_velocity = 0.08096667321979942, mpc.terminal_weight = 84.03642503807174, barrier.delta = 0.329147546733994).
# `wbmpc evaluate` runs it as it is.
name: tune_lateral.p0022
description: TPE on the weights of eq. (4) for lateral_long, PyBullet plant.
robot: mabi_mobile
initial_arm_configuration: spray_forward
solvers: [riccati]
mpc:
  horizon: 2.0
  steps: 20
  terminal_weight: 84.03642503807174
weights:
  end_effector: 94.06125045557381
  joint_position: 0.001
  joint_velocity: 0.08096667321979942
  base_collision: 0.001
barrier:
  delta: 0.329147546733994
base_collision:
  delta: 0.0001
environment:
  cost: true
  obstacles:
  - name: wall
    shape: box
    size: [0.1, 5.0, 2.5]
    position: [0.2, -0.5, 0.5]
    frame: relative
simulation:
  engine: pybullet
  noise: default
recording:
  poses: 200
trajectories:
- name: lateral_long
  line:
    start: [0.0, 0.0, -0.1]
    end: [0.0, -1.5, -0.1]
    speed: 0.05
    ramp_time: 3.0
