"""The "One MPC update" table of docs/benchmarks.md from the `wbmpc bench --out` files here.

    python results/benchmark/update_table.py "update_run*.jsonl" update_ur5.jsonl update_panda.jsonl

One row per (run, solver): the update median at each N without the obstacle term (the wall
of configs/airbrush.yaml; "bare"), its ratio to the pinocchio floor measured in the same run,
t(80) / t(20), the update with the wall's term at N = 20 (– for a config without obstacles),
and the kernels' load time.
"""

import json
import sys
from pathlib import Path

HERE = Path(__file__).parent
STEPS = (10, 20, 40, 80)

print("| run | solver | N = 10 | N = 20 | N = 40 | N = 80 | N = 20 / floor | t(80) / t(20) "
      "| N = 20 with the wall | floor at N = 20 | kernels loaded [s] |")
print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
for pattern in sys.argv[1:] or ["update_run*.jsonl"]:
    for path in sorted(HERE.glob(pattern)):
        rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
        for solver in dict.fromkeys(r["solver"] for r in rows):
            by_n = {r["N"]: r for r in rows if r["solver"] == solver}
            # a config without obstacles: its update is the bare one
            bare = {n: by_n[n].get("update_ms_median_without_obstacles", by_n[n]["update_ms_median"])
                    for n in STEPS if n in by_n}
            r20 = by_n[20]
            cells = [f"{bare[n]:.3f}" if n in bare else "–" for n in STEPS]
            print(f"| {path.stem} | {solver} | " + " | ".join(cells)
                  + f" | {bare[20] / r20['floor_ms']:.2f}"
                  + (f" | {bare[80] / bare[20]:.2f}" if 80 in bare else " | –")
                  + (f" | {r20['update_ms_median']:.3f}" if "obstacles" in r20 else " | –")
                  + f" | {r20['floor_ms']:.3f} | {r20['compile_s']:.1f} |")
