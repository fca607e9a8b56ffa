"""How well a point cloud's distance field measures the solid it was scanned from.

    python results/benchmark/distance_field_accuracy.py [--voxel 0.01] [--noise 0.002]

A cylinder (r 0.1 m, 0.8 m long) and a board (0.6 x 0.4 x 0.05 m) as one cloud of their
surfaces (Gaussian noise), queried at random points 0-25 cm outside them; the error of the
field against coal's exact distance to the primitives [mm] (mean, 95th percentile, largest)
and the angle between the field's gradient and the exact distance's gradient at points 0-1 cm
off the cylinder's side [deg]; the field's build time.
"""

import argparse
import time

import coal
import numpy as np

from wbmpc.model.distance_field import DistanceField


def surface_points(rng, n, noise):
    # a vertical cylinder at the origin and a board 0.4 m beside it
    side = 2 * np.pi * 0.1 * 0.8
    board_area = 2 * (0.6 * 0.4 + 0.6 * 0.05 + 0.4 * 0.05)
    n_cyl = int(n * side / (side + board_area))
    angle = rng.uniform(0, 2 * np.pi, n_cyl)
    cylinder = np.column_stack([0.1 * np.cos(angle), 0.1 * np.sin(angle), rng.uniform(-0.4, 0.4, n_cyl)])
    half = np.array([0.3, 0.2, 0.025])
    m = n - n_cyl
    board = rng.uniform(-half, half, (m, 3))
    areas = np.array([0.4 * 0.05, 0.6 * 0.05, 0.6 * 0.4])
    axis = rng.choice(3, m, p=areas / areas.sum())
    board[np.arange(m), axis] = half[axis] * rng.choice([-1.0, 1.0], m)
    board += [0.0, 0.5, 0.0]
    points = np.concatenate([cylinder, board])
    return points + rng.normal(0, noise, points.shape)


def exact(points):
    """coal's distance from each point to the cylinder (side only: the cloud has no caps) and
    the board, and its gradient by central differences."""
    cylinder, board = coal.Cylinder(0.1, 0.8), coal.Box(0.6, 0.4, 0.05)
    tc, tb = coal.Transform3s(), coal.Transform3s(np.eye(3), np.array([0.0, 0.5, 0.0]))
    probe = coal.Sphere(1e-9)

    def d(p):
        tp = coal.Transform3s(np.eye(3), p)
        return min(coal.distance(probe, tp, shape, t, coal.DistanceRequest(), coal.DistanceResult())
                   for shape, t in ((cylinder, tc), (board, tb)))

    values = np.array([d(p) for p in points])
    eps = 1e-5
    grad = np.array([[(d(p + eps * e) - d(p - eps * e)) / (2 * eps) for e in np.eye(3)] for p in points])
    return values, grad


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--voxel", type=float, default=0.01)
    parser.add_argument("--noise", type=float, default=0.002)
    parser.add_argument("--points", type=int, default=100_000)
    parser.add_argument("--queries", type=int, default=2000)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    cloud = surface_points(rng, args.points, args.noise)
    tic = time.perf_counter()
    field = DistanceField(cloud, args.voxel, 0.5)
    build = time.perf_counter() - tic
    # random points within 25 cm of the solids, outside them, away from the cylinder's ends
    queries = []
    while len(queries) < args.queries:
        p = rng.uniform([-0.4, -0.35, -0.35], [0.6, 1.0, 0.35], (4 * args.queries, 3))
        d, _ = exact(p[:200])
        queries += [q for q, di in zip(p[:200], d) if 0.0 < di < 0.25]
    queries = np.array(queries[: args.queries])
    close = []  # and as many within 1 cm, for the gradient
    while len(close) < args.queries // 4:
        p = rng.uniform([-0.4, -0.35, -0.35], [0.6, 1.0, 0.35], (20000, 3))
        p = p[np.abs(np.linalg.norm(p[:, :2], axis=1) - 0.1) < 0.012]  # by the cylinder's side
        d, _ = exact(p[:200])
        close += [q for q, di in zip(p[:200], d) if 0.0 < di < 0.01]
    queries = np.concatenate([queries, np.array(close[: args.queries // 4])])
    true, true_grad = exact(queries)
    value, grad = field.query(queries)
    error = np.abs(value - true) * 1e3
    near = true < 0.01
    cos = np.einsum("ij,ij->i", grad[near], true_grad[near]) / (
        np.linalg.norm(grad[near], axis=1) * np.linalg.norm(true_grad[near], axis=1))
    angle = np.degrees(np.arccos(np.clip(cos, -1, 1)))
    angle = angle[np.isfinite(angle)]  # a zero gradient (a flat cell) has no direction
    print(f"voxel {args.voxel} m, noise {args.noise} m, {len(cloud)} points, build {build:.2f} s")
    far = slice(0, args.queries)
    error_all, error = error, error[far]
    print(f"error [mm] over {args.queries} points 0-25 cm out: mean {error.mean():.2f}, "
          f"p95 {np.percentile(error, 95):.2f}, max {error.max():.2f}; "
          f"{(error > args.voxel * 1e3 / 2 + 2 * args.noise * 1e3).mean() * 100:.1f} % beyond half a voxel "
          f"plus twice the noise; signed mean {(value - true)[far].mean() * 1e3:+.2f}")
    print(f"gradient within 1 cm ({near.sum()} points): angle to the normal median "
          f"{np.median(angle):.1f} deg, p95 {np.percentile(angle, 95):.1f}, max {angle.max():.1f}")


if __name__ == "__main__":
    main()
