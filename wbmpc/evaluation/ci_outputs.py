"""Outputs a CI system reads: JUnit XML, a Markdown summary, and timings for benchmark history.

- :func:`junit_xml`: one ``<testsuite>`` per config; a test case per trial (its status: a
  ``<failure>`` for collision, divergence, degradation or truncation, an ``<error>`` for a trial
  that raised or crashed), per gate and row (the figure against the gate), and per row against
  the baseline when there is one. Valid against the JUnit schema of Jenkins / Surefire
  (``tests/schemas/junit.xsd`` in the repository).
- :func:`markdown_summary`: a first line that says what failed, Table I with the changes
  beyond the tolerance against the baseline, the gates, the regressions and missing rows, fit
  for a CI job summary or a pull-request comment.
- :func:`timing_json`: the "smaller is better" list of ``{name, unit, value}`` that benchmark
  history tools read (github-action-benchmark's ``customSmallerIsBetter``).
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET

import pandas as pd

from .baseline import ROW_KEY, TableDiff
from .config import ExperimentConfig
from .evaluate import failed_rows, timing_summary
from .wording import counted

__all__ = ["junit_xml", "markdown_summary", "timing_json", "write_ci_outputs"]

def _row_label(r) -> str:
    return f"{r['trajectory']}/{r['solver']}/seed {r['seed']}/{r['sim']}"


def _figures(r) -> str:
    return (f"mu_pos {r['mu_pos_m'] * 1e3:.4f} mm, sigma_pos {r['sigma_pos_m'] * 1e3:.4f} mm, "
            f"mu_rot {r['mu_rot_deg']:.4f} deg, sigma_rot {r['sigma_rot_deg']:.4f} deg, "
            f"max_pos {r['max_pos_m'] * 1e3:.4f} mm, status {r['status']}")


def _seconds(value) -> str:
    return f"{float(value):.3f}" if value is not None and math.isfinite(float(value)) else "0"


def junit_xml(records: list[dict], table: pd.DataFrame, configs: list[ExperimentConfig],
              diff: TableDiff | None = None) -> str:
    """The run as JUnit XML (see the module docstring)."""
    by_key = {tuple(rec[k] for k in ROW_KEY): rec for rec in records}
    failing = {tuple(r[k] for k in ROW_KEY) for _, r in failed_rows(table, configs).iterrows()}
    root = ET.Element("testsuites", name="wbmpc")
    totals = {"tests": 0, "failures": 0, "errors": 0}
    for config in configs:
        rows = table[table["config"] == config.name]
        suite = ET.SubElement(root, "testsuite", name=config.name)
        counts = {"tests": 0, "failures": 0, "errors": 0}
        wall = 0.0

        def case(classname: str, name: str, time: str = "0", failure: str | None = None,
                 error: str | None = None, kind: str = "", out: str = ""):
            counts["tests"] += 1
            element = ET.SubElement(suite, "testcase", name=name, classname=classname, time=time)
            if error is not None:
                counts["errors"] += 1
                ET.SubElement(element, "error", type=kind, message=error.splitlines()[0][:500]).text = error
            elif failure is not None:
                counts["failures"] += 1
                ET.SubElement(element, "failure", type=kind, message=failure[:500]).text = failure
            if out:
                ET.SubElement(element, "system-out").text = out

        for _, r in rows.iterrows():
            key = tuple(r[k] for k in ROW_KEY)
            record = by_key.get(key, {})
            seconds = record.get("wall_time_s") or 0.0
            wall += float(seconds) if math.isfinite(float(seconds)) else 0.0
            status = str(r["status"])
            message = f"{_row_label(r)}: status {status}"
            if status in ("error", "crashed"):
                case(f"{config.name}.trials", _row_label(r), _seconds(seconds),
                     error=f"{message}\n{record.get('error', '')}", kind=status)
            elif key in failing:
                case(f"{config.name}.trials", _row_label(r), _seconds(seconds),
                     failure=f"{message} ({_figures(r)})", kind=status, out=_figures(r))
            else:
                case(f"{config.name}.trials", _row_label(r), _seconds(seconds), out=_figures(r))
            for metric in ("mu_pos_m", "mu_rot_deg", "qp_failures"):
                limit = getattr(config.gates, metric)
                if limit is None:
                    continue
                value = r[metric]
                name = f"{metric} <= {limit:g}: {_row_label(r)}"
                if value <= limit:
                    case(f"{config.name}.gates", name, out=f"{metric} = {value:.6g}")
                else:
                    case(f"{config.name}.gates", name, kind="gate",
                         failure=f"{_row_label(r)}: {metric} = {value:.6g} > gate {limit:g}")
            if diff is not None and key not in diff.new_rows:
                regressions = [c.describe() for c in diff.regressions if c.row == key]
                regressions += [f"status {a} -> {b}" for k, a, b in diff.status_regressions if k == key]
                name = f"against the baseline: {_row_label(r)}"
                if regressions:
                    case(f"{config.name}.regression", name, kind="regression",
                         failure="\n".join(regressions))
                else:
                    case(f"{config.name}.regression", name)
        if diff is not None:
            for key in diff.missing_rows:
                if key[0] == config.name:
                    _, trajectory, solver, seed, sim = key
                    case(f"{config.name}.regression",
                         f"against the baseline: {trajectory}/{solver}/seed {seed}/{sim}",
                         kind="missing", failure="this row is in the baseline but was not run")
        suite.set("tests", str(counts["tests"]))
        suite.set("failures", str(counts["failures"]))
        suite.set("errors", str(counts["errors"]))
        suite.set("time", _seconds(wall))
        for k in totals:
            totals[k] += counts[k]
    for k, v in totals.items():
        root.set(k, str(v))
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def _cell(value, scale: float, digits: int, change=None) -> str:
    """A figure, with its change against the baseline where that exceeds the tolerance."""
    if value is None or not math.isfinite(float(value)):
        return "–"
    text = f"{float(value) * scale:.{digits}f}"
    if change is not None and math.isfinite(change.delta) and change.verdict != "same":
        mark = {"regression": " ❌", "improvement": " ✅"}[change.verdict]
        text += f" ({change.delta * scale:+.{digits}f}{mark})"
    return text


def markdown_summary(table: pd.DataFrame, configs: list[ExperimentConfig], gate_failures: list[str],
                     diff: TableDiff | None = None, provenance: dict | None = None,
                     baseline_name: str = "") -> str:
    """Table I (with the changes beyond the tolerance against the baseline in parentheses),
    gates, regressions; the first line says what failed."""
    failing = failed_rows(table, configs)
    reasons = []
    if len(failing):
        reasons.append(f"{counted(len(failing), 'trial')} failed")
    if gate_failures:
        reasons.append(counted(len(gate_failures), "gate miss"))
    if diff is not None:
        reasons += diff.failure_counts()
    out = [f"## wbmpc evaluation: FAILED: {', '.join(reasons)}" if reasons
           else "## wbmpc evaluation: passed", ""]
    if diff is not None:
        out += [f"Against the baseline{f' ({baseline_name})' if baseline_name else ''}: a change "
                "beyond the config's tolerance is in parentheses, ❌ a regression, ✅ an "
                "improvement; the others are within it. Positions in mm, rotations in degrees.", ""]
    for config in configs:
        rows = table[table["config"] == config.name]
        out += [f"### {config.name}", "",
                "| trajectory | solver | seed | plant | μ pos [mm] | σ pos [mm] | μ rot [°] | σ rot [°] | status |",
                "|---|---|---|---|---:|---:|---:|---:|---|"]
        for _, r in rows.iterrows():
            key = tuple(r[k] for k in ROW_KEY)

            def change(column):
                return diff.change_of(key, column) if diff is not None else None

            out.append(f"| {r['trajectory']} | {r['solver']} | {r['seed']} | {r['sim']} | "
                       f"{_cell(r['mu_pos_m'], 1e3, 3, change('mu_pos_m'))} | "
                       f"{_cell(r['sigma_pos_m'], 1e3, 3, change('sigma_pos_m'))} | "
                       f"{_cell(r['mu_rot_deg'], 1, 4, change('mu_rot_deg'))} | "
                       f"{_cell(r['sigma_rot_deg'], 1, 4, change('sigma_rot_deg'))} | {r['status']} |")
        out.append("")
    out += ["### Gates", ""] + ([f"- ❌ {m}" for m in gate_failures] or ["- all gates passed"]) + [""]
    if len(failing):
        out += ["### Trials that failed", ""]
        out += [f"- {r['config']}/{_row_label(r)}: **{r['status']}**" for _, r in failing.iterrows()]
        out.append("")
    if diff is not None:
        out += ["### Against the baseline", ""] + [f"- {line}" for line in diff.summary_lines()] + [""]
    if provenance:
        out += [f"<sub>wbmpc {provenance.get('wbmpc')}, commit {provenance.get('git_commit')}, "
                f"{provenance.get('machine')}, {provenance.get('date')}</sub>", ""]
    return "\n".join(out)


def timing_json(records: list[dict]) -> str:
    """Per config and solver, the pooled MPC update median and p95 and the QP median [ms], as a
    "smaller is better" benchmark list."""
    entries = []
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in records:
        groups.setdefault((r["config"], r["solver"]), []).append(r)
    for (config, solver), group in groups.items():
        timing = timing_summary(group)
        for key, label in (("mpc_step_ms_median", "MPC update median"),
                           ("mpc_step_ms_p95", "MPC update p95"), ("qp_ms_median", "QP median")):
            value = timing[key]
            if math.isfinite(value):
                entries.append({"name": f"{config} {solver}: {label}", "unit": "ms",
                                "value": round(value, 6)})
    return json.dumps(entries, indent=2) + "\n"


def write_ci_outputs(result, configs: list[ExperimentConfig], prov: dict, baseline,
                     junit_file=None, summary_file=None, timing_file=None):
    """The diff against ``baseline`` (``(table, folder)`` of :func:`~wbmpc.evaluation.baseline.
    read_table`, or None) and the CI files asked for (JUnit XML, Markdown summary, timing JSON);
    returns the diff (None without a baseline)."""
    from .baseline import diff_tables
    from .record_store import write_text_atomic

    diff = None
    if baseline is not None:
        base_table, _ = baseline
        diff = diff_tables(base_table, result.table, {c.name: c.gates.regression for c in configs})
    if junit_file is not None:
        write_text_atomic(junit_xml(result.records, result.table, configs, diff), junit_file)
    if summary_file is not None:
        write_text_atomic(markdown_summary(result.table, configs, result.gate_failures, diff, prov,
                                           str(baseline[1]) if baseline else ""), summary_file)
    if timing_file is not None:
        write_text_atomic(timing_json(result.records), timing_file)
    return diff
