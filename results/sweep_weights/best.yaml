# The best point of the sweep of configs/sweep_weights.yaml: point 18 (weights.end_effector = 100.0, barrier.delta = 0.01, mpc.steps = 10).
# `wbmpc evaluate` runs it as it is.
name: sweep_weights.p0018
description: End-effector weight, joint-barrier delta and horizon stages on two airbrush
  lines.
robot: mabi_mobile
initial_arm_configuration: spray_forward
solvers: [riccati]
mpc:
  horizon: 2.0
  steps: 10
  terminal_weight: 50.0
weights:
  end_effector: 100.0
barrier:
  delta: 0.01
environment:
  cost: true
  obstacles:
  - name: wall
    shape: box
    size: [0.1, 5.0, 2.5]
    position: [0.2, -0.5, 0.5]
    frame: relative
simulation:
  engine: kinematic
recording:
  poses: 200
trajectories:
- name: horizontal_mid
  line:
    start: [0.0, 0.75, 0.0]
    end: [0.0, -0.75, 0.0]
    speed: 0.05
    ramp_time: 3.0
- name: lateral_long
  line:
    start: [0.0, 0.0, -0.1]
    end: [0.0, -1.5, -0.1]
    speed: 0.05
    ramp_time: 3.0
