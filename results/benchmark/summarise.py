"""The QP-backend tables of docs/benchmarks.md from the `wbmpc bench --out` files here.

    python results/benchmark/summarise.py

Soft limits (``backends_run*.jsonl``, every usable solver, N in {10, 20, 40, 80}): per (solver,
N) the median over runs of each run's median update time [ms], and at N = 20 the ratio to
riccati taken within each run (both measured minutes apart on the same machine state).
Hard limits (``qp_hard.jsonl``, configs/airbrush_hard.yaml): per backend at N = 20 the update,
the backend call, the policy's gains, the QP refresh and the median interior-point
iterations, then the update over N for the backends measured at every N.
"""

import collections
import json
import statistics
from pathlib import Path

HERE = Path(__file__).parent
STEPS = (10, 20, 40, 80)


def load(pattern):
    return [[json.loads(line) for line in path.read_text().splitlines() if line.strip()]
            for path in sorted(HERE.glob(pattern))]


def median(values):
    return statistics.median(values)


runs = load("backends_run*.jsonl")
by = collections.defaultdict(lambda: collections.defaultdict(list))
ratios = collections.defaultdict(list)
for run in runs:
    at20 = {r["solver"]: r["update_ms_median"] for r in run if r["N"] == 20}
    for r in run:
        by[r["solver"]][r["N"]].append(r)
    for solver, value in at20.items():
        ratios[solver].append(value / at20["riccati"])
if runs:
    print(f"Soft limits, {len(runs)} run(s); medians over runs of each run's median [ms].\n")
    print("| solver | N = 10 | N = 20 | N = 40 | N = 80 | N = 20: p95 | linearise | QP call "
          "| × riccati at N = 20 |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for solver in sorted(by, key=lambda s: median(ratios[s])):
        d = by[solver]
        cells = [f"{median(r['update_ms_median'] for r in d[n]):.2f}" if d[n] else "–" for n in STEPS]
        stats = [f"{median(r[k] for r in d[20]):.2f}" for k in ("update_ms_p95", "linearize_ms_median",
                                                                "qp_ms_median")]
        q = ratios[solver]
        spread = f" ({min(q):.2f}–{max(q):.2f})" if len(q) > 1 else ""
        print(f"| {solver} | " + " | ".join(cells + stats) + f" | {median(q):.2f}{spread} |")

hard = [json.loads(line) for line in (HERE / "qp_hard.jsonl").read_text().splitlines()
        if line.strip()] if (HERE / "qp_hard.jsonl").exists() else []
if hard:
    at20 = {r["solver"]: r for r in hard if r["N"] == 20}
    print("\nHard limits, N = 20 [ms]:\n")
    print("| backend | update | linearise | QP call | gains | QP refresh | iterations | active share |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for solver, r in sorted(at20.items(), key=lambda item: item[1]["update_ms_median"]):
        iterations = r.get("qp_iterations_median", -1)
        print(f"| {solver} | {r['update_ms_median']:.2f} | {r['linearize_ms_median']:.2f} | "
              f"{r['qp_ms_median']:.2f} | {r['gains_ms_median']:.2f} | "
              f"{r['transcription_ms_median']:.2f} | {iterations:.0f} | "
              f"{r.get('active_share', 0):.2f} |".replace("| -1 |", "| – |"))
    over_n = collections.defaultdict(dict)
    for r in hard:
        over_n[r["solver"]][r["N"]] = r
    full = {s: d for s, d in over_n.items() if all(n in d for n in STEPS)}
    if full:
        print("\nHard limits over N: update (QP call) [ms]:\n")
        print("| backend | N = 10 | N = 20 | N = 40 | N = 80 |")
        print("|---|---:|---:|---:|---:|")
        for solver, d in full.items():
            print(f"| {solver} | " + " | ".join(f"{d[n]['update_ms_median']:.2f} ({d[n]['qp_ms_median']:.2f})"
                                               for n in STEPS) + " |")
