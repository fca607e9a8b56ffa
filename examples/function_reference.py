"""A reference written as a Python function of time: the nozzle draws a wave on the wall.

Any function ``f(t) -> pose`` is a reference (a ``pinocchio.SE3``, a 4x4 matrix, or a pair of
position and rotation matrix or quaternion); the MPC samples it at its nodes every update.
"""

import numpy as np
import pinocchio as pin

import wbmpc
from wbmpc.tasks import smooth_speed_profile

robot = wbmpc.load_robot("mabi_mobile", initial_arm_configuration="spray_forward")
start = robot.end_effector_placement(robot.initial_configuration())
LENGTH, SPEED, RAMP = 0.6, 0.05, 2.0        # [m], [m/s], [s]
AMPLITUDE, WAVELENGTH = 0.03, 0.3           # [m]


def wave(t: float) -> pin.SE3:
    """0.6 m to the robot's right (world -y: the base starts at the origin facing +x), the
    height a sine of the distance travelled; speed ramps at both ends, the nozzle's
    orientation held."""
    s = float(smooth_speed_profile(t, LENGTH, SPEED, RAMP))
    offset = np.array([0.0, -s, AMPLITUDE * np.sin(2 * np.pi * s / WAVELENGTH)])
    return pin.SE3(start.rotation, start.translation + offset)


duration = LENGTH / SPEED + RAMP + 1.0      # the stroke and a second at its end [s]
mpc = wbmpc.paper_mpc(robot, wave, terminal_weight=50.0, base_collision_delta=1e-4)
# the wave accelerates the nozzle all the time: weigh the tracking 10x the paper's lambda_0
mpc.costs["end_effector"].weight = 100.0
log = wbmpc.simulate(mpc, wbmpc.KinematicPlant(robot), duration=duration)
print(f"{log.status}: {len(log.times)} poses over {duration:g} s, mean position error "
      f"{1e3 * log.position_errors.mean():.3f} mm, max {1e3 * log.position_errors.max():.3f} mm, "
      f"mean rotation error {log.rotation_errors.mean():.4f} deg")
