# configs/obstacles.yaml with environment.cost false: the robot does not know the obstacles, the
# plant and the checks do (PyBullet: the pillar and the counter stop the base, the shelf pushes
# the arm; the trials end with status collision and evaluate exits 3).
name: obstacles_no_cost
description: configs/obstacles.yaml without the environment-collision cost (the obstacles are hit).
robot: mabi_mobile
solvers: [riccati]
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
simulation:
  engine: pybullet
  noise: ideal
  seeds: [0]
recording:
  poses: 100
environment:
  cost: false         # the same scene without the cost: the obstacles are hit
  weight: 1.0e-2
  margin: 0.05        # clearance the barrier keeps [m]
  activation: 0.15    # a robot-obstacle pair enters the cost closer than this [m]
  delta: 0.01
  obstacles:
    # a 10 cm pillar from the floor to 2 m, 30 cm behind the wall plane, half a metre right
    - {name: pillar, shape: cylinder, size: [0.05, 2.0], position: [-0.3, -0.5, -0.2], frame: relative}
    # a 5 cm shelf board over the elbow's path on the left, its underside 3 cm below the elbow's top
    - {name: shelf, shape: box, size: [0.3, 0.2, 0.05], position: [-0.35, 0.4, 0.335], frame: relative}
    # a counter 0.8 m high (the floor is 1.057 m below the nozzle), its front 0.35 m ahead of
    # the base: the base must stop at it and the arm reach over it
    - {name: counter, shape: box, size: [0.6, 1.2, 0.8], position: [0.5, 0.0, -0.657], frame: relative}
trajectories:
  - name: past_the_pillar
    line: {start: [0.0, 0.0, 0.0], end: [0.0, -0.6, 0.0], speed: 0.05, ramp_time: 2.0}
  - name: under_the_shelf
    line: {start: [0.0, 0.0, 0.0], end: [0.0, 0.6, 0.0], speed: 0.05, ramp_time: 2.0}
  # forward over the counter, the nozzle (pointing down) 0.16 m above its top
  - name: over_the_counter
    line: {start: [0.2, 0.0, -0.1], end: [0.7, 0.0, -0.1], speed: 0.05, ramp_time: 2.0}
gates:
  qp_failures: 0
# the joint barrier's delta, as the committed results were made (the default is 1e-4)
base_collision:
  delta: 0.1
# the committed results were made without the self-collision term (on by default)
self_collision: null
