# The paper's experiment (Pankert & Hutter, Sec. III): an airbrush on the MabiMobile sprays six
# 1.5 m lines on a wall in front of the robot. Each line is commanded relative to the initial
# end-effector pose (x forward towards the wall, y left, z up; metres), with the nozzle held at
# its initial orientation, normal to the wall. 200 poses per line are scored (Table I).
name: airbrush
description: Six 1.5 m airbrush lines on a wall, MabiMobile, paper weights, 2 s horizon.
robot: mabi_mobile
solvers: [riccati, slq]
mpc:
  horizon: 2.0
  steps: 20
  rate_hz: 100
  policy_rate_hz: 250
  twist_frame: world
  max_iterations: 1
weights:
  end_effector: 10.0
  joint_position: 1.0e-3
  joint_velocity: 1.0e-3
  base_collision: 1.0e-3
  input: [1, 1, 1, 1, 1, 1, 1, 1]
barrier:
  delta: 0.1
recording:
  poses: 200
trajectories:
  - name: horizontal_mid
    line: {start: [0.0, 0.75, 0.0], end: [0.0, -0.75, 0.0], speed: 0.1}
  - name: horizontal_low
    line: {start: [0.0, -0.75, -0.25], end: [0.0, 0.75, -0.25], speed: 0.1}
  - name: horizontal_high
    line: {start: [0.0, 0.75, 0.25], end: [0.0, -0.75, 0.25], speed: 0.1}
  - name: diagonal_rising
    line: {start: [0.0, 0.65, -0.375], end: [0.0, -0.65, 0.375], speed: 0.1}
  - name: diagonal_falling
    line: {start: [0.0, -0.65, 0.375], end: [0.0, 0.65, -0.375], speed: 0.1}
  - name: vertical
    line: {start: [0.0, 0.0, -0.75], end: [0.0, 0.0, 0.75], speed: 0.1}
gates:
  mu_pos_m: 0.001
  mu_rot_deg: 0.1
