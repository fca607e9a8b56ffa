"""An obstacle and a cost term of your own, added from Python.

A 1.2 m stroke to the right (as in ``paper_closed_loop.py``) under a cable tray hung 0.25 m
above the nozzle's line: the environment-collision cost keeps every link of the robot off it
(keeping clear costs some accuracy where the forearm would pass near the tray). A term of our
own makes the base turn less: ``w * omega^2`` on the yaw-rate input.
"""

import numpy as np
import pinocchio as pin

import wbmpc
from wbmpc.sim import TrialMonitor


class YawRate(wbmpc.InputCost):
    """``weight * omega^2``: the base's yaw rate omega [rad/s], weight in [1/(rad/s)^2].

    A cost term gives its values per stage and, when asked, adds its gradient and Gauss-Newton
    Hessian with respect to the input (here exact: the term is quadratic)."""

    name = "yaw_rate"

    def evaluate(self, U, grad=None, hess=None):
        omega = U[:, 1]
        if grad is not None:
            grad[:, 1] += 2.0 * self.weight * omega
            hess[:, 1, 1] += 2.0 * self.weight
        return self.weight * omega**2


robot = wbmpc.load_robot("mabi_mobile", initial_arm_configuration="spray_forward")
q0 = robot.initial_configuration()
nozzle = robot.end_effector_placement(q0).translation
# a 0.1 m x 3 m x 0.05 m tray along the wall, 0.25 m above the nozzle and 0.1 m closer to the
# robot (the base starts at the origin facing +x, the wall ahead of it)
tray = wbmpc.Obstacle("cable tray", "box", (0.1, 3.0, 0.05),
                      pin.SE3(np.eye(3), nozzle + [-0.1, -0.6, 0.25]))
scene = wbmpc.Scene((tray,))
stroke = wbmpc.tasks.line(robot, start=[0, 0.3, 0], end=[0, -0.9, 0], speed=0.05, ramp_time=3.0)
mpc = wbmpc.paper_mpc(robot, stroke, scene=scene, terminal_weight=50.0, base_collision_delta=1e-4)
mpc.costs.add("yaw_rate", YawRate(1.0), weight=1.0)
print(mpc.costs)

monitor = TrialMonitor.for_robot(robot, scene)
log = wbmpc.simulate(mpc, wbmpc.KinematicPlant(robot), monitor=monitor)
start, end, _ = stroke.window()
window = (log.times >= start) & (log.times <= end)
yaw = [np.degrees(2 * np.arctan2(q[5], q[6])) for q in log.true_states]
print(f"{log.status}: mean position error {1e3 * log.position_errors[window].mean():.3f} mm; "
      f"closest to the tray {1e3 * monitor.min_env_clearance:.1f} mm "
      f"({monitor.closest_env_pair}); base turned {max(np.abs(yaw)):.1f} deg at most")
