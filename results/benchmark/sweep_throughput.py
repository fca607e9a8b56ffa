"""Sweep throughput: finished trials per second with 1 and 2 local workers and on a Dask
cluster of 1 and 2 worker processes, the same sweep each time, repeated.

    python results/benchmark/sweep_throughput.py [CONFIG] --repeat 3

Default: configs/sweep_weights.yaml cut to two values per axis (8 points, 16 trials on the
kinematic plant). Each run is a fresh output folder (nothing resumed); the kernels are compiled
once before the first run. Prints one line per run and the median trials/s per executor, and
the speed-up of 2 workers over 1.
"""

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from wbmpc.evaluation.compilation import warm_up
from wbmpc.evaluation.executors import DaskExecutor, LocalExecutor
from wbmpc.evaluation.provenance import machine_description
from wbmpc.evaluation.sweep import run_sweep
from wbmpc.evaluation.sweep_config import SweepAxis
from wbmpc.evaluation.sweep_points import expand
from wbmpc.evaluation.yaml_loader import load_config_file
from wbmpc.resources import configs_dir


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("config", nargs="?", default=str(configs_dir() / "sweep_weights.yaml"))
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--values", type=int, default=2, help="values kept per axis")
    args = parser.parse_args()
    cf = load_config_file(args.config)
    axes = [SweepAxis(path=a.path, values=a.values[: args.values]) for a in cf.config.sweep.axes]
    sweep = cf.config.sweep.model_copy(update={"axes": axes, "keep_motion": "none"})
    points = expand(cf, sweep)
    warm_up((p.config, s) for p in points for s in p.config.solvers)
    trials = sum(len(p.config.trajectories) for p in points)
    print(f"{args.config}: {len(points)} points, {trials} trials; {machine_description()}")
    rates: dict[str, list[float]] = {}
    from distributed import LocalCluster

    for _ in range(args.repeat):
        for label, workers, dask in (("local", 1, False), ("local", 2, False),
                                     ("dask", 1, True), ("dask", 2, True)):
            name = f"{label} x{workers}"
            with tempfile.TemporaryDirectory() as out:
                if dask:
                    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                      dashboard_address=None) as cluster:
                        start = time.perf_counter()
                        run_sweep(sweep, points, str(cf.path), executor=DaskExecutor(cluster.scheduler_address),
                                  out_dir=Path(out))
                        wall = time.perf_counter() - start
                else:
                    start = time.perf_counter()
                    run_sweep(sweep, points, str(cf.path), executor=LocalExecutor(workers), out_dir=Path(out))
                    wall = time.perf_counter() - start
            rates.setdefault(name, []).append(trials / wall)
            print(f"  {name}: {wall:.1f} s, {trials / wall:.3f} trials/s", flush=True)
    print("median trials/s:")
    for name, values in rates.items():
        print(f"  {name}: {statistics.median(values):.3f}")
    for label in ("local", "dask"):
        one, two = statistics.median(rates[f"{label} x1"]), statistics.median(rates[f"{label} x2"])
        print(f"  {label}: 2 workers / 1 worker = {two / one:.2f}")


if __name__ == "__main__":
    main()
