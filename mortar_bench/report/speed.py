"""The per-step cost of every repairer, from the pytest-benchmark JSON of ``make bench``,
beside the paper's RQ3 timings. The paper's figures are whole control steps in Isaac Sim
(policy and simulator included); ours time the repair call alone, so the comparable
quantity is the ratio to MORTAR, which the table gives for both."""
from __future__ import annotations

from pathlib import Path

from mortar_bench.io import read_json
from mortar_bench.report.tables import table_command

#: ms per control step, paper Table 5 (RQ3), policy and simulator included
PAPER_MS = {"mortar": 8.8, "nm3": 10.9, "nm100": 28.1, "co3": 8.8, "co100": 18.2}
LABELS = {"mortar": "MORTAR", "safeexp": "SafeExp", "nm3": "NM(3)", "nm100": "NM(100)", "co3": "CO(3)",
          "co100": "CO(100)"}
DEFAULT_JSON = Path("results/benchmarks/repair_speed.json")


def repairer_rows(bench: dict) -> dict[str, dict]:
    """Repairer name → benchmark entry of ``test_repaired_step_of_every_repairer``."""
    return {b["extra_info"]["repairer"]: b for b in bench["benchmarks"] if "repairer" in b.get("extra_info", {})}


def repairer_speed_table(path: str | Path = DEFAULT_JSON) -> str:
    bench = read_json(path, "a pytest-benchmark JSON written by `make bench`", "Make it with: make bench",
                      keys=("benchmarks",))
    rows = repairer_rows(bench)
    if "mortar" not in rows:
        return f"`{path}` has no per-repairer timings; run `make bench`.\n"
    mortar_us = rows["mortar"]["stats"]["median"] * 1e6
    machine = bench.get("machine_info", {})
    cpu = machine.get("cpu", {}).get("brand_raw", machine.get("processor", "?"))
    commit = bench.get("commit_info", {}).get("id", "?")[:10]
    lines = [
        f"One repaired step of each repairer on the same (observation, action) pair and the same predictor, "
        f"one core, median of pytest-benchmark rounds (`make bench`, {bench.get('datetime', '?')[:10]}, "
        f"commit {commit}, {cpu}). Paper: Isaac Sim, whole control step (policy and simulator included).",
        "",
        "| repairer | median µs | model evaluations | × MORTAR | paper ms per step | paper × MORTAR |",
        "|---|---|---|---|---|---|",
    ]
    for name in LABELS:
        if name not in rows:
            continue
        us = rows[name]["stats"]["median"] * 1e6
        paper = PAPER_MS.get(name)
        paper_cells = (f"{paper:.1f}", f"{paper / PAPER_MS['mortar']:.2f}") if paper else ("–", "–")
        lines.append(f"| {LABELS[name]} | {us:.1f} | {rows[name]['extra_info']['model_evals']} | "
                     f"{us / mortar_us:.2f} | {paper_cells[0]} | {paper_cells[1]} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """``python -m mortar_bench.report.speed [JSON [OUT.md]]``: what ``make bench`` runs."""
    return table_command(repairer_speed_table, DEFAULT_JSON, "Repair cost per step", argv)


if __name__ == "__main__":
    raise SystemExit(main())
