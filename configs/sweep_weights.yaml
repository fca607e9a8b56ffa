# A sweep of the paper's controller on two of its lines, on the kinematic plant:
# end-effector weight x joint-barrier delta x horizon stages (3 x 3 x 3 = 27 points, 54 trials).
# `wbmpc sweep configs/sweep_weights.yaml --workers 2` writes each point's figures
# (points.csv), the best point as a config (best.yaml), the Pareto front of accuracy against
# update time and a sensitivity plot per axis.
name: sweep_weights
description: End-effector weight, joint-barrier delta and horizon stages on two airbrush lines.
robot: mabi_mobile
initial_arm_configuration: spray_forward
solvers: [riccati]
mpc:
  horizon: 2.0
  steps: 20
  terminal_weight: 50.0
weights:
  end_effector: 10.0
barrier:
  delta: 0.1
environment:
  cost: true
  obstacles:
    - {name: wall, shape: box, size: [0.1, 5.0, 2.5], position: [0.2, -0.5, 0.5], frame: relative}
simulation:
  engine: kinematic
recording:
  poses: 200
trajectories:
  - name: horizontal_mid
    line: {start: [0.0, 0.75, 0.0], end: [0.0, -0.75, 0.0], speed: 0.05, ramp_time: 3.0}
  - name: lateral_long
    line: {start: [0.0, 0.0, -0.1], end: [0.0, -1.5, -0.1], speed: 0.05, ramp_time: 3.0}
sweep:
  kind: grid
  axes:
    - path: weights.end_effector
      values: [1.0, 10.0, 100.0]
    - path: barrier.delta
      values: [0.01, 0.1, 1.0]
    - path: mpc.steps
      values: [10, 20, 40]
  objectives: [mu_pos_m]
  # a point counts when all its trials are ok and no link comes within 2 cm of the wall
  constraints: ["status == ok", "min_env_clearance_m >= 0.02"]
  # accuracy against the cost of the update
  pareto: [mu_pos_m, mpc_step_ms_median]
