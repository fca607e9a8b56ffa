"""What ``wbmpc sweep`` writes.

- ``table1.csv`` / ``table1.parquet``: every trial's Table I row, its point's number and
  parameters as columns (``wbmpc diff`` compares two sweeps row by row);
- ``points.csv`` / ``points.parquet``: one row per point: parameters, figures (with the spread
  ``<figure>_std`` over its trials), ``feasible``, ``pareto``, ``best``;
- ``best.yaml``: the best point as a complete config ``wbmpc evaluate`` runs as it is;
- ``points/<point>/``: the kept points' full records (time series, motion), each a complete
  ``wbmpc evaluate`` output folder (the best point's with its plots and replays);
- ``plots/sensitivity.png`` (each objective over each axis), ``plots/pareto.png`` (the two
  front figures of every point, the front and the best point marked);
- ``report.md``, ``sweep.json`` (what was swept, the best point, the front),
  ``configs.json``, ``provenance.json``; ``study.db`` for a tune sweep (Optuna's storage).
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from .config import config_hash
from .record_store import RecordStore, write_csv_atomic, write_text_atomic
from .report import provenance_lines, write_outputs
from .sweep import SweepResult
from .sweep_config import FIGURES, SweepConfig

__all__ = ["write_sweep_outputs", "plot_sensitivity", "plot_pareto", "best_yaml"]


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _numeric(values) -> np.ndarray | None:
    try:
        out = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        return None
    return out if np.isfinite(out).all() else None


def plot_sensitivity(sweep: SweepConfig, figures: pd.DataFrame, folder: Path) -> Path | None:
    """One panel per (objective, axis): every point's figure over the axis value, and the mean
    over the points that share a value with the spread of those points as a band."""
    if not len(figures):
        return None
    plt = _pyplot()
    objectives = sweep.objectives[:3]
    fig, axes = plt.subplots(len(objectives), len(sweep.axes),
                             figsize=(3.6 * len(sweep.axes) + 0.6, 2.9 * len(objectives)),
                             squeeze=False)
    for r, objective in enumerate(objectives):
        unit = FIGURES[objective.figure][1]
        for c, axis in enumerate(sweep.axes):
            ax = axes[r][c]
            raw = list(figures[axis.path])
            x = _numeric(raw)
            labels = None
            if x is None:  # categorical values: evenly spaced, labelled
                labels = list(dict.fromkeys(map(str, raw)))
                x = np.array([labels.index(str(v)) for v in raw], dtype=float)
            y = figures[objective.figure].to_numpy(dtype=float)
            feasible = figures["feasible"].to_numpy(dtype=bool)
            ax.scatter(x[feasible], y[feasible], s=14, color="tab:blue", alpha=0.7, label="feasible")
            if (~feasible).any():
                ax.scatter(x[~feasible], y[~feasible], s=14, color="tab:gray", marker="x",
                           alpha=0.7, label="infeasible")
            groups = pd.DataFrame({"x": x, "y": y}).dropna().groupby("x")["y"]
            if len(groups) > 1:
                mean, std = groups.mean(), groups.std().fillna(0.0)
                ax.plot(mean.index, mean.to_numpy(), color="tab:red", lw=1.2, label="mean")
                ax.fill_between(mean.index, (mean - std).to_numpy(), (mean + std).to_numpy(),
                                color="tab:red", alpha=0.15, lw=0)
            if labels is not None:
                ax.set_xticks(range(len(labels)), labels, rotation=30, fontsize=7)
            elif axis.log or (x > 0).all() and x.max() / max(x.min(), 1e-300) > 50:
                ax.set_xscale("log")
            _log_if_wide(ax, "y", y)
            ax.set_xlabel(axis.path, fontsize=8)
            if c == 0:
                ax.set_ylabel(f"{objective.figure}\n{unit}", fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7, loc="best")
    fig.suptitle(f"{len(figures)} points: each objective over each swept value", fontsize=9)
    return _save(plt, fig, folder, "sensitivity.png")


def plot_pareto(sweep: SweepConfig, figures: pd.DataFrame, folder: Path) -> Path | None:
    """The two front figures of every point: infeasible grey, feasible blue, the Pareto front
    as a red line through its points (labelled with their numbers), the best point starred."""
    if not len(figures):
        return None
    plt = _pyplot()
    first, second = sweep.front_objectives
    x = figures[first.figure].to_numpy(dtype=float)
    y = figures[second.figure].to_numpy(dtype=float)
    feasible = figures["feasible"].to_numpy(dtype=bool)
    front = figures["pareto"].to_numpy(dtype=bool)
    best = figures["best"].to_numpy(dtype=bool)
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    ax.scatter(x[~feasible], y[~feasible], s=16, color="tab:gray", marker="x", label="infeasible")
    ax.scatter(x[feasible], y[feasible], s=16, color="tab:blue", alpha=0.7, label="feasible")
    order = np.argsort(x[front])
    ax.plot(x[front][order], y[front][order], "-o", color="tab:red", ms=5, lw=1.2, label="Pareto front")
    for xi, yi, n in zip(x[front], y[front], figures.loc[front, "point"]):
        ax.annotate(str(int(n)), (xi, yi), textcoords="offset points", xytext=(4, 4), fontsize=7)
    if best.any():
        ax.scatter(x[best], y[best], s=160, marker="*", color="gold", edgecolor="k", zorder=5,
                   label=f"best in {sweep.objectives[0].figure}")
    _log_if_wide(ax, "x", x)
    _log_if_wide(ax, "y", y)
    ax.set_xlabel(f"{first.figure} ({first.direction}) {FIGURES[first.figure][1]}", fontsize=8)
    ax.set_ylabel(f"{second.figure} ({second.direction}) {FIGURES[second.figure][1]}", fontsize=8)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(f"{int(feasible.sum())} of {len(figures)} points feasible, {int(front.sum())} on the front",
                 fontsize=9)
    return _save(plt, fig, folder, "pareto.png")


def _log_if_wide(ax, which: str, values: np.ndarray) -> None:
    """A log scale for positive values that span more than 50x (errors over decades)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if len(v) and (v > 0).all() and v.max() / v.min() > 50:
        (ax.set_yscale if which == "y" else ax.set_xscale)("log")


def _save(plt, fig, folder: Path, name: str) -> Path:
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(folder / name, dpi=120)
    plt.close(fig)
    return folder / name


def best_yaml(result: SweepResult, source: str) -> str | None:
    """The best point as a YAML config (the file's own keys with the swept values in)."""
    best = result.best
    if best is None:
        return None
    params = ", ".join(f"{k} = {v!r}" for k, v in best.params.items())
    header = (f"# The best point of the sweep of {source}: point {best.index} ({params}).\n"
              f"# `wbmpc evaluate` runs it as it is.\n")
    return header + yaml.dump(best.raw, Dumper=_ConfigDumper, sort_keys=False, allow_unicode=True)


class _ConfigDumper(yaml.SafeDumper):
    """Block mappings, and lists of numbers in flow style (``start: [0.0, 0.4, 0.8]``)."""


def _represent_list(dumper, data):
    flow = all(isinstance(v, (int, float, bool, str)) or v is None for v in data) and len(data) <= 12
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flow)


_ConfigDumper.add_representer(list, _represent_list)


def _fmt(value, digits=4) -> str:
    if isinstance(value, float):
        return "nan" if not math.isfinite(value) else f"{value:.{digits}g}"
    return str(value)


def _markdown_table(frame: pd.DataFrame) -> str:
    head = "| " + " | ".join(frame.columns) + " |"
    rule = "|" + "|".join("---" for _ in frame.columns) + "|"
    rows = ["| " + " | ".join(_fmt(v) for v in row) + " |" for row in frame.itertuples(index=False)]
    return "\n".join([head, rule, *rows])


def _report(sweep: SweepConfig, result: SweepResult, source: str, prov: dict, notes: list[str],
            kept: list[str]) -> str:
    f = result.figures
    params = [a.path for a in sweep.axes]
    objectives = [o.figure for o in sweep.objectives]
    first, second = sweep.front_objectives
    shown = list(dict.fromkeys(["point", *params, *objectives, first.figure, second.figure,
                                "ok_share", "statuses", "feasible"]))
    lines = [f"# Sweep of {source}", "",
             f"- kind: {sweep.kind}; axes: " + ", ".join(
                 f"`{a.path}` ({len(a.values)} values)" if a.values is not None else
                 f"`{a.path}` in [{a.low:g}, {a.high:g}]{' log' if a.log else ''}" for a in sweep.axes),
             "- objectives: " + ", ".join(f"{o.direction} `{o.figure}`" for o in sweep.objectives),
             "- constraints: " + (", ".join(f"`{c}`" for c in sweep.constraints) or "none")
             + "; a point with an errored or crashed trial is infeasible",
             f"- points: {len(f)} run, {int(f['feasible'].sum()) if len(f) else 0} feasible, "
             f"{len(result.table)} trials in {result.wall_s:.0f} s", ""]
    best = result.best
    if best is not None:
        row = f[f["best"]].iloc[0]
        lines += ["## Best point", "",
                  f"Point {best.index} (`{best.name}`), written as `best.yaml`: "
                  + ", ".join(f"`{k}` = {v!r}" for k, v in best.params.items()) + ".", "",
                  _markdown_table(pd.DataFrame([{k: row[k] for k in shown}])), ""]
    else:
        lines += ["## Best point", "", "No point is feasible.", ""]
    if len(f):
        front = f[f["pareto"]].sort_values(first.figure)
        lines += [f"## Pareto front: {first.figure} against {second.figure}", "",
                  "![pareto](plots/pareto.png)", "",
                  _markdown_table(front[shown]) if len(front) else "empty (no feasible point)", "",
                  "## Sensitivity", "", "![sensitivity](plots/sensitivity.png)", "",
                  f"## Points (by {objectives[0]}; all of them in points.csv)", ""]
        objective = sweep.objectives[0]
        order = f.assign(_key=f[objective.figure].map(objective.key)).sort_values(["_key", "point"])
        lines += [_markdown_table(order[shown].head(40)), ""]
    if kept:
        lines += ["## Kept trials", "", "Full records (time series, motion) of: "
                  + ", ".join(f"[{n}](points/{n}/report.md)" for n in kept)
                  + f" (keep_motion: {sweep.keep_motion}).", ""]
    if notes:
        lines += ["## This run", ""] + [f"- {n}" for n in notes] + [""]
    lines += provenance_lines(prov)
    return "\n".join(lines)


def _finalize_kept(out_dir: Path, result: SweepResult, sweep: SweepConfig, prov: dict,
                   plots: bool, workers: int) -> list[str]:
    """Keep the folders of the best and front points (or all), each a complete evaluate
    output; drop the others."""
    root = out_dir / "points"
    best = result.best
    if sweep.keep_motion == "none":
        shutil.rmtree(root, ignore_errors=True)
        return []
    keep = [p for p in result.points if p is not None and p.name in set(result.figures["config"])] \
        if sweep.keep_motion == "all" else \
        ([best] if best is not None else []) + [p for p in result.front if p is not best]
    names = {p.name for p in keep}
    if root.is_dir():
        for folder in root.iterdir():
            if folder.name not in names:
                shutil.rmtree(folder, ignore_errors=True)
    kept = []
    for point in keep:
        store = RecordStore(root / point.name / "trials.jsonl")
        latest = {}
        for record in store.read():
            latest[(record["trajectory"], record["solver"], record["seed"], record["sim"])] = record
        if not latest:
            continue
        records = sorted(latest.values(), key=lambda r: r.get("index", 0))
        store.reset(records)
        write_outputs(root / point.name, records, [point.config], plots=plots and point is best,
                      prov=prov, workers=workers)
        kept.append(point.name)
    return kept


def write_sweep_outputs(out_dir: Path, sweep: SweepConfig, result: SweepResult, source: str,
                        prov: dict, plots: bool = True, workers: int = 1,
                        notes: list[str] | None = None) -> dict[str, Path]:
    """Write everything a sweep leaves (the module docstring lists it)."""
    out_dir = Path(out_dir)
    written = {}
    for name, frame in (("table1", result.table), ("points", result.figures)):
        write_csv_atomic(frame, out_dir / f"{name}.csv")
        path = out_dir / f"{name}.parquet"
        frame.astype({c: str for c in frame.columns if frame[c].dtype == object}).to_parquet(path, index=False)
        written.update({name: out_dir / f"{name}.csv", f"{name}_parquet": path})
    configs = {config_hash(p.config): p.config.model_dump(mode="json") for p in result.points if p is not None}
    write_text_atomic(json.dumps(configs, indent=1, sort_keys=True), out_dir / "configs.json")
    write_text_atomic(json.dumps(prov, indent=1), out_dir / "provenance.json")
    text = best_yaml(result, source)
    best_path = out_dir / "best.yaml"
    if text is not None:
        write_text_atomic(text, best_path)
    elif best_path.exists():
        best_path.unlink()
    kept = _finalize_kept(out_dir, result, sweep, prov, plots, workers) if not \
        result.evaluation.interrupted else []
    if plots and len(result.figures):
        plot_sensitivity(sweep, result.figures, out_dir / "plots")
        plot_pareto(sweep, result.figures, out_dir / "plots")
    summary = {
        "config": source, "kind": sweep.kind, "sweep": sweep.model_dump(mode="json"),
        "points": int(len(result.figures)), "trials": int(len(result.table)),
        "wall_s": round(result.wall_s, 3),
        "best": None if result.best is None else {"point": result.best.index, "config": result.best.name,
                                                  "params": result.best.params},
        "front": [p.index for p in result.front], "kept": kept,
    }
    write_text_atomic(json.dumps(summary, indent=1), out_dir / "sweep.json")
    all_notes = list(notes or []) + result.notes
    write_text_atomic(_report(sweep, result, source, prov, all_notes, kept), out_dir / "report.md")
    written["report"] = out_dir / "report.md"
    return written
