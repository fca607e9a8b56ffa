"""The error budget: how much of the tracking error each hardware error source causes.

``wbmpc budget CONFIG`` runs the config's trials (its trajectories, seeds and solvers) in
``2 S + 2`` cases of its ``hardware:`` section's S sources (4 for two), as points of one sweep
(:mod:`wbmpc.evaluation.sweep`: the executors, crash isolation and ``--resume`` are the sweep's):

- ``ideal``: no source (the plant alone);
- ``only <source>``: each source alone;
- ``all``: every source;
- ``without <source>``: every source but one.

Per trajectory and case the figures are the means over the seeds of Table I's μ_pos [m] and
μ_rot [deg]. A source's **contribution** is the growth of the squared error it causes alone,
``c_s = mu(only s)^2 - mu(ideal)^2`` (independent error sources add in squares); its **share**
is ``c_s / sum(c)`` (negative contributions count as 0), and the **root-sum-square check**
compares ``sqrt(mu(ideal)^2 + sum(c))`` with ``mu(all)``: far apart, the sources interact (one
masks or amplifies another) and the ``without`` cases say how (``mu(all) - mu(without s)``:
what removing s would gain).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import ConfigError
from ..sim.hardware import SOURCES
from .sweep_config import SweepAxis, SweepConfig
from .sweep_points import SweepPoint, make_point
from .yaml_loader import ConfigFile

__all__ = ["BudgetCase", "budget_cases", "budget_points", "budget_sweep", "budget_tables",
           "top_sources", "PAPER_TABLE_I"]

#: The paper's Table I, by the bundled experiment's trajectory names (rows 1-6 in its order):
#: (mu_pos [m], sigma_pos [m], mu_rot [deg], sigma_rot [deg]).
PAPER_TABLE_I = {
    "horizontal_mid": (0.0156, 0.0035, 2.3981, 0.5039),
    "horizontal_low": (0.0184, 0.0111, 2.3668, 0.5848),
    "horizontal_high": (0.0150, 0.0036, 2.4146, 0.5038),
    "diagonal_rising": (0.0155, 0.0031, 2.4924, 0.5349),
    "vertical": (0.0208, 0.0042, 3.1252, 0.7177),
    "lateral_long": (0.0170, 0.0039, 2.7039, 0.5628),
}


@dataclass(frozen=True)
class BudgetCase:
    """One case of the budget: its name (``ideal``, ``only servo``, ``all``, ``without
    servo``), its kind and the sources switched on."""

    name: str
    kind: str
    source: str | None
    sources: tuple[str, ...]


def budget_cases(sources: tuple[str, ...]) -> list[BudgetCase]:
    """The ``2 S + 2`` cases of S sources (in :data:`~wbmpc.sim.hardware.SOURCES` order; with
    one source ``ideal`` and ``only``, with two no ``without`` cases: those are the ``only``
    ones)."""
    sources = tuple(s for s in SOURCES if s in sources)
    cases = [BudgetCase("ideal", "ideal", None, ())]
    cases += [BudgetCase(f"only {s}", "only", s, (s,)) for s in sources]
    if len(sources) > 1:
        cases.append(BudgetCase("all", "all", None, sources))
    if len(sources) > 2:  # with two sources, all but one is the other alone: not run twice
        cases += [BudgetCase(f"without {s}", "without", s, tuple(x for x in sources if x != s))
                  for s in sources]
    return cases


def budget_points(cf: ConfigFile, sources: tuple[str, ...], seeds: int | None = None
                  ) -> tuple[list[BudgetCase], list[SweepPoint]]:
    """The budget's cases and their points (configs), ``seeds`` seeds each (default: the
    config's)."""
    cases = budget_cases(sources)
    points = []
    for i, case in enumerate(cases):
        params = {"hardware.sources": list(case.sources)}
        if seeds is not None:
            params["simulation.seeds"] = list(range(seeds))
        points.append(make_point(cf, i, params))
    return cases, points


def budget_sweep(cases: list[BudgetCase]) -> SweepConfig:
    """The sweep the budget runs (a zip over ``hardware.sources``; no motion kept)."""
    return SweepConfig(kind="zip", axes=[SweepAxis(path="hardware.sources",
                                                   values=[list(c.sources) for c in cases])],
                       keep_motion="none")


def check_budget_config(cf: ConfigFile) -> None:
    """Refuse a config without a ``hardware:`` section (nothing to budget)."""
    if cf.config.hardware is None:
        raise ConfigError([(cf.location(("hardware",)),
                            "wbmpc budget needs a hardware: section (the error sources to "
                            "budget; see docs/hardware.md)")])


def budget_tables(cases: list[BudgetCase], points: list[SweepPoint], table: pd.DataFrame
                  ) -> tuple[pd.DataFrame, pd.DataFrame]:
    """``(cases, shares)`` from the trials' Table I rows.

    ``cases``: one row per trajectory and case: ``mu_pos_m``, ``mu_rot_deg`` (means over the
    seeds), their standard deviations over the seeds, the trials and how many were not ok.
    ``shares``: one row per trajectory and source: its contribution [m^2, deg^2] and share
    (position, rotation), the gain of removing it from ``all``, and per trajectory the
    root-sum-square prediction beside ``all``.
    """
    by_point = {p.name: (case, p) for case, p in zip(cases, points)}
    rows = []
    if not len(table):  # an interrupted budget before its first trial
        table = pd.DataFrame(columns=["config", "trajectory", "status", "mu_pos_m", "mu_rot_deg"])
    for (config, trajectory), group in table.groupby(["config", "trajectory"], sort=False):
        case, _ = by_point[config]
        ok = group[group["status"] == "ok"]
        rows.append({"trajectory": trajectory, "case": case.name, "kind": case.kind,
                     "source": case.source or "", "sources": ", ".join(case.sources),
                     "mu_pos_m": ok["mu_pos_m"].mean(), "mu_pos_sd_m": ok["mu_pos_m"].std(ddof=0),
                     "mu_rot_deg": ok["mu_rot_deg"].mean(),
                     "mu_rot_sd_deg": ok["mu_rot_deg"].std(ddof=0),
                     "trials": len(group), "not_ok": int((group["status"] != "ok").sum())})
    frame = pd.DataFrame(rows, columns=_CASE_COLUMNS)
    shares = []
    sets = {frozenset(c.sources): c.name for c in cases}  # a case by its sources
    every = frozenset(s for c in cases for s in c.sources)
    for trajectory, group in frame.groupby("trajectory", sort=False):
        get = {r["case"]: r for r in group.to_dict("records")}
        ideal, everything = get.get("ideal"), get.get(sets.get(every, "all"))
        if ideal is None:
            continue
        contributions = {}
        for case in cases:
            if case.kind == "only" and case.name in get:
                contributions[case.source] = (
                    get[case.name]["mu_pos_m"] ** 2 - ideal["mu_pos_m"] ** 2,
                    get[case.name]["mu_rot_deg"] ** 2 - ideal["mu_rot_deg"] ** 2)
        total_pos = sum(max(c[0], 0.0) for c in contributions.values())
        total_rot = sum(max(c[1], 0.0) for c in contributions.values())
        rss_pos = float(np.sqrt(ideal["mu_pos_m"] ** 2 + total_pos))
        rss_rot = float(np.sqrt(ideal["mu_rot_deg"] ** 2 + total_rot))
        for source, (c_pos, c_rot) in contributions.items():
            without = get.get(sets.get(every - {source}, f"without {source}"))
            shares.append({
                "trajectory": trajectory, "source": source,
                "alone_pos_m": get[f"only {source}"]["mu_pos_m"],
                "alone_rot_deg": get[f"only {source}"]["mu_rot_deg"],
                "contribution_pos_m2": c_pos, "contribution_rot_deg2": c_rot,
                "share_pos": max(c_pos, 0.0) / total_pos if total_pos > 0 else 0.0,
                "share_rot": max(c_rot, 0.0) / total_rot if total_rot > 0 else 0.0,
                "removal_gain_pos_m": (everything["mu_pos_m"] - without["mu_pos_m"])
                if everything is not None and without is not None else np.nan,
                "removal_gain_rot_deg": (everything["mu_rot_deg"] - without["mu_rot_deg"])
                if everything is not None and without is not None else np.nan,
                "ideal_pos_m": ideal["mu_pos_m"], "ideal_rot_deg": ideal["mu_rot_deg"],
                "rss_pos_m": rss_pos, "rss_rot_deg": rss_rot,
                "all_pos_m": everything["mu_pos_m"] if everything is not None else np.nan,
                "all_rot_deg": everything["mu_rot_deg"] if everything is not None else np.nan,
            })
    return frame, pd.DataFrame(shares, columns=_SHARE_COLUMNS)


_CASE_COLUMNS = ["trajectory", "case", "kind", "source", "sources", "mu_pos_m", "mu_pos_sd_m",
                 "mu_rot_deg", "mu_rot_sd_deg", "trials", "not_ok"]
_SHARE_COLUMNS = ["trajectory", "source", "alone_pos_m", "alone_rot_deg", "contribution_pos_m2",
                  "contribution_rot_deg2", "share_pos", "share_rot", "removal_gain_pos_m",
                  "removal_gain_rot_deg", "ideal_pos_m", "ideal_rot_deg", "rss_pos_m",
                  "rss_rot_deg", "all_pos_m", "all_rot_deg"]


def top_sources(shares: pd.DataFrame, column: str = "share_pos", n: int = 3) -> list[tuple[str, float]]:
    """The ``n`` sources of the largest mean share over the trajectories (name, mean share)."""
    if not len(shares):
        return []
    mean = shares.groupby("source", sort=False)[column].mean().sort_values(ascending=False)
    return [(s, float(v)) for s, v in mean.head(n).items()]


def write_budget_outputs(out_dir: Path, cases_table: pd.DataFrame, shares: pd.DataFrame,
                         trials: pd.DataFrame, source: str, prov: dict, command: str,
                         plots: bool = True) -> dict[str, Path]:
    """``budget.csv`` (trajectory x case), ``shares.csv`` (trajectory x source),
    ``table1.csv`` (every trial), ``budget.md`` and ``plots/budget.png``."""
    import json

    from .record_store import write_csv_atomic, write_text_atomic

    out_dir = Path(out_dir)
    written = {}
    for name, frame in (("budget", cases_table), ("shares", shares), ("table1", trials)):
        write_csv_atomic(frame, out_dir / f"{name}.csv")
        written[name] = out_dir / f"{name}.csv"
    write_text_atomic(json.dumps(prov, indent=1), out_dir / "provenance.json")
    if plots and len(shares):
        written["plot"] = plot_budget(cases_table, shares, out_dir / "plots" / "budget.png")
    write_text_atomic(budget_markdown(cases_table, shares, source, prov, command), out_dir / "budget.md")
    written["report"] = out_dir / "budget.md"
    return written


def budget_markdown(cases_table: pd.DataFrame, shares: pd.DataFrame, source: str, prov: dict,
                    command: str) -> str:
    """The budget report: the top sources, per trajectory the cases beside the paper's row,
    the shares and the root-sum-square check."""
    lines = [f"# Error budget: {source}", ""]
    top = top_sources(shares)
    top_rot = top_sources(shares, "share_rot")
    if top:
        lines += ["Largest sources of the position error (mean share over the trajectories): "
                  + ", ".join(f"{s} {v:.0%}" for s, v in top) + ".",
                  "Of the rotation error: " + ", ".join(f"{s} {v:.0%}" for s, v in top_rot) + ".", ""]
    lines += ["A source's contribution is the growth of the squared mean error it causes alone "
              "(mu(only s)^2 - mu(ideal)^2); its share is its part of the sum. The "
              "root-sum-square (RSS) of the ideal error and the contributions is the prediction "
              "for all sources together if they were independent; 'removing it' is "
              "mu(all) - mu(without s). Means over the seeds; mm and degrees.", ""]
    for trajectory, group in cases_table.groupby("trajectory", sort=False):
        paper = PAPER_TABLE_I.get(trajectory)
        lines += [f"## {trajectory}", ""]
        if paper is not None:
            lines += [f"Paper (Table I): mu_pos {paper[0] * 1e3:.1f} mm, mu_rot {paper[2]:.2f} deg.", ""]
        lines += ["| case | mu_pos [mm] | sd over seeds | mu_rot [deg] | sd over seeds | trials | not ok |",
                  "|---|---:|---:|---:|---:|---:|---:|"]
        for r in group.to_dict("records"):
            lines.append(f"| {r['case']} | {r['mu_pos_m'] * 1e3:.2f} | {r['mu_pos_sd_m'] * 1e3:.2f} | "
                         f"{r['mu_rot_deg']:.3f} | {r['mu_rot_sd_deg']:.3f} | {r['trials']} | {r['not_ok']} |")
        rows = shares[shares["trajectory"] == trajectory] if len(shares) else shares
        if len(rows):
            lines += ["", "| source | alone [mm] | share (pos) | removing it [mm] | alone [deg] | share (rot) | removing it [deg] |",
                      "|---|---:|---:|---:|---:|---:|---:|"]
            for r in rows.to_dict("records"):
                lines.append(f"| {r['source']} | {r['alone_pos_m'] * 1e3:.2f} | {r['share_pos']:.0%} | "
                             f"{r['removal_gain_pos_m'] * 1e3:+.2f} | {r['alone_rot_deg']:.3f} | "
                             f"{r['share_rot']:.0%} | {r['removal_gain_rot_deg']:+.3f} |")
            first = rows.iloc[0]
            lines += ["", f"RSS check: predicted {first['rss_pos_m'] * 1e3:.2f} mm / "
                          f"{first['rss_rot_deg']:.3f} deg, all sources {first['all_pos_m'] * 1e3:.2f} mm / "
                          f"{first['all_rot_deg']:.3f} deg."]
        lines.append("")
    lines += ["## Provenance", "", f"- command: `{command}`",
              *[f"- {k}: {v}" for k, v in prov.items() if not isinstance(v, (dict, list))], ""]
    return "\n".join(lines)


def plot_budget(cases_table: pd.DataFrame, shares: pd.DataFrame, path: Path) -> Path:
    """Stacked bars per trajectory (position and rotation): the ideal plant's squared error and
    each source's contribution, as parts of the RSS bar (heights in mm and degrees, each part
    its share of the squares); a marker at all sources' measured error and, for the paper's
    trajectories, at Table I's."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    trajectories = list(dict.fromkeys(shares["trajectory"]))
    sources = list(dict.fromkeys(shares["source"]))
    colours = plt.get_cmap("tab10")
    fig, axes = plt.subplots(1, 2, figsize=(13, 5.2), constrained_layout=True)
    for ax, (unit, scale, key, ideal_key, rss_key, all_key, paper_index, label) in zip(axes, (
            ("mm", 1e3, "contribution_pos_m2", "ideal_pos_m", "rss_pos_m", "all_pos_m", 0, "position"),
            ("deg", 1.0, "contribution_rot_deg2", "ideal_rot_deg", "rss_rot_deg", "all_rot_deg", 2, "rotation"))):
        x = np.arange(len(trajectories))
        for i, trajectory in enumerate(trajectories):
            rows = shares[shares["trajectory"] == trajectory].set_index("source")
            ideal2 = rows[ideal_key].iloc[0] ** 2
            parts = [("ideal plant", ideal2)] + [(s, max(rows.loc[s, key], 0.0)) for s in sources]
            total = sum(v for _, v in parts)
            height = rows[rss_key].iloc[0] * scale
            bottom = 0.0
            for j, (name, value) in enumerate(parts):
                part = height * value / total if total > 0 else 0.0
                ax.bar(i, part, bottom=bottom, width=0.6, color="0.75" if j == 0 else colours(j - 1),
                       edgecolor="white", linewidth=0.5, label=name if i == 0 else None)
                bottom += part
            ax.plot(i, rows[all_key].iloc[0] * scale, marker="D", color="black", linestyle="none",
                    label="all sources (measured)" if i == 0 else None)
            paper = PAPER_TABLE_I.get(trajectory)
            if paper is not None:
                ax.plot(i, paper[paper_index] * (1e3 if paper_index == 0 else 1.0), marker="*",
                        markersize=12, color="crimson", linestyle="none",
                        label="paper, Table I" if i == 0 else None)
        ax.set_xticks(x, trajectories, rotation=25, ha="right")
        ax.set_ylabel(f"mean {label} error [{unit}]")
        ax.set_title(f"{label}: the RSS bar split into the sources' shares", fontsize=10)
        ax.grid(axis="y", alpha=0.3)
    axes[1].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
