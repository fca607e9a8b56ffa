"""The ``wbmpc`` command line. It only parses arguments and hands off to library functions.

Exit codes (every command): 0 success; 1 a gate failed or a figure regressed against the
baseline; 2 bad input (the message names the file, line, column and field), or the output
folder is in use by another run; 3 some trials failed, crashed, collided or degraded (the
others are kept); 4 writing the outputs failed mid-run (the records written before are kept);
130 / 143 interrupted by SIGINT / SIGTERM (finished trials kept, a partial report written;
``--resume`` completes the run).
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import sys
from importlib import import_module
from pathlib import Path

import click

from .errors import ConfigError, OutputBusyError, OutputError, WbmpcError
from .evaluation.config import RegressionConfig
from .evaluation.config_checks import validate_config_file
from .evaluation.provenance import display_path, machine_description, provenance
from .evaluation.wording import counted
from .evaluation.yaml_loader import load_config_file
from .resources import default_config_path
from .sim import PLANT_NAMES
from .solvers import check_solver, registered_solvers, solver_entry


def _lazy(module: str, name: str):
    """``wbmpc.evaluation.<module>.<name>``, imported at its first call: the batch tool's
    runners, records and reports (pandas and all) load on the way into a command, so that
    ``--help`` and the refusal of a file that does not load cost the library's import alone."""
    def call(*args, **kwargs):
        return getattr(import_module(f"wbmpc.evaluation.{module}"), name)(*args, **kwargs)
    call.__name__ = name
    return call


diff_tables, read_table = _lazy("baseline", "diff_tables"), _lazy("baseline", "read_table")
tolerances_beside = _lazy("baseline", "tolerances_beside")
bench_table, run_benchmarks = _lazy("bench", "bench_table"), _lazy("bench", "run_benchmarks")
write_ci_outputs = _lazy("ci_outputs", "write_ci_outputs")
run_compare, run_evaluation = _lazy("evaluate", "compare"), _lazy("evaluate", "evaluate")
EvaluationResult, outcome = _lazy("evaluate", "EvaluationResult"), _lazy("evaluate", "outcome")
on_sigterm, run_notes = _lazy("evaluate", "on_sigterm"), _lazy("evaluate", "run_notes")
table_from_records = _lazy("evaluate", "table_from_records")
write_compare_outputs = _lazy("evaluate", "write_compare_outputs")
DaskExecutor, LocalExecutor = _lazy("executors", "DaskExecutor"), _lazy("executors", "LocalExecutor")
OutputFolderLock = _lazy("record_store", "OutputFolderLock")
write_text_atomic = _lazy("record_store", "write_text_atomic")
rebuild_report, write_outputs = _lazy("report", "rebuild_report"), _lazy("report", "write_outputs")
make_tasks = _lazy("trial_tasks", "make_tasks")


def _signal_exit_code(interrupted: str) -> int:
    """The exit code of a run interrupted by ``interrupted`` (130 SIGINT, 143 SIGTERM)."""
    from .evaluation.evaluate import SIGNAL_EXIT_CODES

    return SIGNAL_EXIT_CODES.get(interrupted, 130)


EXIT_OK, EXIT_GATE, EXIT_INPUT, EXIT_TRIALS, EXIT_OUTPUT = 0, 1, 2, 3, 4


def _fail_input(messages: list[str] | str) -> None:
    for message in [messages] if isinstance(messages, str) else messages:
        click.echo(f"error: {message}", err=True)
    sys.exit(EXIT_INPUT)


def _load_all(paths, solvers=None, check_models=True, sim=None):
    """Load and validate every config (``sim``: the --sim override of the plant); exit 2
    listing every problem of every file. ``solvers``: the solvers that will run (None: the
    configs' own ``solvers:``; empty: none checked here)."""
    loaded, problems = [], []
    for path in paths:
        try:
            cf = load_config_file(path)
            if check_models:
                validate_config_file(cf, None if solvers is None else list(solvers), sim=sim)
            loaded.append(cf)
        except ConfigError as err:
            problems += [f"{loc}: {msg}" if loc else msg for loc, msg in err.issues]
        except WbmpcError as err:
            problems.append(f"{path}: {err}")
    if problems:
        _fail_input(problems)
    return loaded


def _refuse_sweep_folder(out_dir: Path, command: str) -> None:
    """A sweep's folder holds one slim record per trial; its kept points are evaluate folders."""
    if not (out_dir / "sweep.json").is_file():
        return
    kept = sorted(p.name for p in (out_dir / "points").iterdir()) if (out_dir / "points").is_dir() else []
    where = (f"the kept points' folders are: {', '.join(f'{out_dir}/points/{k}' for k in kept)}"
             if kept else "it kept no point's time series (keep_motion: none)")
    hint = ("`wbmpc sweep CONFIG --resume --out DIR` rewrites a sweep's report from its recorded "
            "trials without running any" if command == "report" else
            "a sweep keeps the time series and motion of its best point and Pareto front only")
    _fail_input(f"{out_dir}: the output of wbmpc sweep (sweep.json), not of evaluate: {hint}; "
                f"`wbmpc {command}` takes a kept point's folder ({where})")


def _refuse_sweeps(loaded) -> None:
    """evaluate and compare run one config each; a sweep config is for `wbmpc sweep`."""
    for cf in loaded:
        if cf.config.sweep is not None:
            _fail_input(f"{cf.location(('sweep',))}: this config is a sweep of "
                        f"{cf.config.sweep.kind} kind; run it with `wbmpc sweep {cf.path}` "
                        "(or remove its sweep: section to evaluate the config itself)")


def _prepare_out_dir(out_dir: Path) -> None:
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        _fail_input(f"{out_dir}: --out: cannot create the output folder: {err.strerror or err}")
    if not os.access(out_dir, os.W_OK | os.X_OK):
        _fail_input(f"{out_dir}: --out: the output folder is not writable")


def _default_paths(configs):
    return list(configs) or [default_config_path()]


class _Progress:
    """A progress bar with ETA on a terminal; one plain line per finished trial otherwise."""
    def __init__(self, total: int, label: str):
        self.total, self.bar, self.task = total, None, None
        if sys.stderr.isatty() and total:
            from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                                       TimeElapsedColumn, TimeRemainingColumn)
            self.bar = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                                TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(),
                                transient=True)
            self.task = self.bar.add_task(label, total=total)
            self.bar.start()

    def __call__(self, record: dict, done: int, total: int) -> None:
        line = (f"[{done}/{total}] {record['config']}/{record['trajectory']}/{record['solver']}"
                f"/seed {record['seed']}: {record['status']}")
        if record.get("mu_pos_m") == record.get("mu_pos_m"):  # not NaN
            line += f", mu_pos {record['mu_pos_m']:.3g} m, mu_rot {record['mu_rot_deg']:.3g} deg"
        if self.bar is not None:
            self.bar.update(self.task, completed=done)
            if record["status"] != "ok":
                self.bar.console.print(line)
        else:
            click.echo(line, err=True)

    def close(self):
        if self.bar is not None:
            self.bar.stop()


def _solver_names(arg: str, needs_inequalities: bool, needs_constraints: bool = False) -> list[str]:
    """``all`` (every usable solver that fits the configs) or a comma-separated list."""
    if arg == "all":
        return [e.name for e in registered_solvers()
                if e.usable and (e.inequalities or not needs_inequalities)
                and (e.constraints or not needs_constraints)]
    return [s.strip() for s in arg.split(",") if s.strip()]


def _check_gui(gui: bool, workers: int, executor: str) -> None:
    from .sim.pybullet_plant import gui_available

    if not gui:
        return
    if not gui_available():
        _fail_input("--gui: no display (DISPLAY is not set); PyBullet's GUI would end the "
                    "process. Run without --gui (DIRECT mode).")
    if workers != 1 or executor != "local":
        _fail_input("--gui: only with --workers 1 and the local executor")


def _executor(executor: str, workers: int, scheduler: str | None, gui: bool = False):

    if executor == "dask":
        if not scheduler:
            _fail_input("--executor dask needs --scheduler tcp://HOST:PORT")
        return DaskExecutor(scheduler)
    if scheduler:
        _fail_input("--scheduler is only used with --executor dask")
    return LocalExecutor(workers, gui=gui)


@click.group()
@click.version_option(package_name="wbmpc")
@click.option("--verbose", is_flag=True,
              help="Show the physics engines' own console output too (PyBullet's build time and "
                   "URDF importer warnings), in this process and its workers.")
def main(verbose: bool) -> None:
    """Whole-body kinematic MPC of mobile manipulators: batch evaluation (Pankert & Hutter).

    Start with `wbmpc evaluate` (the bundled paper experiment), `wbmpc solvers` (the QP
    backends usable here) or `wbmpc validate CONFIG`.
    """
    if verbose:
        os.environ["WBMPC_VERBOSE"] = "1"


_run_options = [
    click.option("--sim", type=click.Choice(PLANT_NAMES), default=None,
                 help="Plant of the closed-loop trials [default: each config's simulation.engine]."),
    click.option("--out", "out_dir", type=click.Path(path_type=Path), default=Path("out"),
                 show_default=True, help="Output folder."),
    click.option("--workers", type=click.IntRange(min=1), default=1, show_default=True,
                 help="Trials run in parallel (local executor), each in its own process."),
    click.option("--resume", is_flag=True,
                 help="Reuse the trials already recorded in OUT/trials.jsonl (same trajectory, "
                      "solver, seed, plant and every setting that can change them) and run only "
                      "the missing ones; other recorded trials stay in the file."),
    click.option("--executor", type=click.Choice(["local", "dask"]), default="local", show_default=True,
                 help="Where trials run: local processes, or a Dask distributed cluster."),
    click.option("--scheduler", default=None, help="Dask scheduler address, e.g. tcp://127.0.0.1:8786."),
    click.option("--plots/--no-plots", default=True, show_default=True, help="Write OUT/plots/*.png."),
    click.option("--gui", is_flag=True,
                 help="Show the PyBullet window (needs a display; with --workers 1 only)."),
]


def _with_run_options(func):
    for option in reversed(_run_options):
        func = option(func)
    return func


_ci_options = [
    click.option("--baseline", type=click.Path(path_type=Path), default=None,
                 help="Compare Table I with a baseline run (its folder or table1.csv): every "
                      "figure against the config's gates.regression tolerances; a regression "
                      "exits 1."),
    click.option("--junit", "junit_file", type=click.Path(path_type=Path, dir_okay=False), default=None,
                 help="Write JUnit XML: a test case per trial, gate and row against the baseline."),
    click.option("--summary", "summary_file", type=click.Path(path_type=Path, dir_okay=False),
                 default=None, help="Write a Markdown summary (Table I with the changes against "
                                    "the baseline), e.g. to $GITHUB_STEP_SUMMARY."),
    click.option("--timing-json", "timing_file", type=click.Path(path_type=Path, dir_okay=False),
                 default=None, help="Write the MPC timings as a 'smaller is better' benchmark list "
                                    "({name, unit, value}) for benchmark-history tools."),
]


def _with_ci_options(func):
    for option in reversed(_ci_options):
        func = option(func)
    return func


@contextlib.contextmanager
def _run_guard(out_dir: Path):
    """The output folder locked for this run, SIGTERM stopping it as Ctrl-C does, and failures of
    the outputs turned into exit codes (2: folder in use, 4: a failing write)."""
    previous = signal.signal(signal.SIGTERM, on_sigterm)
    previous_int = signal.signal(signal.SIGINT, on_sigterm)
    try:
        with OutputFolderLock(out_dir):
            yield
    except OutputBusyError as err:
        _fail_input(str(err))
    except OutputError as err:
        click.echo(f"error: {err}", err=True)
        sys.exit(EXIT_OUTPUT)
    except OSError as err:  # a failing write of a report, a plot, the lock file
        click.echo(f"error: {OutputError(getattr(err, 'filename', None) or out_dir, err)}", err=True)
        sys.exit(EXIT_OUTPUT)
    finally:
        signal.signal(signal.SIGTERM, previous)
        signal.signal(signal.SIGINT, previous_int)


def _read_baseline(baseline: Path | None):
    if baseline is None:
        return None
    try:
        return read_table(baseline)
    except ConfigError as err:
        _fail_input([f"--baseline: {loc}: {msg}" for loc, msg in err.issues])


@main.command()
@click.argument("configs", nargs=-1, type=click.Path(path_type=Path))
@click.option("--solver", "solvers", multiple=True,
              help="Solver to run (repeatable); default: each config's `solvers` list.")
@_with_run_options
@_with_ci_options
def evaluate(configs, solvers, sim, out_dir, workers, resume, executor, scheduler, plots, gui,
             baseline, junit_file, summary_file, timing_file):
    """Run every trajectory x solver x seed of CONFIGS and write a Table I report.

    Without CONFIGS, runs the bundled paper experiment (airbrush.yaml). Writes
    OUT/trials.jsonl (one record per trial, as it finishes), OUT/table1.csv, OUT/report.md and
    OUT/plots/. Exit codes: 0 all trials ran and all gates passed, 1 a gate failed or a figure
    regressed against --baseline, 2 bad input, 3 some trials failed, crashed, collided or
    degraded, 4 an output could not be written, 130 / 143 interrupted (SIGINT / SIGTERM; the
    finished trials are kept, --resume completes the run).
    """
    prov = provenance()  # before any output is written (the output folder may be tracked by git)
    loaded = _load_all(_default_paths(configs), solvers or None, sim=sim)
    _refuse_sweeps(loaded)
    base = _read_baseline(baseline)
    if gui and "mujoco" in {sim or cf.config.simulation.engine for cf in loaded}:
        _fail_input("--gui opens PyBullet's window; the MuJoCo plant has none (run without "
                    "--gui; wbmpc replay DIR shows any finished run in a browser)")
    _check_gui(gui, workers, executor)
    _prepare_out_dir(out_dir)
    engine = _executor(executor, workers, scheduler, gui)
    pairs = [(str(cf.path), cf.config) for cf in loaded]
    config_list = [c for _, c in pairs]
    with _run_guard(out_dir):
        progress = _Progress(len(make_tasks(pairs, list(solvers) or None, sim)), "trials")
        try:
            result = run_evaluation(pairs, list(solvers) or None, sim=sim, executor=engine,
                                    out_dir=out_dir, resume=resume, progress=progress)
        finally:
            progress.close()
        write_outputs(out_dir, result.records, config_list, plots=plots and not result.interrupted,
                      prov=prov, run_notes=run_notes(result), workers=workers)
        diff = write_ci_outputs(result, config_list, prov, base, junit_file, summary_file,
                                timing_file)
    _finish(result, config_list, out_dir, diff)


def _finish(result, configs, out_dir, diff=None):
    """Print the table and what went wrong, and exit with the code that says it."""
    _print_table(result.table)
    click.echo(f"wrote {out_dir / 'table1.csv'}, {out_dir / 'report.md'}, {out_dir / 'trials.jsonl'}")
    ended = outcome(result, configs, diff)
    for line in ended.lines:
        click.echo(line, err=True)
    if ended.exit_code:
        sys.exit(ended.exit_code)


def _print_table(table) -> None:
    cols = ["config", "trajectory", "solver", "seed", "mu_pos_m", "sigma_pos_m", "mu_rot_deg",
            "sigma_rot_deg", "status", "mpc_step_ms_median"]
    if len(table):
        click.echo(table[cols].to_string(index=False, float_format=lambda v: f"{v:.4g}"))


@main.command()
@click.argument("configs", nargs=-1, required=True, type=click.Path(path_type=Path))
def validate(configs):
    """Check CONFIGS (schema, robot model, solvers, trajectories) without running anything.

    Prints every problem of every file as FILE:LINE:COL: dotted.path: message and exits 2 if
    there is any, else prints one line per valid config and exits 0.
    """
    from .evaluation.sweep_points import count_points, expand

    loaded, problems = _load_all(configs), []
    for cf in loaded:
        if cf.config.sweep is not None:
            try:
                expand(cf, check_model=_model_check(cf, None, None))
            except ConfigError as err:
                problems += [f"{loc}: {msg}" if loc else msg for loc, msg in err.issues]
    if problems:
        _fail_input(problems)
    for cf in loaded:
        n = len(make_tasks([(str(cf.path), cf.config)]))
        line = (f"{cf.path}: ok ({cf.config.name}: {counted(len(cf.config.trajectories), 'trajectory')}, "
                f"{counted(n, 'trial')}")
        if cf.config.sweep is not None:
            points = count_points(cf.config.sweep)
            line += (f" per point; a {cf.config.sweep.kind} sweep of {counted(points, 'point')}, "
                     f"{counted(n * points, 'trial')}")
        click.echo(line + ")")


@main.command()
@click.argument("out_dir", type=click.Path(path_type=Path, exists=True, file_okay=False))
@click.option("--trial", default=None, help="Replay only this trial: a trajectory name, or "
              "CONFIG/TRAJECTORY[/SOLVER[/SEED]] [default: the first trial of each trajectory].")
@click.option("--out", "out_file", type=click.Path(path_type=Path, dir_okay=False), default=None,
              help="Write the one chosen replay here [default: OUT_DIR/replays/NAME.html].")
def replay(out_dir, trial, out_file):
    """Write a 3D replay of recorded trials: a self-contained HTML file that opens from disk.

    The robot posed from the recorded base pose and joints at recording.motion_hz over the whole
    trial, the reference and end-effector paths, the closest collision pair; play / pause, a time
    slider, speed, camera orbit; time, errors and clearance shown. Needs meshcat
    (pip install 'wbmpc[replay]'). Exit 2 for a folder, trial or record that cannot be replayed.
    """
    from .evaluation.replay import MISSING_VIEWER, ReplayError, write_replays

    _refuse_sweep_folder(out_dir, "replay")
    try:
        written = write_replays(out_dir, trial, out_file)
    except ReplayError as err:
        _fail_input(str(err))
    except ImportError:
        _fail_input(MISSING_VIEWER)
    except OSError as err:
        click.echo(f"error: {OutputError(getattr(err, 'filename', None) or out_dir, err)}", err=True)
        sys.exit(EXIT_OUTPUT)
    for path in written:
        click.echo(f"wrote {display_path(path)} ({path.stat().st_size / 1e6:.1f} MB)")


@main.command()
@click.argument("out_dir", type=click.Path(path_type=Path, exists=True, file_okay=False))
@click.option("--plots/--no-plots", default=True, show_default=True)
@click.option("--workers", type=click.IntRange(min=1), default=1, show_default=True,
              help="Processes for the per-trajectory animations and 3D replays.")
def report(out_dir, plots, workers):
    """Rebuild OUT_DIR's table1.csv, report.md and plots/ from its trials.jsonl.

    Exit codes as for evaluate (for the recorded trials).
    """
    _refuse_sweep_folder(out_dir, "report")
    if not (out_dir / "trials.jsonl").exists():
        _fail_input(f"{out_dir}: no trials.jsonl (not an output folder of wbmpc evaluate)")
    if not (out_dir / "configs.json").exists():
        _fail_input(f"{out_dir}: no configs.json (not an output folder of wbmpc evaluate)")
    records, configs, gate_failures = rebuild_report(out_dir, plots=plots, workers=workers)
    _finish(EvaluationResult(table_from_records(records), records, gate_failures), configs, out_dir)


@main.command()
@click.argument("config", required=False, type=click.Path(path_type=Path))
@click.option("--solver", "solver_arg", default="riccati", show_default=True,
              help="Solver to time, a comma-separated list, or 'all' (every usable solver).")
@click.option("--steps", "steps_list", default="10,20,40,80", show_default=True,
              help="Comma-separated horizon discretisations N (over the config's horizon).")
@click.option("--updates", default=300, show_default=True, help="Timed MPC updates per N (>= 200).")
@click.option("--sim", type=click.Choice(PLANT_NAMES), default=None,
              help="Plant of the timed closed loop [default: the config's simulation.engine].")
@click.option("--format", "fmt", type=click.Choice(["table", "json"]), default="table", show_default=True)
@click.option("--out", "out_file", type=click.Path(path_type=Path, dir_okay=False), default=None,
              help="Append each (solver, N) result to this JSON Lines file as soon as it is measured; "
                   "results already in it (same config, machine, plant, solver, N, updates) are kept, "
                   "not re-measured.")
def bench(config, solver_arg, steps_list, updates, sim, fmt, out_file):
    """Time one MPC update (median, p95; linearisation vs solve vs QP) for several N.

    Each N is timed next to the pinocchio floor (FK, frame Jacobian and two dIntegrate per
    node, in a Python loop) measured just before and after it. JSON output: one object per
    (solver, N) with keys N, solver, sim, updates, horizon_s, config_hash, machine, compiled,
    update_ms_median, update_ms_p95, linearize_ms_median/p95, solve_ms_median/p95,
    qp_ms_median/p95 (the LQ solve; for a QP backend its call alone), gains_ms_median/p95 and
    transcription_ms_median/p95 (a QP backend's gains and QP refresh), floor_ms,
    update_over_floor and compile_s (compiling or loading the kernels before the first N); for
    a QP backend also active_share (timed updates with an active hard bound) and
    qp_iterations_median. A config with obstacles (and their cost) is timed once more
    without the obstacle term: update_ms_median_without_obstacles,
    update_over_floor_without_obstacles, obstacle_ms (what the obstacles add per update) and
    obstacles. With --out FILE a run that is cut keeps what it
    measured; run the same command again to measure only the rest. WBMPC_COMPILED=0 times the
    reference implementation.
    """
    cf = _load_all(_default_paths([config] if config else []), check_models=False)[0]
    cfg = cf.config
    try:
        steps = [int(s) for s in steps_list.split(",") if s.strip()]
    except ValueError:
        _fail_input(f"--steps: expected comma-separated integers, got {steps_list!r}")
    if not steps or min(steps) < 1:
        _fail_input(f"--steps: expected positive integers, got {steps_list!r}")
    names = _solver_names(solver_arg, cfg.needs_inequalities, bool(cfg.hard_constraints))
    try:
        for name in names:
            check_solver(name, needs_inequalities=cfg.needs_inequalities,
                         needs_constraints=bool(cfg.hard_constraints))
    except WbmpcError as err:
        _fail_input(f"--solver: {err}")
    if out_file is not None and not out_file.parent.is_dir():
        _fail_input(f"--out: folder {out_file.parent} does not exist")
    sim = sim or cfg.simulation.engine
    results = run_benchmarks(
        cfg, names, steps, updates, sim=sim, results_file=out_file,
        on_result=lambda r: click.echo(f"measured {r['solver']} N={r['N']}: "
                                       f"{r['update_ms_median']:.3f} ms", err=True))
    if fmt == "json":
        click.echo(json.dumps(results, indent=2))
        return
    for line in bench_table(results, machine_description(), updates, cfg.mpc.horizon, sim):
        click.echo(line)


@main.command()
@click.option("--format", "fmt", type=click.Choice(["table", "json"]), default="table", show_default=True)
def solvers(fmt):
    """List every registered solver and whether it is usable here.

    Built-in (riccati, slq), every qpsolvers backend (by its qpsolvers name), the native
    proxsuite / piqp backends (NAME-native) and plugins of the entry-point group
    `wbmpc.solvers`. An unusable backend shows the `pip install 'wbmpc[EXTRA]'` that fixes it.
    """
    entries = registered_solvers()
    if fmt == "json":
        click.echo(json.dumps([{"name": e.name, "kind": e.kind, "usable": e.usable,
                                "inequalities": e.inequalities, "constraints": e.constraints,
                                "form": e.form,
                                "description": e.description, "reason": e.reason}
                               for e in entries], indent=2))
        return
    click.echo(f"{'solver':<15} {'kind':<10} {'usable':<7} {'hard limits':<12} "
               f"{'hard collisions':<16} {'form':<10} details")
    for e in entries:
        click.echo(f"{e.name:<15} {e.kind:<10} {'yes' if e.usable else 'no':<7} "
                   f"{'yes' if e.inequalities else 'no':<12} "
                   f"{'yes' if e.constraints else 'no':<16} {e.form or '-':<10} "
                   f"{e.description if e.usable else e.reason}")


@main.command()
@click.argument("configs", nargs=-1, type=click.Path(path_type=Path))
@click.option("--solvers", "solver_list", required=True,
              help="Comma-separated solver names, or 'all' (every usable solver).")
@_with_run_options
def compare(configs, solver_list, sim, out_dir, workers, resume, executor, scheduler, plots, gui):
    """Run the same trials of CONFIGS with each solver and write OUT/solvers.csv.

    One row per solver, as qpbenchmark reports backends: usable, trials, failed trials, QP
    failures, success rate (share of MPC updates solved), worst mu_pos_m and mu_rot_deg, MPC
    step median / p95, QP median and shifted geometric mean (shift 0.1 ms) [ms] of the
    backend call alone, median iterations, the largest primal residual, duality gap and
    bound violation of the plans, the share of updates with an active hard bound, and the
    gains' and the QP refresh's medians [ms]; OUT/plots/performance_profile.png; the trials
    also go to OUT/table1.csv and OUT/report.md. Without CONFIGS, the bundled paper experiment. Exit
    codes as for evaluate (3 also when a named solver is not usable here).
    """
    prov = provenance()
    # the configs' own `solvers:` are not what runs here: --solvers replaces them (and an
    # unusable name there becomes a row of its own, see run_compare)
    loaded = _load_all(_default_paths(configs), solvers=(), sim=sim)
    _refuse_sweeps(loaded)
    pairs = [(str(cf.path), cf.config) for cf in loaded]
    names = _solver_names(solver_list, any(c.needs_inequalities for _, c in pairs),
                          any(c.hard_constraints for _, c in pairs))
    try:
        for name in names:
            solver_entry(name)  # unknown names are bad input; unusable ones become rows
    except WbmpcError as err:
        _fail_input(f"--solvers: {err}")
    _check_gui(gui, workers, executor)
    _prepare_out_dir(out_dir)
    engine = _executor(executor, workers, scheduler, gui)
    with _run_guard(out_dir):
        progress = _Progress(0, "trials")
        try:
            summary, result = run_compare(pairs, names, sim=sim, executor=engine, out_dir=out_dir,
                                          resume=resume, progress=progress)
        finally:
            progress.close()
        write_compare_outputs(out_dir, summary, result, [c for _, c in pairs], names, prov,
                              plots=plots, workers=workers)
    click.echo(summary.drop(columns=["reason"]).to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    for _, row in summary[~summary["usable"].astype(bool)].iterrows():
        click.echo(f"{row['solver']}: {row['reason']}", err=True)
    click.echo(f"wrote {out_dir / 'solvers.csv'}")
    for note in run_notes(result):
        click.echo(note, err=True)
    if result.interrupted:
        sys.exit(_signal_exit_code(result.interrupted))
    if (~summary["usable"].astype(bool)).any() or (summary["failed_trials"] > 0).any():
        sys.exit(EXIT_TRIALS)


def _set_axes(options: tuple[str, ...]):
    """``--set PATH=V1,V2,...`` (or ``PATH=[V1, V2]`` in YAML flow style for values with
    commas) as sweep axes; each value is read as YAML (``1e-3`` a number)."""
    from .evaluation.sweep_config import SweepAxis
    from .evaluation.yaml_loader import parse_yaml_value

    axes = []
    for option in options:
        path, sep, text = option.partition("=")
        if not sep or not path.strip() or not text.strip():
            _fail_input(f"--set {option}: give PATH=V1,V2,... (e.g. --set weights.end_effector=1,10,100)")
        try:
            values = parse_yaml_value(text) if text.strip().startswith("[") else \
                [parse_yaml_value(v) for v in text.split(",")]
            if not isinstance(values, list):
                raise ValueError("the values must be a list")
            axes.append(SweepAxis(path=path.strip(), values=values))
        except ValueError as err:
            _fail_input(f"--set {option}: {err}")
    return axes


def _sweep_of(cf, set_axes, keep_motion):
    """The file's sweep: section with --set's axes (replacing an axis of the same path), or a
    grid of the --set axes; and where each axis is, for messages."""
    from .evaluation.sweep_config import SweepConfig
    from .evaluation.sweep_points import file_locator

    sweep = cf.config.sweep
    if sweep is None and not set_axes:
        _fail_input(f"{cf.location(('sweep',))}: no sweep: section in the config and no --set "
                    "PATH=V1,V2,... on the command line: nothing to sweep")
    axes = list(sweep.axes) if sweep is not None else []
    origin: list = [None] * len(axes)
    for axis in set_axes:
        paths = [a.path for a in axes]
        if axis.path in paths:
            axes[paths.index(axis.path)] = axis
            origin[paths.index(axis.path)] = axis.path
        else:
            axes.append(axis)
            origin.append(axis.path)
    data = sweep.model_dump() if sweep is not None else {"kind": "grid"}
    data["axes"] = [a.model_dump() for a in axes]
    if keep_motion:
        data["keep_motion"] = keep_motion
    from pydantic import ValidationError
    try:
        sweep = SweepConfig.model_validate(data)
    except ValidationError as err:
        _fail_input([f"{cf.location(('sweep',))}: {e['msg'].removeprefix('Value error, ')}"
                     for e in err.errors()])
    in_file = file_locator(cf)

    def where(i, j=None):
        if i is not None and origin[i] is not None:
            return f"--set {origin[i]}" + ("" if j is None else f" (value {j})" if isinstance(j, int) else f" ({j})")
        if i is None and cf.config.sweep is None:
            return "--set"
        return in_file(i, j)
    return sweep, where


def _model_check(cf, solvers, sim):
    """The robot-dependent checks of one point (``validate_config_file``), as messages."""
    from dataclasses import replace

    def check(point) -> list[str]:
        try:
            validate_config_file(replace(cf, config=point.config, raw=point.raw),
                                 None if solvers is None else list(solvers), sim=sim)
        except ConfigError as err:
            return [f"{loc.split(': ', 1)[-1]}: {msg}" if loc else msg for loc, msg in err.issues]
        except WbmpcError as err:
            return [str(err)]
        return []
    return check


def _exit_if_interrupted_or_failed(result) -> None:
    """A sweep's or budget's exit: 130 / 143 when interrupted, 3 naming every failed trial."""
    from .evaluation.sweep import FAILED_STATUSES

    if result.evaluation.interrupted:
        sys.exit(_signal_exit_code(result.evaluation.interrupted))
    failed = [r for r in result.records if r.get("status") in FAILED_STATUSES]
    for r in failed:
        click.echo(f"trial {r['status']}: {r['config']}/{r['trajectory']}/{r['solver']}"
                   f"/seed {r['seed']}", err=True)
    if failed:
        sys.exit(EXIT_TRIALS)


@main.command()
@click.argument("config", type=click.Path(path_type=Path))
@click.option("--set", "set_options", multiple=True, metavar="PATH=V1,V2,...",
              help="Sweep a config field over these values (repeatable; a grid with the "
                   "config's own sweep: axes, replacing an axis of the same path).")
@click.option("--solver", "solvers", multiple=True,
              help="Solver to run (repeatable); default: the config's `solvers` list.")
@click.option("--sim", type=click.Choice(PLANT_NAMES), default=None,
              help="Plant of the trials [default: the config's simulation.engine].")
@click.option("--out", "out_dir", type=click.Path(path_type=Path), default=Path("out/sweep"),
              show_default=True, help="Output folder.")
@click.option("--workers", type=click.IntRange(min=1), default=1, show_default=True,
              help="Trials run in parallel (local executor), each in its own process.")
@click.option("--resume", is_flag=True,
              help="Reuse the trials in OUT/trials.jsonl and continue a tuning study in OUT/study.db.")
@click.option("--executor", type=click.Choice(["local", "dask"]), default="local", show_default=True)
@click.option("--scheduler", default=None, help="Dask scheduler address, e.g. tcp://127.0.0.1:8786.")
@click.option("--max-points", type=click.IntRange(min=1), default=1000, show_default=True,
              help="Refuse a sweep of more points than this.")
@click.option("--keep-motion", type=click.Choice(["front", "all", "none"]), default=None,
              help="Whose trials keep time series and motion logs [default: the sweep's "
                   "keep_motion, front: the best point and the Pareto front].")
@click.option("--batch", type=click.IntRange(min=1), default=None,
              help="tune: points Optuna proposes at a time [default: --workers].")
@click.option("--plots/--no-plots", default=True, show_default=True)
def sweep(config, set_options, solvers, sim, out_dir, workers, resume, executor, scheduler,
          max_points, keep_motion, batch, plots):
    """Evaluate many variants of CONFIG: its sweep: section and/or --set axes.

    Each point is a config of its own (named CONFIG_NAME.pNNNN) whose trials run as
    `wbmpc evaluate` runs them. Writes OUT/points.csv (one row per point: parameters,
    figures, feasible, pareto, best), OUT/table1.csv (every trial; both also as Parquet),
    OUT/best.yaml (the best point as a config evaluate runs), OUT/plots/sensitivity.png and
    pareto.png, OUT/report.md, and the kept points' full outputs under OUT/points/. Exit
    codes: 0 done, 1 no point is feasible, 2 bad input (nothing run), 3 some trials errored or
    crashed, 4 an output could not be written, 130 / 143 interrupted (--resume continues).
    """
    from .evaluation.sweep import run_sweep
    from .evaluation.sweep_points import expand
    from .evaluation.sweep_report import write_sweep_outputs

    prov = provenance()
    solvers = list(solvers) or None
    cf = _load_all([config], solvers, sim=sim)[0]
    sweep_config, where = _sweep_of(cf, _set_axes(set_options), keep_motion)
    if sweep_config.kind == "tune":
        from .evaluation.tuning import require_optuna
        try:
            require_optuna()
        except WbmpcError as err:
            _fail_input(f"{cf.location(('sweep', 'kind'))}: {err}")
    try:
        points = expand(cf, sweep_config, where, max_points, _model_check(cf, solvers, sim))
    except ConfigError as err:
        _fail_input([f"{loc}: {msg}" if loc else msg for loc, msg in err.issues])
    _prepare_out_dir(out_dir)
    engine = _executor(executor, workers, scheduler)
    source = display_path(cf.path)
    with _run_guard(out_dir):
        progress = _Progress(0, "trials")
        try:
            if sweep_config.kind == "tune":
                from .evaluation.tuning import run_tuning
                result = run_tuning(cf, sweep_config, str(cf.path), solvers=solvers, sim=sim,
                                    executor=engine, out_dir=out_dir, resume=resume,
                                    batch=batch or workers, progress=progress)
            else:
                result = run_sweep(sweep_config, points, str(cf.path), solvers=solvers, sim=sim,
                                   executor=engine, out_dir=out_dir, resume=resume, progress=progress)
        finally:
            progress.close()
        write_sweep_outputs(out_dir, sweep_config, result, source, prov, plots=plots,
                            workers=workers, notes=run_notes(result.evaluation))
    figures = result.figures
    if len(figures):
        cols = ["point", *[a.path for a in sweep_config.axes],
                *dict.fromkeys(o.figure for o in (*sweep_config.objectives, *sweep_config.front_objectives)),
                "feasible", "pareto", "best"]
        objective = sweep_config.objectives[0]
        shown = figures.assign(_key=figures[objective.figure].map(objective.key)) \
            .sort_values(["_key", "point"]).head(30) if len(figures) > 30 else figures
        click.echo(shown[cols].to_string(index=False, float_format=lambda v: f"{v:.4g}"))
        if len(figures) > 30:
            click.echo(f"(the 30 best of {len(figures)} points by {objective.figure}; all in points.csv)")
    click.echo(f"wrote {out_dir / 'points.csv'}, {out_dir / 'report.md'}"
               + (f", {out_dir / 'best.yaml'}" if result.best is not None else ""))
    for note in run_notes(result.evaluation) + result.notes:
        click.echo(note, err=True)
    _exit_if_interrupted_or_failed(result)
    if result.best is None:
        click.echo("no point is feasible: " + (", ".join(sweep_config.constraints) or
                                               "every point has failed trials"), err=True)
        sys.exit(EXIT_GATE)


@main.command()
@click.argument("config", type=click.Path(path_type=Path))
@click.option("--seeds", type=click.IntRange(min=1, max=1000), default=None,
              help="Seeds 0..N-1 per case [default: the config's simulation.seeds].")
@click.option("--solver", "solvers", multiple=True,
              help="Solver to run (repeatable); default: the config's `solvers` list.")
@click.option("--sim", type=click.Choice(PLANT_NAMES), default=None,
              help="Plant of the trials [default: the config's simulation.engine].")
@click.option("--out", "out_dir", type=click.Path(path_type=Path), default=Path("out/budget"),
              show_default=True, help="Output folder.")
@click.option("--workers", type=click.IntRange(min=1), default=1, show_default=True,
              help="Trials run in parallel (local executor), each in its own process.")
@click.option("--resume", is_flag=True, help="Reuse the trials in OUT/trials.jsonl.")
@click.option("--executor", type=click.Choice(["local", "dask"]), default="local", show_default=True)
@click.option("--scheduler", default=None, help="Dask scheduler address, e.g. tcp://127.0.0.1:8786.")
@click.option("--plots/--no-plots", default=True, show_default=True)
def budget(config, seeds, solvers, sim, out_dir, workers, resume, executor, scheduler, plots):
    """The error budget of CONFIG's hardware: section: its trials in the ideal plant, with each
    error source alone, with all, and with all but each (docs/hardware.md).

    Writes OUT/budget.csv (per trajectory and case: mu_pos, mu_rot over the seeds),
    OUT/shares.csv (per trajectory and source: its contribution, share, and the
    root-sum-square check), OUT/table1.csv (every trial), OUT/budget.md and
    OUT/plots/budget.png. Exit codes as `wbmpc sweep`'s.
    """
    from .evaluation.budget import (budget_points, budget_sweep, budget_tables,
                                    check_budget_config, top_sources, write_budget_outputs)
    from .evaluation.builders import build_robot, resolve_hardware
    from .evaluation.sweep import run_sweep

    prov = provenance()
    solvers = list(solvers) or None
    cf = _load_all([config], solvers, sim=sim)[0]
    _refuse_sweeps([cf])
    try:
        check_budget_config(cf)
        sources = resolve_hardware(cf.config, build_robot(cf.config)).sources
    except ConfigError as err:
        _fail_input([f"{loc}: {msg}" if loc else msg for loc, msg in err.issues])
    if not sources:
        _fail_input(f"{cf.location(('hardware',))}: no error source is switched on: nothing to budget")
    cases, points = budget_points(cf, sources, seeds)
    _prepare_out_dir(out_dir)
    engine = _executor(executor, workers, scheduler)
    source = display_path(cf.path)
    command = "wbmpc budget " + " ".join(sys.argv[2:]) if len(sys.argv) > 2 else f"wbmpc budget {source}"
    with _run_guard(out_dir):
        progress = _Progress(0, "trials")
        try:
            result = run_sweep(budget_sweep(cases), points, str(cf.path), solvers=solvers, sim=sim,
                               executor=engine, out_dir=out_dir, resume=resume, progress=progress)
        finally:
            progress.close()
        table = result.table.assign(case=result.table["config"].map(
            {p.name: c.name for c, p in zip(cases, points)}))
        cases_table, shares = budget_tables(cases, points, table)
        written = write_budget_outputs(out_dir, cases_table, shares, table, source, prov, command,
                                       plots=plots)
    shown = cases_table.assign(mu_pos_mm=cases_table["mu_pos_m"] * 1e3)[
        ["trajectory", "case", "mu_pos_mm", "mu_rot_deg", "trials", "not_ok"]]
    click.echo(shown.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    top = top_sources(shares)
    if top:
        click.echo("largest sources of the position error: "
                   + ", ".join(f"{s} ({v:.0%})" for s, v in top))
    click.echo(f"wrote {written['budget']}, {written['report']}")
    for note in run_notes(result.evaluation):
        click.echo(note, err=True)
    _exit_if_interrupted_or_failed(result)


@main.command()
@click.argument("baseline", type=click.Path(path_type=Path))
@click.argument("current", type=click.Path(path_type=Path))
@click.option("--position-tol", type=click.FloatRange(min=0), default=None,
              help="Absolute tolerance of the position columns [m].")
@click.option("--rotation-tol", type=click.FloatRange(min=0), default=None,
              help="Absolute tolerance of the rotation columns [deg].")
@click.option("--relative-tol", type=click.FloatRange(min=0), default=None,
              help="Relative tolerance (share of the baseline value).")
@click.option("--summary", "summary_file", type=click.Path(path_type=Path, dir_okay=False), default=None,
              help="Write the comparison as Markdown.")
def diff(baseline, current, position_tol, rotation_tol, relative_tol, summary_file):
    """Compare the Table I of CURRENT with BASELINE (run folders or table1.csv files).

    Per row and accuracy column: the signed change; a change beyond both the absolute and the
    relative tolerance is a regression (exit 1, the rows named), one as large in the other
    direction an improvement; new and missing rows are listed. Tolerances: the flags, else the
    gates.regression of CURRENT's configs.json, else 2e-4 m, 0.02 deg and 10 %. Timing columns
    are shown as ratios to each run's reference solver, never gated.
    """
    try:
        base_table, _ = read_table(baseline)
        cur_table, cur_folder = read_table(current)
    except ConfigError as err:
        _fail_input([f"{loc}: {msg}" for loc, msg in err.issues])
    per_config = tolerances_beside(cur_folder)
    flags = {"position_m": position_tol, "rotation_deg": rotation_tol, "relative": relative_tol}
    given = {k: v for k, v in flags.items() if v is not None}
    if given:
        per_config = {name: tol.model_copy(update=given) for name, tol in per_config.items()}
    default = RegressionConfig(**given)
    result = diff_tables(base_table, cur_table, per_config, default)
    for line in result.summary_lines():
        click.echo(line)
    if result.timing:
        click.echo("MPC update time / the run's reference solver (baseline -> current, not gated):")
        for row, old, new in result.timing:
            click.echo(f"  {'/'.join(map(str, row))}: {old:.2f} -> {new:.2f}")
    if summary_file is not None:
        lines = ["## wbmpc diff: " + ("FAILED" if result.failed else "passed"), "",
                 f"{baseline} -> {current}", ""] + [f"- {line}" for line in result.summary_lines()]
        write_text_atomic("\n".join(lines) + "\n", summary_file)
    if result.failed:
        sys.exit(EXIT_GATE)


if __name__ == "__main__":  # pragma: no cover
    main()
