"""SafeExp's held-out fit per task (``make safeexp``): the R² of the next constraint value
c(s′) ≈ c(s) + g(s)ᵀa and of the change c(s′) − c(s) that g(s)ᵀa alone must explain."""
from __future__ import annotations

import sys
from pathlib import Path

from mortar_bench.io import read_json, write_atomic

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
    args = sys.argv[1:] if argv is None else argv
    table = safeexp_table(args[0] if args else DEFAULT_DIR)
    if len(args) > 1:
        write_atomic(args[1], "# SafeExp fit, held-out transitions\n\n" + table)
    else:
        sys.stdout.write(table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
