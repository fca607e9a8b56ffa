"""Small helpers shared by the tests."""

from pathlib import Path

import numpy as np
import pinocchio as pin


def random_configuration(robot, rng, base_tilt=0.2):
    """Random base pose (position, slightly tilted orientation) and arm angles within limits."""
    q = np.empty(robot.nq)
    q[:3] = rng.uniform(-1, 1, 3)
    rpy = np.array([rng.uniform(-base_tilt, base_tilt), rng.uniform(-base_tilt, base_tilt), rng.uniform(-np.pi, np.pi)])
    q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(rpy)).coeffs()
    q[7:] = rng.uniform(robot.arm_q_lower + 0.1, robot.arm_q_upper - 0.1)
    return q


def assert_close_relative(actual, expected, rtol=1e-6, what=""):
    actual, expected = np.asarray(actual), np.asarray(expected)
    scale = max(1.0, float(np.abs(expected).max(initial=0.0)))
    err = float(np.abs(actual - expected).max(initial=0.0)) / scale
    assert err <= rtol, f"{what}: relative error {err:.3g} > {rtol:g}"


def box_stl(path: Path, half=(0.05, 0.05, 0.12)) -> None:
    """An ASCII STL of a box centred at the origin (12 outward-facing triangles)."""
    hx, hy, hz = half
    corners = np.array([[sx * hx, sy * hy, sz * hz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    faces = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    lines = ["solid box"]
    for a, b, c, d in faces:
        for tri in ((a, b, c), (a, c, d)):
            p = corners[list(tri)]
            n = np.cross(p[1] - p[0], p[2] - p[0])
            if np.dot(n, p.mean(0)) < 0:
                p, n = p[::-1], -n
            n = n / np.linalg.norm(n)
            lines += [f"facet normal {n[0]} {n[1]} {n[2]}", " outer loop"]
            lines += [f"  vertex {v[0]} {v[1]} {v[2]}" for v in p]
            lines += [" endloop", "endfacet"]
    lines.append("endsolid box")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")


def arch_obj(path: Path, width=1.0, height=1.0, depth=0.4, leg=0.2, top=0.2) -> None:
    """A Wavefront OBJ of an arch (a concave "n" shape: two legs and a lintel) [m], standing on
    z = 0, the opening under the lintel ``width - 2 leg`` wide and ``height - top`` high,
    extruded along y over ``depth``; outward-facing triangles."""
    w, h = width / 2, height
    outline = [(-w, 0), (-w + leg, 0), (-w + leg, h - top), (w - leg, h - top), (w - leg, 0),
               (w, 0), (w, h), (-w, h)]  # counter-clockwise in (x, z)
    n = len(outline)
    vertices = [(x, y, z) for y in (-depth / 2, depth / 2) for x, z in outline]
    # the two n-gon faces as three convex pieces: left leg, right leg, lintel
    pieces = [(0, 1, 2, 7), (7, 2, 3, 6), (6, 3, 4, 5)]
    faces = []
    for a, b, c, d in pieces:  # front (y = -depth/2) seen from -y is clockwise: reverse
        faces += [(a, c, b), (a, d, c), (a + n, b + n, c + n), (a + n, c + n, d + n)]
    for i in range(n):  # the side walls
        j = (i + 1) % n
        faces += [(i, j, j + n), (i, j + n, i + n)]
    lines = [f"v {x} {y} {z}" for x, y, z in vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    Path(path).write_text("\n".join(lines) + "\n")


# --------------------------------------------------------------------------- a user's cost term
from wbmpc.costs import StateCost  # noqa: E402
from wbmpc.jit import kernel  # noqa: E402


@kernel
def arm_quadratic_kernel(K, X, ee_position, ee_rotation, J_local, J_position, base_position,
                         base_rotation, data, derivatives, grad, hess, values):
    """``data[0] |q_arm|^2`` and its derivatives, in the fixed signature of wbmpc.costs.cost."""
    n = X.shape[1] - 7
    w = data[0]
    for k in range(K):
        acc = 0.0
        for i in range(n):
            q = X[k, 7 + i]
            acc += q * q
            if derivatives:
                col = grad.shape[1] - n + i
                grad[k, col] += 2.0 * w * q
                hess[k, col, col] += 2.0 * w
        values[k] = w * acc


class ArmQuadratic(StateCost):
    """A user's own state term, ``w |q_arm|^2``, without a kernel (numpy only)."""

    name = "arm_quadratic"

    def evaluate(self, Q, kin, times, grad=None, hess=None):
        n = Q.shape[1] - 7
        arm = Q[:len(times), 7:]
        if grad is not None:
            grad[:, -n:] += 2.0 * self.weight * arm
            hess[:, -n:, -n:] += 2.0 * self.weight * np.eye(n)
        return self.weight * np.einsum("ki,ki->k", arm, arm)


class CompiledArmQuadratic(ArmQuadratic):
    """The same term with its own compiled kernel, which a cost sum composes with the others."""

    kernel = arm_quadratic_kernel

    def kernel_data(self, size):
        return np.array([self.weight])
