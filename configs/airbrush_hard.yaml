# The airbrush experiment with hard limits, for comparing QP backends where they can differ.
# Inputs and joint positions are QP inequalities (linearised joint bounds), with the limits the
# authors' OCS2 mobile-manipulator config uses: |v| <= 0.1 m/s, |omega| <= 0.3 rad/s and
# |qdot| <= 0.45 rad/s for every arm joint (the robot's own are 0.5 / 0.5 / URDF). The policy
# clips its output to the input bounds. Three lines, kinematic plant: the paper's horizontal
# stroke at 0.05 m/s, a 1.5 m lateral stroke at 0.15 m/s (faster than the base may drive, so
# the arm must make up the rest and its joint rates saturate), and a 1.5 m vertical stroke
# from 5 cm above the floor, at whose bottom the shoulder joint runs into its position limit. Run it
# with `wbmpc compare configs/airbrush_hard.yaml --solvers all --sim kinematic`.
name: airbrush_hard
description: Airbrush lines with OCS2's hard input limits and hard joint limits, MabiMobile, kinematic plant.
robot: mabi_mobile
initial_arm_configuration: spray_forward
solvers: [piqp-multistage]
mpc:
  horizon: 2.0
  steps: 20
  rate_hz: 100
  policy_rate_hz: 250
  twist_frame: world
  terminal_weight: 50.0
  max_iterations: 1
limits:
  input: hard
  joint_position: hard
  base_linear_velocity: 0.1
  base_angular_velocity: 0.3
  arm_joint_velocity: 0.45
weights:
  end_effector: 10.0
  joint_position: 1.0e-3
  joint_velocity: 1.0e-3
  base_collision: 1.0e-3
  input: [1, 1, 1, 1, 1, 1, 1, 1]
barrier:
  delta: 0.1
base_collision:
  delta: 1.0e-4
environment:
  cost: true
  obstacles:
    - {name: wall, shape: box, size: [0.1, 5.0, 2.5], position: [0.2, -0.5, 0.5], frame: relative}
simulation:
  engine: kinematic
  noise: ideal
  seeds: [0]
recording:
  poses: 200
trajectories:
  - name: horizontal_mid
    line: {start: [0.0, 0.75, 0.0], end: [0.0, -0.75, 0.0], speed: 0.05, ramp_time: 3.0}
  - name: lateral_fast
    line: {start: [0.0, 0.0, -0.1], end: [0.0, -1.5, -0.1], speed: 0.15, ramp_time: 2.0}
  # from 5 cm above the floor: at the bottom the shoulder runs into its lower limit
  - name: vertical_low
    line: {start: [0.0, 0.0, -0.7], end: [0.0, 0.0, 0.8], speed: 0.05, ramp_time: 3.0}
gates:
  mu_pos_m: 0.05
  mu_rot_deg: 1.0
  qp_failures: 0
# the committed results were made without the self-collision term (on by default)
self_collision: null
