"""Word from a running cell, for the sweep that waits on it.

A sweep hears of a cell only when the cell returns, and a PyBullet strict cell takes about an
hour of one core: a log showed nothing for that hour, and nobody could tell a slow cell from a
hung one. So each pool worker runs its cell with the progress bars that ``mortar-bench run``
shows on a terminal, and sends them not to a terminal but to a small file under the cache
folder (which a sweep's workers share already); the driver reads those files while it waits
and says what each running cell is doing. Nothing new is counted, so nothing about the cell
changes: a bar is drawn only, and its last line is written at most once per few seconds."""
from __future__ import annotations

import io
import json
import re
import sys
import time
from contextlib import contextmanager, redirect_stderr
from pathlib import Path
from typing import Callable, Iterator, TextIO

from mortar_bench.io import write_atomic

#: the cache's sub-folder of heartbeat files, one per running cell
FOLDER = "running"
_ESCAPE = re.compile(r"\x1b\[[0-9;]*[A-Za-z]")  # tqdm's cursor moves between nested bars


def heartbeat_path(cache_dir: str | Path, cell_id: str) -> Path:
    return Path(cache_dir) / FOLDER / f"{cell_id}.json"


class BarFile(io.TextIOBase):
    """A file for tqdm to draw on: it keeps the newest bar line and writes it to ``path``
    (atomically, at most every ``every`` seconds); text that is no bar, such as a warning,
    goes on to ``passthrough``."""

    def __init__(self, path: Path, every: float, passthrough: TextIO, clock: Callable[[], float] = time.monotonic):
        self.path, self.every, self.passthrough, self.clock = path, every, passthrough, clock
        self.started, self.line = time.time(), "starting"
        self._save()

    def write(self, text: str) -> int:
        if "\r" not in text and "\x1b" not in text:
            if text.strip():
                self.passthrough.write(text)
            return len(text)
        segments = [s.strip() for s in re.split(r"[\r\n]", _ESCAPE.sub("", text))]
        line = next((s for s in reversed(segments) if s), None)
        if line is not None:
            self.line = line
            if self.clock() - self.written >= self.every:
                self._save()
        return len(text)

    def _save(self) -> None:  # also the cell's first word, so that a waiting driver sees it has started
        write_atomic(self.path, json.dumps({"started": self.started, "line": self.line}))
        self.written = self.clock()


@contextmanager
def beating(path: Path, every: float) -> Iterator[None]:
    """Inside the block, progress bars (tqdm draws on ``sys.stderr``) go to ``path``; the file
    is gone afterwards, whether the block finished or failed."""
    bars = BarFile(path, every, sys.stderr)
    try:
        with redirect_stderr(bars):
            yield
    finally:
        path.unlink(missing_ok=True)


def running_line(path: Path, cell_id: str, now: float | None = None) -> str | None:
    """``sweep: running CELL for 34 min: BAR``, or None when the cell has not started (or the
    file is being replaced: the next heartbeat reads it)."""
    try:
        beat = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    minutes = ((time.time() if now is None else now) - beat["started"]) / 60
    return f"sweep: running {cell_id} for {minutes:.0f} min: {beat['line']}"
