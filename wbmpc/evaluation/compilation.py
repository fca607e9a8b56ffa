"""Compiling the numba kernels before trials run: once per process tree, timed.

The first run on a machine compiles every kernel (tens of seconds) and numba keeps the result in
its disk cache; later processes load it (about a second). :func:`warm_up` does either in the
current process by running a few MPC updates of a tiny kinematic-plant trial per robot and
solver, so that the trial processes the local executor forks afterwards inherit compiled code
instead of each compiling or loading it again.

On a machine with a second core, a forked helper process runs the same warm-up meanwhile, with
the OCP's cost and linearisation on the reference path
(``wbmpc.jit.use_implementation("reference", parts=["ocp_evaluation"])``). It compiles the Riccati recursion, the
policy, the plant and the trial monitor into the disk cache while the main process compiles the
linearisation, the largest kernel (about half of the time), and the main process then loads
them from the cache instead of compiling them again. The machine code does not depend on which
process compiled it (the same source, types and options), so neither do the trials' results.
The helper is stopped when the main process is done.

Only built-in code runs here, never a QP backend or a plugin (those run in trial processes,
where a native crash costs one record): every solver shares the kernels of the OCP, the Riccati
recursion (the policy's gains), the policy and the plant, which the ``riccati`` solver
exercises; ``slq`` adds its rollouts.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import time
from collections.abc import Iterable

from ..jit import is_compiled, use_implementation
from .builders import build_robot
from .config import ExperimentConfig

__all__ = ["warm_up"]

#: Simulated time [s] of a warm-up trial: a first plan, a few updates and policy steps.
_WARM_UP_S = 0.03


class _Stopped(Exception):
    """Raised in the helper by SIGTERM: an Exception, so that numba's cache writer removes the
    temporary file it may be writing (it cleans up on Exception only)."""


_stopping = False  # the helper's SIGTERM came (numba may wrap _Stopped into its own errors)


def _warm_up_trials(pairs: list[tuple[ExperimentConfig, str]]) -> None:
    """Run one short kinematic trial per (robot, built-in solver) of ``pairs``; failures are
    left to the trials themselves to report."""
    from .trial import run_trial

    seen = set()
    for config, requested in pairs:
        solver = "slq" if requested == "slq" else "riccati"
        if config.needs_inequalities and solver == "riccati":
            config = config.softened()
        if (config.robot, solver) in seen:
            continue
        seen.add((config.robot, solver))
        # the trial monitor's kernels too (coal's self-collision bounds, the scene's broad phase)
        short = config.model_copy(update={"recording": config.recording.model_copy(update={"poses": 2})})
        try:
            run_trial(short, config.trajectories[0], solver, robot=build_robot(config),
                      sim="kinematic", until_s=_WARM_UP_S)
        except Exception:  # noqa: BLE001 - the batch layer: the trial itself will report it
            if _stopping:
                return
            continue


def _helper_main(pairs: list[tuple[ExperimentConfig, str]]) -> None:
    """The helper process: the warm-up without the OCP's evaluation kernels, then exit without
    running the parent's exit handlers (only the disk cache is its output). SIGTERM stops it
    at the next bytecode, by an exception that numba's cache writer cleans up after."""
    def stop(signum, frame):
        global _stopping
        _stopping = True
        raise _Stopped

    try:
        # its output is the disk cache; a stop inside numba's cache callback would print
        # "Exception ignored ..." with a traceback to the user's terminal
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 2)
        signal.signal(signal.SIGTERM, stop)
        with use_implementation("reference", parts=["ocp_evaluation"]):
            _warm_up_trials(pairs)
    finally:
        os._exit(0)


def _cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _start_helper(pairs: list[tuple[ExperimentConfig, str]]):
    """Fork the helper when it can run beside this process: a second core and the fork start
    method. It touches numba, numpy, pinocchio and the disk cache only, none of the locks that
    other threads of this process (a progress bar's, a Dask client's) may hold at the fork."""
    if _cores() < 2 or "fork" not in mp.get_all_start_methods():
        return None
    helper = mp.get_context("fork").Process(target=_helper_main, args=(pairs,), daemon=True)
    helper.start()
    return helper


def _stop_helper(helper) -> None:
    helper.terminate()
    helper.join(10.0)
    if helper.is_alive():
        helper.kill()
        helper.join()


def warm_up(pairs: Iterable[tuple[ExperimentConfig, str]], helper: bool = True) -> float:
    """Compile (or load from the cache) the kernels that trials of ``(config, solver)`` use.

    One warm-up per distinct (robot, built-in solver), with a helper process beside it when
    ``helper`` and the machine allow (module docstring); returns the wall time it took [s] (0
    when the reference implementation is selected, ``WBMPC_COMPILED=0``).
    """
    if not is_compiled():
        return 0.0
    pairs = list(pairs)
    tic = time.perf_counter()
    process = _start_helper(pairs) if helper and pairs else None
    try:
        _warm_up_trials(pairs)
    finally:
        if process is not None:
            _stop_helper(process)
    return time.perf_counter() - tic
