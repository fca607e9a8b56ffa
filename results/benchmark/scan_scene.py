"""A scanned scene against its primitives: configs/obstacles.yaml with its pillar, shelf and
counter replaced by one point cloud of their surfaces (a sensor's scan: points uniform on the
faces, Gaussian noise), the same trajectory in each plant, wall time per trial.

    python results/benchmark/scan_scene.py --voxel 0.02 --noise 0.002 --trajectory past_the_pillar
        [--sims pybullet,mujoco] [--repeat 1]

Writes the cloud and the two configs to a temporary folder and runs `wbmpc evaluate` on each
(one trial, one worker), printing the wall time of each trial (its record's wall_time_s), its
occupied voxels and its accuracy.
"""

import argparse
import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import yaml

from wbmpc.evaluation.provenance import machine_description
from wbmpc.resources import configs_dir


def box_surface(size, centre, n, rng):
    half = np.asarray(size) / 2
    areas = np.array([size[1] * size[2], size[0] * size[2], size[0] * size[1]]) * 2
    axis = rng.choice(3, size=n, p=areas / areas.sum())
    points = rng.uniform(-half, half, (n, 3))
    points[np.arange(n), axis] = half[axis] * rng.choice([-1.0, 1.0], n)
    return points + centre


def cylinder_surface(radius, length, centre, n, rng):
    side = 2 * math.pi * radius * length
    caps = 2 * math.pi * radius ** 2
    on_side = rng.random(n) < side / (side + caps)
    angle = rng.uniform(0, 2 * math.pi, n)
    r = np.where(on_side, radius, radius * np.sqrt(rng.random(n)))
    z = np.where(on_side, rng.uniform(-length / 2, length / 2, n), rng.choice([-1, 1], n) * length / 2)
    return np.column_stack([r * np.cos(angle), r * np.sin(angle), z]) + centre


def scan_of(obstacles, density, noise, rng) -> np.ndarray:
    """Points on every obstacle's surface (``density`` per m², noise [m]), in their frame."""
    parts = []
    for o in obstacles:
        s, c = o["size"], np.asarray(o["position"], dtype=float)
        if o["shape"] == "box":
            area = 2 * (s[0] * s[1] + s[1] * s[2] + s[0] * s[2])
            parts.append(box_surface(s, c, int(area * density), rng))
        elif o["shape"] == "cylinder":
            area = 2 * math.pi * s[0] * s[1] + 2 * math.pi * s[0] ** 2
            parts.append(cylinder_surface(s[0], s[1], c, int(area * density), rng))
        else:
            raise ValueError(f"no scan of a {o['shape']}")
    points = np.concatenate(parts)
    return points + rng.normal(0.0, noise, points.shape)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--voxel", type=float, default=0.02)
    parser.add_argument("--noise", type=float, default=0.002)
    parser.add_argument("--density", type=float, default=40_000.0, help="points per m²")
    parser.add_argument("--trajectory", default="past_the_pillar")
    parser.add_argument("--sims", default="pybullet,mujoco")
    parser.add_argument("--repeat", type=int, default=1)
    args = parser.parse_args()
    base = yaml.safe_load((configs_dir() / "obstacles.yaml").read_text())
    base["trajectories"] = [t for t in base["trajectories"] if t["name"] == args.trajectory]
    rng = np.random.default_rng(0)
    folder = Path(tempfile.mkdtemp(prefix="scan_scene_"))
    points = scan_of(base["environment"]["obstacles"], args.density, args.noise, rng)
    np.savez(folder / "scan.npz", points=points)
    primitives = dict(base, name="primitives")
    scan = dict(base, name="scan", environment=dict(base["environment"], obstacles=[
        {"name": "scan", "shape": "points", "file": str(folder / "scan.npz"), "voxel": args.voxel,
         "position": [0.0, 0.0, 0.0], "frame": "relative"}]))
    print(f"{len(points)} points, voxel {args.voxel} m, noise {args.noise} m; {machine_description()}")
    for config in (primitives, scan):
        (folder / f"{config['name']}.yaml").write_text(yaml.safe_dump(config, sort_keys=False))
    for sim in args.sims.split(","):
        for _ in range(args.repeat):
            for name in ("primitives", "scan"):
                out = folder / f"out_{name}_{sim}"
                result = subprocess.run([sys.executable, "-m", "wbmpc.cli", "evaluate",
                                         str(folder / f"{name}.yaml"), "--sim", sim, "--out", str(out),
                                         "--no-plots"], capture_output=True, text=True)
                records = [json.loads(line) for line in (out / "trials.jsonl").read_text().splitlines()] \
                    if (out / "trials.jsonl").exists() else []
                if not records:
                    print(f"  {sim} {name}: no record (exit {result.returncode}): {result.stderr[-400:]}")
                    continue
                r = records[0]
                print(f"  {sim} {name}: {r['wall_time_s']:.1f} s wall for {r['sim_time_s']:.1f} s simulated, "
                      f"status {r['status']}, mu_pos {r['mu_pos_m'] * 1e3:.2f} mm, min env clearance "
                      f"{r.get('min_env_clearance_m', float('nan')) * 1e3:.1f} mm", flush=True)


if __name__ == "__main__":
    main()
