# Optuna tunes the paper's weights on lateral_long, the line beyond the arm's reach (the base
# turns and drives along the wall), in PyBullet: 30 points chosen by TPE, each a full trial.
# `wbmpc sweep configs/tune_lateral.yaml --workers 2` (needs `pip install 'wbmpc[tune]'`);
# --resume continues the study in OUT/study.db. The best point is written as best.yaml.
name: tune_lateral
description: TPE on the weights of eq. (4) for lateral_long, PyBullet plant.
robot: mabi_mobile
initial_arm_configuration: spray_forward
solvers: [riccati]
mpc:
  horizon: 2.0
  steps: 20
  terminal_weight: 50.0
weights:
  end_effector: 10.0
  joint_position: 1.0e-3
  joint_velocity: 1.0e-3
  base_collision: 1.0e-3
barrier:
  delta: 0.1
base_collision:
  delta: 1.0e-4
environment:
  cost: true
  obstacles:
    - {name: wall, shape: box, size: [0.1, 5.0, 2.5], position: [0.2, -0.5, 0.5], frame: relative}
simulation:
  engine: pybullet
  noise: default
recording:
  poses: 200
trajectories:
  - name: lateral_long
    line: {start: [0.0, 0.0, -0.1], end: [0.0, -1.5, -0.1], speed: 0.05, ramp_time: 3.0}
sweep:
  kind: tune
  trials: 30
  seed: 0
  axes:
    - {path: weights.end_effector, low: 1.0, high: 100.0, log: true}
    - {path: weights.joint_velocity, low: 1.0e-4, high: 1.0e-1, log: true}
    - {path: mpc.terminal_weight, low: 1.0, high: 200.0, log: true}
    - {path: barrier.delta, low: 0.01, high: 1.0, log: true}
  objectives: [mu_pos_m]
  constraints: ["status == ok", "min_env_clearance_m >= 0.02"]
