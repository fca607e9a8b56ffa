"""Compiling the numba kernels before trials run: once per process tree, timed.

The first run on a machine compiles every kernel (tens of seconds) and numba keeps the result in
its disk cache; later processes load it (about a second). :func:`warm_up` does either in the
current process by running a few MPC updates of a tiny kinematic-plant trial per robot and
solver, so that the trial processes the local executor forks afterwards inherit compiled code
instead of each compiling or loading it again.

Only built-in code runs here, never a QP backend or a plugin (those run in trial processes,
where a native crash costs one record): every solver shares the kernels of the OCP, the Riccati
recursion (the policy's gains), the policy and the plant, which the ``riccati`` solver
exercises; ``slq`` adds its rollouts.
"""

from __future__ import annotations

import time
from collections.abc import Iterable


from .builders import build_robot, use_compiled
from .config import ExperimentConfig

__all__ = ["warm_up"]

#: Simulated time [s] of a warm-up trial: a first plan, a few updates and policy steps.
_WARM_UP_S = 0.03


def warm_up(pairs: Iterable[tuple[ExperimentConfig, str]]) -> float:
    """Compile (or load from the cache) the kernels that trials of ``(config, solver)`` use.

    One warm-up per distinct (robot, built-in solver); returns the wall time it took [s] (0 when
    the reference implementation is selected, ``WBMPC_COMPILED=0``).
    """
    from .trial import run_trial

    if not use_compiled():
        return 0.0
    tic = time.perf_counter()
    seen = set()
    for config, requested in pairs:
        solver = "slq" if requested == "slq" else "riccati"
        if config.limits.any_hard and solver == "riccati":
            config = config.model_copy(update={"limits": config.limits.model_copy(
                update={"joint_position": "soft", "input": "soft"})})
        if (config.robot, solver) in seen:
            continue
        seen.add((config.robot, solver))
        # the trial monitor's kernels too (coal's self-collision bounds, the scene's broad phase)
        short = config.model_copy(update={"recording": config.recording.model_copy(update={"poses": 2})})
        try:
            run_trial(short, config.trajectories[0], solver, robot=build_robot(config),
                      sim="kinematic", until_s=_WARM_UP_S)
        except Exception:  # noqa: BLE001 - the batch layer: the trial itself will report it
            continue
    return time.perf_counter() - tic
