"""The paper's controller on one airbrush stroke: the MabiMobile, its nozzle at the wall in its
spraying pose, draws a 1.5 m horizontal line to its right at 5 cm/s while base and arm move
together (the MPC at 100 Hz over a 2 s horizon, the affine policy at 250 Hz, kinematic plant)."""

import numpy as np

import wbmpc

robot = wbmpc.load_robot("mabi_mobile", initial_arm_configuration="spray_forward")
# offsets [m] from the initial nozzle position: x forward (towards the wall), y left, z up
stroke = wbmpc.tasks.line(robot, start=[0, 0.75, 0], end=[0, -0.75, 0], speed=0.05, ramp_time=3.0)
# the paper's costs and rates; as configs/airbrush.yaml: a terminal weight of 50 stands in for
# the task beyond the horizon, and the base-collision barrier uses the authors' delta = 1e-4
mpc = wbmpc.paper_mpc(robot, stroke, solver="riccati", terminal_weight=50.0,
                      base_collision_delta=1e-4)
log = wbmpc.simulate(mpc, wbmpc.KinematicPlant(robot))

start, end, scored = stroke.window()  # the constant-speed part of the line
window = (log.times >= start) & (log.times <= end)
print(f"{log.status}: {scored}, mean position error "
      f"{1e3 * log.position_errors[window].mean():.3f} mm, mean rotation error "
      f"{log.rotation_errors[window].mean():.4f} deg, "
      f"median MPC update {np.median(log.result.timings_ms[:, 0]):.2f} ms")
