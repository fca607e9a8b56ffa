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
    from .solvers import solver_class

    paths = list(configs) or [default_config_path()]
    try:
        loaded = [load_config(p) for p in paths]
        for name in solvers or [s for c in loaded for s in c.solvers]:
            solver_class(name)  # an unknown name raises the error listing the valid ones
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
@click.option("--solver", default="riccati", show_default=True, help="Solver to time.")
@click.option("--steps", "steps_list", default="10,20,40,80", show_default=True,
              help="Comma-separated horizon discretisations N (over the config's horizon).")
@click.option("--updates", default=300, show_default=True, help="Timed MPC updates per N (>= 200).")
@click.option("--format", "fmt", type=click.Choice(["table", "json"]), default="table", show_default=True)
def bench(config, solver, steps_list, updates, fmt):
    """Time one MPC update (median, p95; linearisation vs solve) for several N."""
    from .bench import benchmark, machine_description
    from .config import load_config
    from .resources import default_config_path

    try:
        cfg = load_config(config or default_config_path())
        steps = [int(s) for s in steps_list.split(",") if s.strip()]
    except (WbmpcError, ValueError) as err:
        _fail_input(err)
    results = benchmark(cfg, steps, solver=solver, updates=updates)
    if fmt == "json":
        click.echo(json.dumps(results, indent=2))
        return
    click.echo(f"machine: {machine_description()}")
    click.echo(f"solver: {solver}, {updates} updates per N, horizon {cfg.mpc.horizon} s")
    click.echo(f"{'N':>4} {'update med':>11} {'p95':>8} {'linearize':>10} {'p95':>8} {'solve':>8} {'p95':>8}  [ms]")
    for r in results:
        click.echo(f"{r['N']:>4} {r['update_ms_median']:>11.3f} {r['update_ms_p95']:>8.3f} "
                   f"{r['linearize_ms_median']:>10.3f} {r['linearize_ms_p95']:>8.3f} "
                   f"{r['solve_ms_median']:>8.3f} {r['solve_ms_p95']:>8.3f}")


if __name__ == "__main__":  # pragma: no cover
    main()
