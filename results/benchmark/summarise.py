"""Tables of docs/benchmarks.md ("QP backends") from the `wbmpc bench --out` files here.

    python results/benchmark/summarise.py

Per (solver, N): the median over the full runs (backends_run*.jsonl, N in {10, 20, 40, 80})
of each run's median update time [ms]. The N = 20 ratio to riccati is taken within each run
(both measured minutes apart on the same machine state), over the full runs and the extra
N = 20 runs (backends_n20_run*.jsonl); the table gives its median and range over runs.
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


full = load("backends_run*.jsonl")
n20 = full + load("backends_n20_run*.jsonl")

by = collections.defaultdict(lambda: collections.defaultdict(list))
for run in full:
    for r in run:
        by[r["solver"]][r["N"]].append(r)
print(f"Full runs: {len(full)}; medians over runs of each run's median [ms].\n")
print("| solver | N = 10 | N = 20 | N = 40 | N = 80 | N = 20: p95 | linearise | QP |")
print("|---|---:|---:|---:|---:|---:|---:|---:|")
for solver in sorted(by, key=lambda s: median(r["update_ms_median"] for r in by[s][20])):
    d = by[solver]
    cells = [f"{median(r['update_ms_median'] for r in d[n]):.2f}" if d[n] else "–" for n in STEPS]
    stats = [f"{median(r[k] for r in d[20]):.2f}" for k in ("update_ms_p95", "linearize_ms_median",
                                                            "qp_ms_median")]
    print(f"| {solver} | " + " | ".join(cells + stats) + " |")

ratios, updates = collections.defaultdict(list), collections.defaultdict(list)
for run in n20:
    at20 = {r["solver"]: r["update_ms_median"] for r in run if r["N"] == 20}
    for solver, value in at20.items():
        ratios[solver].append(value / at20["riccati"])
        updates[solver].append(value)
print(f"\nN = 20 over {len(n20)} runs.\n")
print("| solver | update [ms], median | range | × riccati, median | range |")
print("|---|---:|---:|---:|---:|")
for solver in sorted(ratios, key=lambda s: median(ratios[s])):
    u, q = updates[solver], ratios[solver]
    print(f"| {solver} | {median(u):.2f} | {min(u):.2f}–{max(u):.2f} | {median(q):.2f} | "
          f"{min(q):.2f}–{max(q):.2f} |")
