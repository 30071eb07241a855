"""Sweep scaling on one machine (``make scaling``): wall time of the same cells with 1 and 2
workers on the local pool and on Ray, and the speed-up of 2 workers against 1.

Each run also gives its cells' median env step: a shared virtual machine's speed drifts by up to
2x within a measurement (a MuJoCo step of 1,027 µs in one cell, 459 µs in the next, one worker),
and a speed-up is only read together with the step times of both runs."""
from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from mortar_bench.harness.results import read_cells
from mortar_bench.io import read_json, write_atomic


def measure(folder: Path) -> dict[str, Any]:
    """``folder/times.txt`` lines ``EXECUTOR WORKERS END START`` and each run's cell files."""
    runs, ceiling = [], None
    for line in (folder / "times.txt").read_text().split("\n"):
        if not line.strip():
            continue
        if line.startswith("ceiling"):
            _, start, one, two = (float(x) if i else x for i, x in enumerate(line.split()))
            # two copies of a one-process job at once, against one alone: what 2 workers can reach here
            ceiling = {"one_process_seconds": one - start, "two_processes_seconds": two - one,
                       "speedup_ceiling": 2 * (one - start) / (two - one)}
            continue
        executor, workers, end, start = line.split()
        cells = read_cells(folder / f"{executor}{workers}" / "cells")
        runs.append({"executor": executor, "workers": int(workers), "wall_seconds": float(end) - float(start),
                     "cells": len(cells), "done": sum(c["status"] == "done" for c in cells),
                     "cell_seconds": sorted(round(c["seconds"], 1) for c in cells),
                     "env_step_median_us": sorted(round(c["methods"]["none"]["step_time"]["median_us"])
                                                  for c in cells if c["status"] == "done")})
    by = {(r["executor"], r["workers"]): r["wall_seconds"] for r in runs}
    speedup = {e: by[(e, 1)] / by[(e, 2)] for e in ("local", "ray") if (e, 1) in by and (e, 2) in by}
    machine = next(iter(read_cells(folder / f"{runs[0]['executor']}{runs[0]['workers']}" / "cells")), {}).get("machine")
    return {"runs": runs, "speedup_2_vs_1": speedup, "ceiling": ceiling, "machine": machine,
            "command": "make scaling (mortar-bench sweep --backends mujoco --tasks ball_catch --algos ppo,trpo "
                       "--seeds 2 --profile quick --executor E --jobs N, each from an empty cache)"}


def scaling_table(path: str | Path) -> str:
    data = read_json(path, "the scaling summary of `make scaling`", "Make it with: make scaling", keys=("runs",))
    lines = ["| executor | workers | cells | wall time | speed-up vs 1 worker | env step per cell, median µs |",
             "|---|---|---|---|---|---|"]
    base = {r["executor"]: r["wall_seconds"] for r in data["runs"] if r["workers"] == 1}
    for r in data["runs"]:
        steps = ", ".join(str(us) for us in r.get("env_step_median_us", [])) or "–"
        lines.append(f"| {r['executor']} | {r['workers']} | {r['done']}/{r['cells']} | {r['wall_seconds'] / 60:.1f} min | "
                     f"{base[r['executor']] / r['wall_seconds']:.2f}× | {steps} |")
    ceiling = data.get("ceiling")
    if ceiling:
        lines.append(f"\nThe machine's own ceiling in the same session: one rollout alone {ceiling['one_process_seconds']:.1f} s, "
                     f"two at once {ceiling['two_processes_seconds']:.1f} s, so 2 workers can reach "
                     f"{ceiling['speedup_ceiling']:.2f}× at most.")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """``python -m mortar_bench.report.scaling RUNS_DIR OUT.json``."""
    folder, out = (sys.argv[1:] if argv is None else argv)[:2]
    write_atomic(out, json.dumps(measure(Path(folder)), indent=1) + "\n")
    sys.stdout.write(scaling_table(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
