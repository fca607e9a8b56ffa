# The paper's experiment (Pankert & Hutter, Sec. III): an airbrush on the MabiMobile sprays six
# 1.5 m lines on a wall in front of the robot. The arm starts in its spraying pose
# (`spray_forward` in robots/mabi_mobile/robot.yaml): the nozzle (tool z) along the wall's inward
# normal, the tip 0.15 m in front of the wall. Each line is commanded relative to the initial
# end-effector pose (x forward towards the wall, y left, z up; metres) in the plane 0.15 m in
# front of the wall, with the nozzle held at its initial orientation, normal to the wall.
# 200 poses per line are scored (Table I).
name: airbrush_hardware
description: The paper's experiment on the MabiMobile as built - servo lag, calibration, compliance, base drive and T265 localisation (robots/mabi_mobile/hardware.yaml).
robot: mabi_mobile
initial_arm_configuration: spray_forward
solvers: [riccati]
mpc:
  horizon: 2.0
  steps: 20
  rate_hz: 100
  policy_rate_hz: 250
  twist_frame: world
  # The paper integrates the cost up to T with no terminal term. A weight of 50 on the last
  # node (50 * dt of cost-to-go, dt = 0.1 s) stands in for the task beyond the horizon and
  # removes the lag a free horizon end causes (1.1 mm at 0.05 m/s with weight 1).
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
base_collision:
  # The paper's delta = 0.1 is for the joint limits; the authors' code uses 1e-4 for base
  # avoidance, which keeps the arm off the base at the paper's weight (docs/design.md).
  delta: 1.0e-4
environment:
  # The wall: a 10 cm board, 5 m wide and 2.5 m tall, its face 0.15 m beyond the nozzle's tip
  # (the tip starts 0.75 m above the floor). Every arm link and the base body keep off it through
  # the environment-collision cost; it is a static body in PyBullet and MuJoCo.
  cost: true
  obstacles:
    - {name: wall, shape: box, size: [0.1, 5.0, 2.5], position: [0.2, -0.5, 0.5], frame: relative}
simulation:
  # Physics (PyBullet, 1 kHz): the base driven through its wheels on sprung castors (it pitches
  # by about a degree as the arm moves), the arm velocity-controlled with effort limits, and
  # the MPC fed a tracking-camera-like estimate (noise, drift, latency; wbmpc.estimation).
  # `wbmpc evaluate --sim kinematic` runs the same trials on the MPC's own model instead.
  engine: pybullet
  seeds: [0, 1, 2, 3, 4]
recording:
  poses: 200
trajectories:
  # Speeds ramp up and down on a 3 s run-up outside each scored line (the painter starts the
  # stroke before opening the airbrush). 1.5 m at 0.05 m/s: 30 s of spraying per line.
  - name: horizontal_mid
    line: {start: [0.0, 0.75, 0.0], end: [0.0, -0.75, 0.0], speed: 0.05, ramp_time: 3.0}
  - name: horizontal_low
    line: {start: [0.0, -0.75, -0.3], end: [0.0, 0.75, -0.3], speed: 0.05, ramp_time: 3.0}
  - name: horizontal_high
    line: {start: [0.0, 0.75, 0.15], end: [0.0, -0.75, 0.15], speed: 0.05, ramp_time: 3.0}
  - name: diagonal_rising
    line: {start: [0.0, 0.68065, -0.45], end: [0.0, -0.68065, 0.18], speed: 0.05, ramp_time: 3.0}
  # Straight up from 0.2 m to 1.7 m above the floor through the nozzle's starting point (from
  # 0.3 m to 1.8 m the top end is at the arm's reach: 13 mm off in PyBullet, 0.16 m in MuJoCo).
  - name: vertical
    line: {start: [0.0, 0.0, -0.55], end: [0.0, 0.0, 0.95], speed: 0.05, ramp_time: 3.0}
  # Beyond the arm's reach from a standing base: the base has to turn and drive along the wall.
  - name: lateral_long
    line: {start: [0.0, 0.0, -0.1], end: [0.0, -1.5, -0.1], speed: 0.05, ramp_time: 3.0}
# The robot as built: every error source of its hardware profile (docs/hardware.md), sampled
# per seed where it is a calibration. The paper's Table I is what this should predict.
hardware:
  profile: robot
gates:
  mu_pos_m: 0.05
  mu_rot_deg: 5.0
  qp_failures: 0
# the committed results were made without the self-collision term (on by default)
self_collision: null
