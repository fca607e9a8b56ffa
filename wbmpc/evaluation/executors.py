"""Executors: run trial tasks and yield their records as they finish.

- :class:`LocalExecutor`: ``workers`` trials at a time, each in its own forked process, so a
  native crash (a segfaulting backend) becomes one ``crashed`` record and the rest complete;
- :class:`DaskExecutor`: the same tasks on a Dask distributed cluster (``tcp://HOST:PORT``);
  a task whose worker dies repeatedly becomes a ``crashed`` record.
"""

from __future__ import annotations

import dataclasses
import multiprocessing as mp
import os
import signal
from typing import Iterable, Iterator

from .trial_tasks import TrialTask, failed_record, run_task

__all__ = ["LocalExecutor", "DaskExecutor"]


def _child(task: TrialTask, conn) -> None:
    try:
        conn.send(run_task(task))
    finally:
        conn.close()


class LocalExecutor:
    """Runs ``workers`` trials at a time, each in a forked child process.

    A child that dies without a result (a signal such as SIGSEGV, or a non-zero exit) gives a
    ``crashed`` record naming the signal or exit code; the other trials are unaffected.
    """

    def __init__(self, workers: int = 1, gui: bool = False):
        if workers < 1:
            raise ValueError("workers must be at least 1")
        self.workers = workers
        self.gui = gui

    def run(self, tasks: Iterable[TrialTask]) -> Iterator[dict]:
        from multiprocessing.connection import wait

        ctx = mp.get_context("fork")
        pending = list(tasks)
        running: dict = {}  # connection -> (process, task)
        try:
            while pending or running:
                while pending and len(running) < self.workers:
                    task = pending.pop(0)
                    if self.gui:
                        task = dataclasses.replace(task, gui=True)
                    parent, child = ctx.Pipe(duplex=False)
                    proc = ctx.Process(target=_child, args=(task, child), daemon=True)
                    proc.start()
                    child.close()
                    running[parent] = (proc, task)
                for conn in wait(list(running)):
                    proc, task = running.pop(conn)
                    try:
                        record = conn.recv()
                    except (EOFError, OSError):
                        record = None
                    conn.close()
                    proc.join()
                    if record is None:
                        code = proc.exitcode
                        why = (f"killed by signal {signal.Signals(-code).name}" if code and code < 0
                               else f"exited with code {code}")
                        record = failed_record(task, "crashed", f"trial process {why}")
                    yield record
        finally:
            for proc, _ in running.values():
                proc.kill()


class DaskExecutor:
    """Sends the tasks to a Dask distributed scheduler and yields records as they complete."""

    def __init__(self, scheduler: str):
        self.scheduler = scheduler

    def run(self, tasks: Iterable[TrialTask]) -> Iterator[dict]:
        from distributed import Client, as_completed

        tasks = list(tasks)
        with Client(self.scheduler, timeout="30s") as client:
            futures = {client.submit(run_task, t, pure=False, key=f"wbmpc-{t.index}-{os.getpid()}"): t
                       for t in tasks}
            for future in as_completed(futures):
                task = futures[future]
                try:
                    yield future.result()
                except Exception as err:  # a worker died (KilledWorker) or the task was lost
                    yield failed_record(task, "crashed", f"{type(err).__name__}: {err}")
