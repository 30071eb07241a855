"""What the paper-scale grid would cost on a cluster, from costs measured here.

Grid: 5 tasks (8 task × spec pairs) × PPO and TRPO × 3 backends × 3 pipeline seeds × 5 faults
(push has no point_reach) × 7 methods, at the ``paper`` profile (5000 noisy trajectories per
policy and seed, 200 evaluation episodes per method). Measured inputs:

- per control step, policy inference + environment step, and each method's repair call (mean),
  from cell files of ``make scaling`` (quick profile, one worker, nothing else running);
- the optimisers' repair calls, which those cells do not run, from ``make bench``'s
  per-repairer medians, at MORTAR's measured repair rate;
- the fits, from those cells' time not spent in episodes, scaled by the dataset size.

A sweep's longest single job bounds its wall time from below however many cores there are:
a 5000-trajectory dataset is collected by one worker.

The same costs also price the committed grid (``results/cells``: its backends, cells and faults,
at the ``standard`` profile) with all seven methods on this machine's own cores, which is what
running every method on it here would take: its cells were made on another CPU and do not replay
here, so they would be made anew."""
from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mortar_bench.harness.profiles import PROFILES
from mortar_bench.harness.results import read_cells
from mortar_bench.io import read_json
from mortar_bench.report.speed import repairer_rows
from mortar_bench.tasks import TASKS

METHODS = ("none", "safeexp", "mortar", "nm3", "nm100", "co3", "co100")
FAULTS = ("none", "action-noise", "obs-noise", "delay", "push")
SEEDS, ALGOS = 3, 2
NODES, CORES = 16, 16
NOISE_PROBES = 6  # typical probes of the noise search (doubling from 0.05, then bisection)
BACKENDS = ("mujoco", "pybullet", "robosuite")
#: where `make bench` has no robosuite rows: robosuite 1.5.2's own Panda Lift at 60 Hz runs about
#: 400 control steps/s on one core here, so 2.5 ms a step with a policy (an assumption)
ROBOSUITE_STEP_US = 2500.0


def grid_cells() -> int:
    pairs = sum(len(t.specs) for t in TASKS.values())
    pushable = sum(len(t.specs) for t in TASKS.values() if t.pushable is not None)
    per_fault = {f: (pushable if f == "push" else pairs) for f in FAULTS}
    return sum(per_fault.values()) * ALGOS * 3 * SEEDS


def measured_costs(cells: list[dict], bench: dict, rate_cells: list[dict] | None = None) -> dict[str, Any]:
    """Seconds per step (policy + env step), per repair call per method, and per fit pair;
    MORTAR's repair rate from ``rate_cells`` (the grid's cells: more tasks) when given."""
    done = [c for c in cells if c["status"] == "done"]
    step = float(np.mean([(c["methods"]["none"]["policy_time"]["mean_us"] + c["methods"]["none"]["step_time"]["mean_us"])
                          for c in done])) * 1e-6
    repair = {m: float(np.mean([c["methods"][m]["repair_time"]["mean_us"] for c in done if m in c["methods"]])) * 1e-6
              for m in ("none", "safeexp", "mortar")}
    rated = [c for c in (rate_cells or done) if c["status"] == "done" and "mortar" in c["methods"]]
    rate = float(np.mean([c["methods"]["mortar"]["repair_rate"] for c in rated]))
    rows = repairer_rows(bench)
    monitor = repair["mortar"]  # every step pays the monitor; repaired steps pay the search
    for m in ("nm3", "nm100", "co3", "co100"):
        repair[m] = monitor + rate * rows[m]["stats"]["median"]
    horizon = next(iter(TASKS.values())).horizon
    fit_seconds, pairs = [], []
    for c in done:
        episodes = sum(c["methods"][m]["episodes"] * horizon * (step + repair[m]) for m in c["methods"] if m != "none")
        fit_seconds.append(max(c["seconds"] - episodes, 0.0))
        pairs.append(c["pipeline"]["dataset_trajectories"] * horizon)
    return {"step_s": step, "repair_s": repair, "mortar_repair_rate": rate,
            "fit_s_per_pair": float(np.sum(fit_seconds) / np.sum(pairs)), "cells_measured": len(done)}


@dataclass(frozen=True)
class Grid:
    """A grid to price: cells per backend, the faults they share one pipeline over (one
    dataset, M and safety layer per policy and seed, whatever the fault), profile and cores."""

    cells_per_backend: float
    faults: int
    profile: str
    cores: int


def paper_grid(backends: int = len(BACKENDS)) -> Grid:
    return Grid(grid_cells() / backends, len(FAULTS), "paper", NODES * CORES)


def committed_grid(cells: list[dict], cores: int = 2) -> Grid:
    """The grid of a folder of cell files, at the profile it was made with."""
    profiles = {c["config"]["profile"] for c in cells}
    if len(profiles) != 1:
        raise ValueError(f"the cells mix profiles ({', '.join(sorted(profiles))}); price one profile at a time")
    backends = {c["config"]["backend"] for c in cells}
    return Grid(len(cells) / len(backends), len({c["config"]["fault"] for c in cells}), profiles.pop(), cores)


def project(costs: dict[str, Any], steps: dict[str, float], grid: Grid | None = None) -> dict[str, Any]:
    """Core-hours of ``grid`` (the paper-scale grid on NODES × CORES cores by default), all of
    :data:`METHODS` per cell, from each backend's seconds per control step (policy + env)."""
    grid = grid or paper_grid(len(steps))
    profile = PROFILES[grid.profile]
    horizon = next(iter(TASKS.values())).horizon
    policies = len(TASKS) * ALGOS
    out = {"cells": round(grid.cells_per_backend * len(steps)), "cores": grid.cores, "backends": {}}
    total = 0.0
    longest = 0.0
    for backend, step in steps.items():
        episode = horizon * step
        data = policies * SEEDS * profile.trajectories * episode + policies * NOISE_PROBES * profile.pilot * episode
        fits = grid.cells_per_backend / grid.faults * 2 * profile.trajectories * horizon * costs["fit_s_per_pair"]
        evals = grid.cells_per_backend * profile.episodes * sum(horizon * (step + costs["repair_s"][m]) for m in METHODS)
        core_seconds = data + fits + evals
        out["backends"][backend] = {"core_hours": core_seconds / 3600, "data_core_hours": data / 3600,
                                    "fit_core_hours": fits / 3600, "eval_core_hours": evals / 3600}
        total += core_seconds
        longest = max(longest, profile.trajectories * episode)
    out["core_hours"] = total / 3600
    out["longest_job_hours"] = longest / 3600
    return out


def step_factors(step_json: Path) -> dict[str, float]:
    """Each benchmarked backend's mean env.step over MuJoCo's, from one `make bench` run (the
    sweep cells that give the absolute cost are MuJoCo's)."""
    bench = read_json(step_json, "step_speed.json of `make bench`", "Make it with: make bench", keys=("benchmarks",))
    means: dict[str, list[float]] = {}
    for b in bench["benchmarks"]:
        info = b.get("extra_info", {})
        if "backend" in info and "step_us" in info and "repaired_us" not in info:
            means.setdefault(info["backend"], []).append(info["step_us"])
    if not means.get("mujoco"):
        raise ValueError(f"{step_json} has no MuJoCo step timings; run `make bench`")
    return {b: float(np.mean(v) / np.mean(means["mujoco"])) for b, v in means.items()}


def projection_table(scaling_cells: Path, bench_json: Path, speedups: dict[str, float],
                     rate_cells: Path | None = None) -> str:
    cells = read_cells(scaling_cells)
    rated = read_cells(rate_cells) if rate_cells is not None and Path(rate_cells).is_dir() else None
    bench = read_json(bench_json, "a pytest-benchmark JSON written by `make bench`", "Make it with: make bench",
                      keys=("benchmarks",))
    costs = measured_costs(cells, bench, rated)
    factors = step_factors(Path(bench_json).with_name("step_speed.json"))
    steps = {b: costs["step_s"] * factors[b] for b in BACKENDS if b in factors}
    assumed = "robosuite" not in steps
    if assumed:
        steps["robosuite"] = ROBOSUITE_STEP_US * 1e-6
    projected = project(costs, steps)
    walls = {name: projected["core_hours"] / (projected["cores"] * speedup / 2) for name, speedup in speedups.items()}
    lines = [f"Paper-scale grid: {projected['cells']} cells × 7 methods at the `paper` profile "
             f"(5000 trajectories, 200 episodes per method) on {NODES} nodes × {CORES} cores.", "",
             "| backend | data core-h | fit core-h | evaluation core-h | total core-h |", "|---|---|---|---|---|"]
    for backend, b in projected["backends"].items():
        lines.append(f"| {backend}{' (assumed step)' if backend == 'robosuite' and assumed else ''} | {b['data_core_hours']:.0f} | "
                     f"{b['fit_core_hours']:.0f} | {b['eval_core_hours']:.0f} | {b['core_hours']:.0f} |")
    at = "; ".join(f"at the {name} 2-worker efficiency ({speedups[name] / 2:.0%}) **{wall:.1f} h**" for name, wall in walls.items())
    lines += ["", f"Total {projected['core_hours']:.0f} core-hours on {projected['cores']} cores: {at}; and no less than "
              f"the longest single job, one 5000-trajectory dataset ({projected['longest_job_hours']:.1f} h on one core), "
              "unless datasets are split across workers. Measured inputs: "
              f"{costs['step_s'] * 1e6:.0f} µs per MuJoCo control step (policy + env), "
              + ", ".join(f"{b} {factors[b]:.2f}× that" for b in BACKENDS[1:] if b in factors) + " (env.step ratios of "
              "`make bench`), "
              f"MORTAR repairs {costs['mortar_repair_rate']:.1%} of steps (mean over "
              f"{'the grid cells of ' + str(rate_cells) if rated else 'the scaling cells'}), repair call means (µs): "
              + ", ".join(f"{m} {v * 1e6:.0f}" for m, v in costs["repair_s"].items()) + "."]
    if rated:
        lines += ["", *committed_table(rated, costs, steps, speedups["local"], rate_cells)]
    return "\n".join(lines) + "\n"


def committed_table(cells: list[dict], costs: dict[str, Any], steps: dict[str, float], local_speedup: float,
                    folder: Path) -> list[str]:
    """Every method on the committed grid, on this machine's two cores with the local pool."""
    grid = committed_grid(cells)
    backends = sorted({c["config"]["backend"] for c in cells})
    projected = project(costs, {b: steps[b] for b in backends}, grid)
    wall = projected["core_hours"] / (grid.cores * local_speedup / 2)
    lines = [f"The committed grid ({folder}: {len(cells)} cells, {', '.join(backends)}, {grid.faults} faults, "
             f"`{grid.profile}` profile) with all {len(METHODS)} methods ({', '.join(METHODS)}), every cell made "
             f"from scratch on {grid.cores} cores at the measured costs:", "",
             "| backend | data core-h | fit core-h | evaluation core-h | total core-h |", "|---|---|---|---|---|"]
    for backend, b in projected["backends"].items():
        lines.append(f"| {backend} | {b['data_core_hours']:.1f} | {b['fit_core_hours']:.1f} | "
                     f"{b['eval_core_hours']:.1f} | {b['core_hours']:.1f} |")
    lines += ["", f"Total {projected['core_hours']:.0f} core-hours: at the local 2-worker efficiency "
                  f"({local_speedup / 2:.0%}) **{wall:.0f} h** of wall time."]
    return lines


def main(argv: list[str] | None = None) -> int:
    """``python -m mortar_bench.report.projection SCALING_DIR BENCH_JSON SCALING_JSON [GRID_CELLS]``:
    costs from the 1-worker local run's cells, efficiencies from both executors' measured 2-worker
    speed-ups, MORTAR's repair rate from the grid's cells when given."""
    args = sys.argv[1:] if argv is None else argv
    folder, bench, scaling = args[:3]
    grid = Path(args[3]) if len(args) > 3 else None
    speedups = read_json(scaling, "the scaling summary of `make scaling`", "Make it with: make scaling",
                         keys=("speedup_2_vs_1",))["speedup_2_vs_1"]
    sys.stdout.write(projection_table(Path(folder) / "local1" / "cells", Path(bench), speedups, grid))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
