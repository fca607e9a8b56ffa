"""Whole closed-loop trials timed, as docs/benchmarks.md reports them (the real-time factors).

    python results/benchmark/trial_speed.py --sim pybullet --repeats 5
    python results/benchmark/trial_speed.py --sim kinematic --trajectory lateral_long --solver slq

Each repeat runs one whole trial of the config (default: the bundled paper experiment's
horizontal_mid with riccati, 41.5 s simulated) after a 2 s warm-up trial that loads the
compiled kernels, and prints its wall time [s] and real-time factor (simulated over wall
time); the last line gives their medians. BLAS runs single-threaded, as in `wbmpc evaluate`.
"""

import argparse
import statistics
import time

from threadpoolctl import threadpool_limits

from wbmpc.evaluation.builders import build_robot
from wbmpc.evaluation.provenance import machine_description
from wbmpc.evaluation.trial import run_trial
from wbmpc.evaluation.yaml_loader import load_config
from wbmpc.resources import configs_dir


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("config", nargs="?", default=str(configs_dir() / "airbrush.yaml"))
    parser.add_argument("--sim", default="pybullet", help="kinematic, pybullet or mujoco")
    parser.add_argument("--trajectory", default=None, help="default: the config's first")
    parser.add_argument("--solver", default="riccati")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    config = load_config(args.config)
    names = [t.name for t in config.trajectories]
    name = args.trajectory or names[0]
    if name not in names:
        parser.error(f"--trajectory {name!r}: the config has {', '.join(names)}")
    trajectory = next(t for t in config.trajectories if t.name == name)
    robot = build_robot(config)
    print(f"{machine_description()}; {config.name}/{name}/{args.solver}, {args.sim} plant")
    walls, factors = [], []
    with threadpool_limits(limits=1, user_api="blas"):
        run_trial(config, trajectory, args.solver, robot=robot, sim=args.sim, until_s=2.0)
        for repeat in range(args.repeats):
            tic = time.perf_counter()
            trial = run_trial(config, trajectory, args.solver, robot=robot, sim=args.sim)
            wall = time.perf_counter() - tic
            walls.append(wall)
            factors.append(trial.sim_time_s / wall)
            print(f"run {repeat + 1}: {wall:.2f} s for {trial.sim_time_s:.1f} s simulated, "
                  f"{factors[-1]:.2f}x real time ({trial.status})", flush=True)
    print(f"median: {statistics.median(walls):.2f} s, {statistics.median(factors):.2f}x real time")


if __name__ == "__main__":
    main()
