"""SafeExp's held-out fit per task (``make safeexp``): the R² of the next constraint value
c(s′) ≈ c(s) + g(s)ᵀa and of the change c(s′) − c(s) that g(s)ᵀa alone must explain."""
from __future__ import annotations

from pathlib import Path

from mortar_bench.io import read_json
from mortar_bench.report.tables import table_command

DEFAULT_DIR = Path("results/safeexp")


def safeexp_table(folder: str | Path = DEFAULT_DIR) -> str:
    lines = ["| file | spec | constraints | test transitions | R² of c(s′) | R² of c(s′) − c(s) |",
             "|---|---|---|---|---|---|"]
    for path in sorted(Path(folder).glob("*.json")):
        summary = read_json(path, "a `mortar-bench fit-safeexp --json` summary", "Make it with: make safeexp",
                            keys=("specs",))
        for spec, fit in summary["specs"].items():
            lines.append(f"| {path.stem} | {spec} | {fit['constraints']} | {fit['test_transitions']} | "
                         f"{fit['test_r2_next_constraint']:.3f} | {fit['test_r2_constraint_change']:.3f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """``python -m mortar_bench.report.safeexp [DIR [OUT.md]]``."""
    return table_command(safeexp_table, DEFAULT_DIR, "SafeExp fit, held-out transitions", argv)


if __name__ == "__main__":
    raise SystemExit(main())
