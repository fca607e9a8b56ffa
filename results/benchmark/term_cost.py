"""What one config section costs per MPC update: the update with and without it, interleaved.

    python results/benchmark/term_cost.py [CONFIG] --without self_collision --updates 400
    python results/benchmark/term_cost.py CONFIG --soften --solver hpipm

Builds the config's controller twice, as it is and with the named top-level section set to
null (``self_collision``, ``environment``) or, with ``--soften``, with its hard collision
constraints made soft (the relaxed-barrier costs; the limits as they are), drives both along the same closed loop (the
kinematic plant, the config's first trajectory) and times their updates alternately in one
process, so that both see the same machine state; prints the medians [ms] and their
difference. ``--solver`` picks the solver (default: the config's first).
"""

import argparse
import statistics
import time

import numpy as np
from threadpoolctl import threadpool_limits

from wbmpc.evaluation.builders import (build_controller, build_plant, build_reference,
                                       build_robot, build_scene)
from wbmpc.evaluation.provenance import machine_description
from wbmpc.evaluation.yaml_loader import load_config
from wbmpc.resources import configs_dir


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("config", nargs="?", default=str(configs_dir() / "airbrush.yaml"))
    what = parser.add_mutually_exclusive_group(required=True)
    what.add_argument("--without", help="the top-level section to set to null")
    what.add_argument("--soften", action="store_true",
                      help="compare with the hard collision constraints made soft")
    parser.add_argument("--solver", default=None)
    parser.add_argument("--updates", type=int, default=400)
    parser.add_argument("--skip", type=float, default=4.0, help="simulated seconds before timing")
    parser.add_argument("--trajectory", default=None, help="the trajectory (default: the first)")
    args = parser.parse_args()
    config = load_config(args.config)
    if args.soften:
        if not config.hard_constraints:
            parser.error("--soften: the config has no hard collision constraints")
        label = "hard constraints"
        variants = {"with": config, "without": config.softened(limits=False)}
    else:
        if args.without not in type(config).model_fields:
            parser.error(f"--without {args.without!r}: not a section of the config")
        label = args.without
        variants = {"with": config, "without": config.model_copy(update={args.without: None})}
    solver = args.solver or config.solvers[0]
    names = [t.name for t in config.trajectories]
    if args.trajectory is not None and args.trajectory not in names:
        parser.error(f"--trajectory {args.trajectory!r}: valid trajectories: {', '.join(names)}")
    trajectory = config.trajectories[names.index(args.trajectory) if args.trajectory else 0]
    robot = build_robot(config)
    print(f"{machine_description()}; {config.name}/{trajectory.name}/{solver}, "
          f"{args.updates} updates each, interleaved")
    loops = {}
    for name, variant in variants.items():
        plant = build_plant(variant, robot, "kinematic", 0)
        x0 = plant.reset(robot.initial_configuration())
        scene = build_scene(variant, robot, x0)
        reference = build_reference(trajectory, robot, x0)
        controller = build_controller(variant, robot, reference, solver, scene)
        controller.reset(0.0, x0)
        loops[name] = (plant, controller, controller.affine_policy(controller.plan))
    period = 1.0 / config.mpc.rate_hz
    times = {name: [] for name in loops}
    with threadpool_limits(limits=1, user_api="blas"):
        for step in range(1, int(args.skip / period) + args.updates + 1):
            t = step * period
            for name, (plant, controller, policy) in loops.items():
                plant.advance_to(int(round(t * 1e6)))
                x = plant.measured_state()
                tic = time.perf_counter()
                plan = controller.update(t, x)
                elapsed = time.perf_counter() - tic
                policy.plan = plan
                plant.command(policy(t, x))
                if t >= args.skip:
                    times[name].append(elapsed * 1e3)
    medians = {name: statistics.median(v) for name, v in times.items()}
    for name, value in medians.items():
        print(f"{name} {label}: {value:.3f} ms (p95 {np.percentile(times[name], 95):.3f})")
    print(f"difference: {medians['with'] - medians['without']:.3f} ms per update")


if __name__ == "__main__":
    main()
