"""What the small table modules share: ``python -m mortar_bench.report.X [SOURCE [OUT.md]]``
prints a Markdown table, or writes it under a title."""
from __future__ import annotations

import sys
from pathlib import Path
from typing import Callable, Sequence

from mortar_bench.io import write_atomic


def table_command(render: Callable[[Path], str], default: Path, title: str, argv: Sequence[str] | None) -> int:
    args = sys.argv[1:] if argv is None else list(argv)
    table = render(Path(args[0]) if args else default)
    if len(args) > 1:
        write_atomic(args[1], f"# {title}\n\n" + table)
    else:
        sys.stdout.write(table)
    return 0
