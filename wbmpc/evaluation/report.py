"""Outputs of a run: table1.csv, report.md (Table I, timing, provenance), report.html (the same
as one self-contained page with the figures and the replay), plots/, configs.json,
provenance.json.

Everything is derived from the trial records, so ``wbmpc report DIR`` rebuilds it from
``DIR/trials.jsonl`` and ``DIR/configs.json`` alone.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import WbmpcError
from .config import ExperimentConfig, config_hash
from .evaluate import check_gates, table_from_records, timing_summary
from .provenance import display_path, provenance
from .record_store import RecordStore, write_csv_atomic, write_text_atomic
from .statistics import goal_reached

__all__ = ["write_outputs", "rebuild_report"]

def _fmt(value, scale=1.0, digits=3) -> str:
    if value is None or (isinstance(value, float) and not np.isfinite(value)):
        return "–"
    return f"{value * scale:.{digits}f}"


def _table1_markdown(table: pd.DataFrame) -> str:
    lines = ["| trajectory | solver | seed | μ pos [mm] | σ pos [mm] | μ rot [°] | σ rot [°] | max pos [mm] "
             "| final pos [mm] | final rot [°] | status |",
             "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---|"]
    for _, r in table.iterrows():
        lines.append(f"| {r['trajectory']} | {r['solver']} | {r['seed']} | {_fmt(r['mu_pos_m'], 1e3)} | "
                     f"{_fmt(r['sigma_pos_m'], 1e3)} | {_fmt(r['mu_rot_deg'])} | {_fmt(r['sigma_rot_deg'])} | "
                     f"{_fmt(r['max_pos_m'], 1e3)} | {_fmt(r.get('final_pos_m'), 1e3)} | "
                     f"{_fmt(r.get('final_rot_deg'))} | {r['status']} |")
    return "\n".join(lines)


def _scored_markdown(records: list[dict]) -> str:
    """What each trajectory's Table I row scored (one line per trajectory)."""
    seen: dict[str, str] = {}
    for r in records:
        if r.get("scored_window") and r["trajectory"] not in seen:
            seen[r["trajectory"]] = r["scored_window"]
    return "\n".join(f"- {name}: {what}" for name, what in seen.items())


def _goal_markdown(table: pd.DataFrame) -> str:
    lines = ["| trajectory | solver | seed | max axis error [mm] | max quaternion component error "
             "| position error [mm] | rotation error [°] | settled at [s] | overshoot [mm] "
             "| EE path [m] | base path [m] | reached |",
             "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
    for _, r in table.iterrows():
        reached = "yes" if goal_reached(r["goal_success"]) else "**no**"
        lines.append(f"| {r['trajectory']} | {r['solver']} | {r['seed']} | {_fmt(r['goal_pos_axis_m'], 1e3, 2)} | "
                     f"{_fmt(r['goal_quat_comp'], 1, 4)} | {_fmt(r['goal_pos_m'], 1e3, 2)} | "
                     f"{_fmt(r['goal_rot_deg'], 1, 3)} | {_fmt(r['goal_settle_s'], 1, 2)} | "
                     f"{_fmt(r['goal_overshoot_m'], 1e3, 2)} | {_fmt(r['ee_path_m'], 1, 3)} | "
                     f"{_fmt(r['base_path_m'], 1, 3)} | {reached} |")
    return "\n".join(lines)


def _environment_markdown(table: pd.DataFrame) -> str:
    lines = ["| trajectory | solver | seed | closest approach [mm] | closest pair | checks in contact | status |",
             "|---|---|---|---:|---|---:|---|"]
    for _, r in table.iterrows():
        lines.append(f"| {r['trajectory']} | {r['solver']} | {r['seed']} | "
                     f"{_fmt(r['min_env_clearance_m'], 1e3, 1)} | {r['closest_env_pair']} | "
                     f"{int(r['env_collision_steps'])} | {r['status']} |")
    return "\n".join(lines)


def _clearance_markdown(table: pd.DataFrame) -> str:
    lines = ["| trajectory | solver | seed | arm-base [mm] | closest arm-base pair | arm-arm [mm] "
             "| closest arm-arm pair | checks in contact |",
             "|---|---|---|---:|---|---:|---|---:|"]
    for _, r in table.iterrows():
        lines.append(f"| {r['trajectory']} | {r['solver']} | {r['seed']} | "
                     f"{_fmt(r['min_arm_base_clearance_m'], 1e3, 1)} | {r['closest_arm_base_pair']} | "
                     f"{_fmt(r['min_self_clearance_m'], 1e3, 1)} | {r['closest_self_pair']} | "
                     f"{int(r['collision_steps'])} |")
    return "\n".join(lines)


def _hard_markdown(table: pd.DataFrame) -> str:
    lines = ["| trajectory | solver | seed | blocked [s] | longest span [s] | held by | largest slack [mm] | status |",
             "|---|---|---|---:|---|---|---:|---|"]
    for _, r in table.iterrows():
        span = "-" if not r["blocked_s"] > 0 else f"{r['blocked_from_s']:.2f}-{r['blocked_to_s']:.2f}"
        lines.append(f"| {r['trajectory']} | {r['solver']} | {r['seed']} | {_fmt(r['blocked_s'], 1, 2)} | "
                     f"{span} | {r['blocked_by'] or '-'} | {_fmt(r['max_slack_m'], 1e3, 3)} | "
                     f"{r['status']} |")
    return "\n".join(lines)


def _timing_markdown(records: list[dict]) -> str:
    lines = ["| solver | trials | MPC step median [ms] | MPC step p95 [ms] | QP median [ms] | QP failures |",
             "|---|---:|---:|---:|---:|---:|"]
    by_solver: dict[str, list[dict]] = {}
    for r in records:
        by_solver.setdefault(r["solver"], []).append(r)
    for solver, group in by_solver.items():
        timing = timing_summary(group)
        failures = sum(int(r.get("qp_failures") or 0) for r in group)
        lines.append(f"| {solver} | {len(group)} | {_fmt(timing['mpc_step_ms_median'])} | "
                     f"{_fmt(timing['mpc_step_ms_p95'])} | {_fmt(timing['qp_ms_median'])} | {failures} |")
    return "\n".join(lines)


def _views_markdown(views: dict, config: str) -> list[str]:
    """Links to the replay and the animation of each trajectory of ``config``."""
    entries = [(traj, v) for (c, traj), v in views.get("trials", {}).items() if c == config]
    if not entries:
        return []
    lines = []
    for traj, v in entries:
        parts = []
        if v.get("replay"):
            parts.append(f"[3D replay]({v['replay']})")
        if v.get("animation"):
            parts.append(f"[animation]({v['animation']})")
        lines.append(f"- {traj} ({v['solver']}): " + " · ".join(parts))
    out = ["Motion of each trajectory (the first solver and seed; `wbmpc replay DIR --trial NAME` "
           "for any other trial):", "", *lines, ""]
    if not views.get("viewer"):
        out += ["(3D replays need meshcat: `pip install 'wbmpc[replay]'`, then `wbmpc replay DIR`.)", ""]
    return out


def _write_views(out_dir: Path, records: list[dict], config_map: dict[str, dict],
                 workers: int = 1):
    """One GIF animation (plots/) and, with meshcat installed, one 3D replay (replays/) per
    (config, trajectory) with a motion log. With ``workers`` > 1 they are made in that many
    forked processes (they are independent, and each takes a second or two), started here, so
    that the caller draws its other figures meanwhile. Returns a function that waits for them
    and returns the links for the report (relative to ``out_dir``) and whether the viewer was
    available."""
    from .replay import select_records

    try:
        import meshcat  # noqa: F401
        import msgpack  # noqa: F401
        viewer = True
    except ImportError:
        viewer = False
    jobs = [(record, config_map[record["config_hash"]], out_dir, viewer)
            for record in select_records(records) if record.get("config_hash") in config_map]

    def links(entries) -> dict:
        return {"trials": {key: entry for key, entry in filter(None, entries)}, "viewer": viewer}

    if workers > 1 and len(jobs) > 1:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        pool = ProcessPoolExecutor(max_workers=min(workers, len(jobs)),
                                   mp_context=mp.get_context("fork"))
        futures = [pool.submit(_trial_views, job) for job in jobs]

        def collect() -> dict:
            try:
                return links([future.result() for future in futures])
            finally:
                pool.shutdown(cancel_futures=True)
        return collect
    return lambda: links([_trial_views(job) for job in jobs])


_VIEW_ROBOTS: dict[str, object] = {}  # per process: the robots of the views made in it


def _trial_views(job) -> tuple[tuple[str, str], dict] | None:
    """The GIF and (``viewer``) the replay of one record: ``((config, trajectory), links)``, or
    None when its trajectory or its robot's files are gone (the tables stand)."""
    from ..errors import WbmpcError
    from .builders import build_reference, build_robot
    from .plots import _safe, animate_record
    from .record_store import decode_motion
    from .replay import replay_file_name, replay_html

    record, dump, out_dir, viewer = job
    config = ExperimentConfig.model_validate(dump)
    trajectory = next((t for t in config.trajectories if t.name == record["trajectory"]), None)
    try:
        robot = _VIEW_ROBOTS.get(record["config_hash"]) or build_robot(config)
    except WbmpcError:
        return None  # the robot's files moved since the run: no views, the tables stand
    _VIEW_ROBOTS[record["config_hash"]] = robot
    if trajectory is None:
        return None
    _, states = decode_motion(record["motion"])
    reference = build_reference(trajectory, robot, states[0])
    gif = Path("plots") / f"{_safe(record['config'])}_{_safe(record['trajectory'])}_motion.gif"
    animate_record(record, robot, reference, out_dir / gif)
    entry = {"solver": record["solver"], "animation": gif.as_posix()}
    if viewer:
        page = Path("replays") / replay_file_name(record)
        (out_dir / page).parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(replay_html(record, config, robot), out_dir / page)
        entry["replay"] = page.as_posix()
    return (record["config"], record["trajectory"]), entry


#: The per-config sections under Table I: (title, the column whose rows they show, what they
#: say, the table), each shown where some row of the config has that column.
_SECTIONS = (
    ("Clearances", "min_arm_base_clearance_m",
     "Closest approach over the trial of the arm to the base and of the arm to itself (coal "
     "signed distances between collision geometries; only pairs that some joint moves), the pair "
     "that came closest, and the policy steps with any pair in contact.", _clearance_markdown),
    ("Obstacles", "min_env_clearance_m",
     "Smallest signed distance between the robot (arm links, tool, base body) and any obstacle "
     "over the trial (negative: penetration), the pair that came closest, and the policy steps "
     "in contact.", _environment_markdown),
    ("Hard constraints", "blocked_s",
     "Time during which the end effector was farther than the blocked tolerance from its "
     "reference while a hard collision constraint was active (the clearance kept, the stroke "
     "given up), the longest such span and the pair that held it, and the largest constraint "
     "slack of any MPC update (> 0: the QP could not keep a clearance).", _hard_markdown),
    ("Goals", "goal_pos_axis_m",
     "At the time limit (the recorded pose nearest it); settled: from when every pose stays "
     "within the goal tolerance; overshoot: past the goal along the approach; reached: within "
     "the tolerance at the time limit and no contact.", _goal_markdown),
)


def provenance_lines(prov: dict) -> list[str]:
    """The report's "Provenance" section: versions, backends, machine, date, command."""
    return ["## Provenance", "",
            f"- wbmpc {prov['wbmpc']}, git commit {prov['git_commit']}",
            "- " + ", ".join(f"{k} {v}" for k, v in prov["versions"].items() if v),
            "- QP backends: " + (", ".join(f"{k} ({v})" for k, v in prov["backends"].items()) or "none"),
            f"- Python {prov['python']}; machine: {prov['machine']}",
            *([f"- BLAS: {'; '.join(prov['blas'])}"] if prov.get("blas") else []),
            f"- date: {prov['date']}",
            f"- command: `{prov['command']}`", ""]


def _made_by(rows) -> str:
    """The line under a Table I heading: which plant, solvers and estimation made it."""
    def listed(column):
        return ", ".join(map(str, dict.fromkeys(rows[column]))) if column in rows else "?"
    plants = listed("sim")
    return (f"**Plant:** {plants} · **solvers:** {listed('solver')} · **estimation:** "
            f"{listed('noise')} · **seeds:** {listed('seed')}")


def _report_markdown(records: list[dict], configs: dict[str, dict], gate_failures: list[str],
                     prov: dict, run_notes: list[str] | None = None, views: dict | None = None) -> str:
    table = table_from_records(records)
    out = ["# wbmpc evaluation report", ""]
    if run_notes:
        out += ["## This run", ""] + [f"- {note}" for note in run_notes] + [""]
    for name in dict.fromkeys(table["config"]):
        rows = table[table["config"] == name]
        out += [f"## Table I: {name}", "", _made_by(rows), "",
                "Mean (μ) and standard deviation (σ) of the end-effector position and rotation "
                "errors over the recorded poses of each trajectory (the paper's Table I).", "",
                _table1_markdown(rows), ""]
        scored = _scored_markdown([r for r in records if r.get("config") == name])
        if scored:
            out += ["Scored (the final pose is taken at the end of the trajectory, after the hold):",
                    "", scored, ""]
        out += _views_markdown(views or {}, name)
        for title, column, explanation, markdown in _SECTIONS:
            shown = rows[rows[column].notna()] if column in rows else rows[:0]
            if len(shown):
                out += [f"### {title}: {name}", "", explanation, "", markdown(shown), ""]
    bad = table[table["status"] != "ok"]
    if len(bad):
        out += ["## Trials that did not complete", ""]
        for _, r in bad.iterrows():
            record = next(x for x in records if x["trajectory"] == r["trajectory"]
                          and x["solver"] == r["solver"] and x["seed"] == r["seed"]
                          and x["config"] == r["config"])
            first = (record.get("error") or "").strip().splitlines()
            out.append(f"- {r['config']}/{r['trajectory']}/{r['solver']}/seed {r['seed']}: "
                       f"**{r['status']}** {first[0] if first else ''}")
        out.append("")
    out += ["## Gates", ""]
    out += [f"- FAILED: {m}" for m in gate_failures] or ["- all gates passed"]
    out += ["", "## Solver timing", "",
            "Wall-clock time of each MPC update on the machine below (medians and 95th "
            "percentiles over every update of the solver's trials).", "", _timing_markdown(records), ""]
    out += provenance_lines(prov)
    out += ["| config | file | config hash | seeds | solvers | plant |", "|---|---|---|---|---|---|"]
    for h, c in configs.items():
        paths = sorted({display_path(r["config_path"]) for r in records if r["config_hash"] == h})
        solvers = sorted({r["solver"] for r in records if r["config_hash"] == h})
        sims = sorted({r["sim"] for r in records if r["config_hash"] == h})
        out.append(f"| {c['name']} | {', '.join(paths)} | `{h}` | {list(c['simulation']['seeds'])} | "
                   f"{', '.join(solvers)} | {', '.join(sims)} |")
    return "\n".join(out) + "\n"


def write_outputs(out_dir: Path, records: list[dict], configs: list[ExperimentConfig],
                  command: list[str] | None = None, plots: bool = True,
                  prov: dict | None = None, run_notes: list[str] | None = None,
                  workers: int = 1) -> dict:
    """Write table1.csv, configs.json, provenance.json, report.md and plots/ for ``records``.

    ``prov``: the provenance of the run (default: this process's, see :func:`provenance`);
    ``run_notes``: lines for the report's "This run" section (interruption, resumed trials);
    ``workers``: processes for the per-trajectory animations and replays.
    """
    out_dir = Path(out_dir)
    table = table_from_records(records)
    write_csv_atomic(table, out_dir / "table1.csv")
    recorded = {r["config"]: r["config_hash"] for r in records}  # keep the run's own hashes
    config_map = {recorded.get(c.name, config_hash(c)): c.model_dump(mode="json") for c in configs}
    write_text_atomic(json.dumps(config_map, indent=1, sort_keys=True), out_dir / "configs.json")
    gate_failures = []
    for c in configs:
        gate_failures += check_gates(c, table)
    prov = prov or provenance(command)
    write_text_atomic(json.dumps(prov, indent=1), out_dir / "provenance.json")
    written = {"table1": out_dir / "table1.csv", "report": out_dir / "report.md", "plots": []}
    views = None
    if plots:
        from .plots import plot_base_collision, plot_clearances, plot_records, plot_scene
        collect_views = _write_views(out_dir, records, config_map, workers)  # in parallel
        written["plots"] = plot_records(records, out_dir / "plots")
        for c in configs:
            for figure in (plot_base_collision(c, out_dir / "plots"),
                           plot_scene(c, records, out_dir / "plots"),
                           plot_clearances(c, records, out_dir / "plots")):
                if figure is not None:
                    written["plots"].append(figure)
        views = collect_views()
    markdown = _report_markdown(records, config_map, gate_failures, prov, run_notes, views)
    write_text_atomic(markdown, out_dir / "report.md")
    if plots:
        write_text_atomic(_html_report(out_dir, markdown, records, config_map), out_dir / "report.html")
        written["html"] = out_dir / "report.html"
    return written


def _html_report(out_dir: Path, markdown: str, records: list[dict], config_map: dict) -> str:
    """report.html, with one replay page of the report's trials (the first of each trajectory)
    embedded where meshcat is installed."""
    from .html_report import report_html
    from .replay import MISSING_VIEWER, ReplayError, replay_page, select_records

    configs = {h: ExperimentConfig.model_validate(c) for h, c in config_map.items()}
    chosen = [(r, configs[r["config_hash"]]) for r in select_records(records)
              if r.get("config_hash") in configs]
    replay, note = None, "No trial has a motion log (recording.motion_hz: 0)."
    if chosen:
        try:
            replay = replay_page(chosen)
        except ImportError:
            note = MISSING_VIEWER
        except (ReplayError, WbmpcError) as err:
            note = f"No replay: {err}"
    return report_html(out_dir, markdown, replay, note)


def rebuild_report(out_dir: Path, command: list[str] | None = None, plots: bool = True,
                   workers: int = 1):
    """Rebuild every output of ``out_dir`` from its trials.jsonl and configs.json.

    Returns ``(records, configs, gate_failures)``.
    """
    out_dir = Path(out_dir)
    records = RecordStore(out_dir / "trials.jsonl").read()
    config_map = json.loads((out_dir / "configs.json").read_text()) if (out_dir / "configs.json").exists() else {}
    configs = [ExperimentConfig.model_validate(c) for c in config_map.values()]
    known = set(config_map)  # the hashes the run wrote (robust to later schema additions)
    records = [r for r in records if r.get("config_hash") in known]
    records.sort(key=lambda r: r.get("index", 0))
    prov = None
    if (out_dir / "provenance.json").exists():  # keep the run's own provenance
        prov = json.loads((out_dir / "provenance.json").read_text())
        rebuilt = provenance(command)
        prov["date"] = prov["date"].split(" (report rebuilt")[0] + f" (report rebuilt {rebuilt['date']})"
    write_outputs(out_dir, records, configs, command, plots=plots, prov=prov, workers=workers)
    table = table_from_records(records)
    gate_failures = [m for c in configs for m in check_gates(c, table)]
    return records, configs, gate_failures
