"""The ``wbmpc`` command line. It only parses arguments and hands off to library functions."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from .errors import WbmpcError

EXIT_OK, EXIT_GATE, EXIT_INPUT, EXIT_TRIALS = 0, 1, 2, 3


def _fail_input(err: Exception) -> None:
    click.echo(f"error: {err}", err=True)
    sys.exit(EXIT_INPUT)


@click.group()
@click.version_option(package_name="wbmpc")
def main() -> None:
    """Whole-body kinematic MPC of mobile manipulators: batch evaluation (Pankert & Hutter)."""


@main.command()
@click.argument("configs", nargs=-1, type=click.Path(path_type=Path))
@click.option("--sim", type=click.Choice(["kinematic"]), default="kinematic", show_default=True,
              help="Plant of the closed-loop trials.")
@click.option("--solver", "solvers", multiple=True,
              help="Solver to run (repeatable); default: each config's list.")
@click.option("--out", "out_dir", type=click.Path(path_type=Path), default=Path("out"),
              show_default=True, help="Folder for table1.csv.")
def evaluate(configs, sim, solvers, out_dir):
    """Run every trajectory x solver of CONFIGS and write a Table I report.

    Without CONFIGS, runs the bundled paper experiment (airbrush.yaml). Exit codes: 0 all
    gates passed, 1 a gate failed, 2 bad input, 3 some trials failed.
    """
    from .config import load_config
    from .resources import default_config_path
    from .runner import evaluate as run_evaluation, write_csv_atomic
    from .solvers import check_solver

    paths = list(configs) or [default_config_path()]
    try:
        loaded = [load_config(p) for p in paths]
        for config in loaded:
            for name in solvers or config.solvers:
                # unknown: lists the valid names; uninstalled: names the extra; hard limits:
                # lists the inequality-capable solvers
                check_solver(name, needs_inequalities=config.limits.any_hard)
        out_dir.mkdir(parents=True, exist_ok=True)
        if not _writable(out_dir):
            raise WbmpcError(f"output folder {out_dir} is not writable")
    except (WbmpcError, OSError) as err:
        _fail_input(err)

    def progress(row):
        click.echo(f"  {row['config']}/{row['trajectory']}/{row['solver']}: {row['status']}, "
                   f"mu_pos {row['mu_pos_m']:.3g} m, mu_rot {row['mu_rot_deg']:.3g} deg", err=True)

    result = run_evaluation(loaded, list(solvers) or None, progress=progress)
    csv_path = out_dir / "table1.csv"
    write_csv_atomic(result.table, csv_path)
    _print_table(result.table)
    click.echo(f"wrote {csv_path}")
    if (result.table["status"] != "ok").any():
        click.echo("some trials failed", err=True)
        sys.exit(EXIT_TRIALS)
    if result.gate_failures:
        for message in result.gate_failures:
            click.echo(f"gate failed: {message}", err=True)
        sys.exit(EXIT_GATE)


def _writable(folder: Path) -> bool:
    import os
    return os.access(folder, os.W_OK)


def _print_table(table) -> None:
    cols = ["trajectory", "solver", "mu_pos_m", "sigma_pos_m", "mu_rot_deg", "sigma_rot_deg",
            "status", "mpc_step_ms_median"]
    click.echo(table[cols].to_string(index=False, float_format=lambda v: f"{v:.4g}"))


@main.command()
@click.argument("config", required=False, type=click.Path(path_type=Path))
@click.option("--solver", "solver_arg", default="riccati", show_default=True,
              help="Solver to time, a comma-separated list, or 'all' (every usable solver).")
@click.option("--steps", "steps_list", default="10,20,40,80", show_default=True,
              help="Comma-separated horizon discretisations N (over the config's horizon).")
@click.option("--updates", default=300, show_default=True, help="Timed MPC updates per N (>= 200).")
@click.option("--format", "fmt", type=click.Choice(["table", "json"]), default="table", show_default=True)
def bench(config, solver_arg, steps_list, updates, fmt):
    """Time one MPC update (median, p95; linearisation vs solve vs QP) for several N.

    JSON output: one object per (solver, N) with keys N, solver, updates, update_ms_median,
    update_ms_p95, linearize_ms_median/p95, solve_ms_median/p95, qp_ms_median/p95.
    """
    from .bench import benchmark, machine_description
    from .config import load_config
    from .resources import default_config_path
    from .solvers import check_solver, registered_solvers

    try:
        cfg = load_config(config or default_config_path())
        steps = [int(s) for s in steps_list.split(",") if s.strip()]
        needs_ineq = cfg.limits.any_hard
        if solver_arg == "all":
            names = [e.name for e in registered_solvers()
                     if e.usable and (e.inequalities or not needs_ineq)]
        else:
            names = [s.strip() for s in solver_arg.split(",") if s.strip()]
            for name in names:
                check_solver(name, needs_inequalities=needs_ineq)
    except (WbmpcError, ValueError) as err:
        _fail_input(err)
    results = []
    for name in names:
        results += benchmark(cfg, steps, solver=name, updates=updates)
    if fmt == "json":
        click.echo(json.dumps(results, indent=2))
        return
    click.echo(f"machine: {machine_description()}")
    click.echo(f"{updates} updates per N, horizon {cfg.mpc.horizon} s; times in ms (median / p95)")
    click.echo(f"{'solver':>14} {'N':>4} {'update':>8} {'p95':>8} {'linearize':>10} {'solve':>8} {'qp':>8}")
    for r in results:
        click.echo(f"{r['solver']:>14} {r['N']:>4} {r['update_ms_median']:>8.3f} {r['update_ms_p95']:>8.3f} "
                   f"{r['linearize_ms_median']:>10.3f} {r['solve_ms_median']:>8.3f} {r['qp_ms_median']:>8.3f}")


@main.command()
@click.option("--format", "fmt", type=click.Choice(["table", "json"]), default="table", show_default=True)
def solvers(fmt):
    """List every registered solver and whether it is usable here.

    Built-in (riccati, slq), every qpsolvers backend (by its qpsolvers name), the native
    proxsuite / piqp backends (NAME-native) and plugins of the entry-point group
    `wbmpc.solvers`. An unusable backend shows the `pip install 'wbmpc[EXTRA]'` that fixes it.
    """
    from .solvers import registered_solvers

    entries = registered_solvers()
    if fmt == "json":
        click.echo(json.dumps([{"name": e.name, "kind": e.kind, "usable": e.usable,
                                "inequalities": e.inequalities, "form": e.form,
                                "description": e.description, "reason": e.reason}
                               for e in entries], indent=2))
        return
    click.echo(f"{'solver':<15} {'kind':<10} {'usable':<7} {'hard limits':<12} {'form':<10} details")
    for e in entries:
        click.echo(f"{e.name:<15} {e.kind:<10} {'yes' if e.usable else 'no':<7} "
                   f"{'yes' if e.inequalities else 'no':<12} {e.form or '-':<10} "
                   f"{e.description if e.usable else e.reason}")


@main.command()
@click.argument("configs", nargs=-1, type=click.Path(path_type=Path))
@click.option("--solvers", "solver_list", required=True,
              help="Comma-separated solver names, or 'all' (every usable solver).")
@click.option("--out", "out_dir", type=click.Path(path_type=Path), default=Path("out"),
              show_default=True, help="Folder for solvers.csv and table1.csv.")
def compare(configs, solver_list, out_dir):
    """Run the same trials of CONFIGS with each solver and write DIR/solvers.csv.

    One row per solver: usable, trials, failed trials, QP failures, worst mu_pos_m and
    mu_rot_deg, MPC step median / p95 and QP median [ms]. Without CONFIGS, the bundled paper
    experiment. Exit codes as for evaluate (3 when a solver is unusable or a trial failed).
    """
    from .config import load_config
    from .resources import default_config_path
    from .runner import compare as run_compare, write_csv_atomic
    from .solvers import registered_solvers, solver_entry

    paths = list(configs) or [default_config_path()]
    try:
        loaded = [load_config(p) for p in paths]
        if solver_list == "all":
            hard = any(c.limits.any_hard for c in loaded)
            names = [e.name for e in registered_solvers() if e.usable and (e.inequalities or not hard)]
        else:
            names = [s.strip() for s in solver_list.split(",") if s.strip()]
            for name in names:
                solver_entry(name)  # unknown names are bad input; unusable ones become rows
        out_dir.mkdir(parents=True, exist_ok=True)
        if not _writable(out_dir):
            raise WbmpcError(f"output folder {out_dir} is not writable")
    except (WbmpcError, OSError) as err:
        _fail_input(err)

    def progress(row):
        click.echo(f"  {row['trajectory']}/{row['solver']}: {row['status']}, "
                   f"mu_pos {row['mu_pos_m']:.3g} m", err=True)

    summary, result = run_compare(loaded, names, progress=progress)
    write_csv_atomic(summary, out_dir / "solvers.csv")
    write_csv_atomic(result.table, out_dir / "table1.csv")
    click.echo(summary.drop(columns=["reason"]).to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    for _, row in summary[~summary["usable"]].iterrows():
        click.echo(f"{row['solver']}: {row['reason']}", err=True)
    click.echo(f"wrote {out_dir / 'solvers.csv'}")
    if (~summary["usable"]).any() or (summary["failed_trials"] > 0).any():
        sys.exit(EXIT_TRIALS)


if __name__ == "__main__":  # pragma: no cover
    main()
