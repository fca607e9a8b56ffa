# Collision study, tracking weight 100x the paper's, hard collisions.
# The MabiMobile in its spraying pose sprays two 0.6 m lines to the initial end-effector pose:
# x forward, y left, z up; metres) in a scene that makes them hard or impossible to follow without contact: to the right, under a 5 cm board
# whose underside is 0.10 m above the nozzle and which reaches back over the forearm's path; to
# the left, past a pillar just ahead of the base's front-left corner, which the arm would
# sweep through to reach the end of the line. Hard: every
# clearance (obstacles 5 cm, self 2 cm, the end effector off the base footprint) is a QP
# constraint; where a line cannot be followed the trial is blocked, with the pair that held it.
name: collisions_hard_x100
description: Under a board and past a pillar, MabiMobile, tracking weight 100x, hard collision avoidance.
robot: mabi_mobile
initial_arm_configuration: spray_forward
solvers: [hpipm]
mpc:
  horizon: 2.0
  steps: 20
  rate_hz: 100
  policy_rate_hz: 250
  twist_frame: world
  terminal_weight: 50.0
  max_iterations: 1
weights:
  end_effector: 1000.0
  joint_position: 1.0e-3
  joint_velocity: 1.0e-3
  base_collision: 1.0e-3
limits:
  # the velocity limits as bounds too: a plan may not ask the base for more than it can do
  input: hard
  # OCS2's yaw-rate limit: at the MabiMobile's own the PyBullet base, whose drives and
  # castors lag the plan, turned its corner into the pillar at 100x the tracking weight
  base_angular_velocity: 0.3
base_collision:
  constraint: hard
self_collision:
  constraint: hard
simulation:
  engine: pybullet
  noise: ideal
  seeds: [0]
recording:
  poses: 200
environment:
  cost: true
  constraint: hard
  weight: 1.0e-2
  margin: 0.05
  activation: 0.15
  delta: 0.01
  obstacles:
    # 0.5 m deep (x), 0.75 m wide (y), 5 cm thick; its underside 0.10 m above the nozzle,
    # from 0.25 m right of the start to 1.0 m right
    - {name: board, shape: box, size: [0.5, 0.75, 0.05], position: [-0.2, -0.625, 0.125], frame: relative}
    # a 10 cm pillar from the floor to 2 m, just ahead of the base's front-left corner (the
    # base's front face is 0.55 m behind the nozzle, its left side 0.39 m left of it)
    - {name: pillar, shape: cylinder, size: [0.05, 2.0], position: [-0.40, 0.42, -0.2], frame: relative}
trajectories:
  - name: under_the_board
    line: {start: [0.0, 0.0, 0.0], end: [0.0, -0.6, 0.0], speed: 0.05, ramp_time: 2.0}
  - name: past_the_pillar
    line: {start: [0.0, 0.0, 0.0], end: [0.0, 0.6, 0.0], speed: 0.05, ramp_time: 2.0}
gates:
  qp_failures: 0
  allow_blocked: true
