"""Heartbeats: a running cell's progress bar reaches its file (throttled, atomically), other
text still reaches stderr, the file goes when the cell ends, and the driver's line reads it."""
import io
import json

import pytest
from tqdm import tqdm

from mortar_bench.harness.heartbeat import BarFile, beating, heartbeat_path, running_line


class Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def line_in(path):
    return json.loads(path.read_text())["line"]


def test_the_bar_line_reaches_the_file_and_a_warning_goes_on_to_stderr(tmp_path):
    path, stderr = tmp_path / "cell.json", io.StringIO()
    bars = BarFile(path, 0.0, stderr)
    assert line_in(path) == "starting"
    with tqdm(total=10, desc="cell nm100", unit="ep", file=bars, mininterval=0) as bar:
        bar.update(3)
        assert line_in(path).startswith("cell nm100:  30%") and "3/10" in line_in(path)
        bars.write("UserWarning: the simulator lost contact\n")
        bar.update(7)
    assert stderr.getvalue() == "UserWarning: the simulator lost contact\n"
    assert "10/10" in line_in(path)


def test_nested_bars_cursor_moves_are_not_taken_for_the_line(tmp_path):
    path = tmp_path / "cell.json"
    bars = BarFile(path, 0.0, io.StringIO())
    bars.write("\n\rfit: 40%|####      | 4/10 [00:01<00:01]\x1b[A")
    assert line_in(path) == "fit: 40%|####      | 4/10 [00:01<00:01]"
    bars.write("\r" + " " * 30 + "\r")  # a bar with leave=False clearing itself
    assert line_in(path) == "fit: 40%|####      | 4/10 [00:01<00:01]"


def test_the_file_is_written_at_most_once_per_interval(tmp_path):
    path, clock = tmp_path / "cell.json", Clock()
    bars = BarFile(path, 5.0, io.StringIO(), clock)
    clock.now = 1.0
    bars.write("\rfirst")
    assert line_in(path) == "starting"
    clock.now = 5.0
    bars.write("\rsecond")
    assert line_in(path) == "second"
    clock.now = 9.0
    bars.write("\rthird")
    assert line_in(path) == "second" and bars.line == "third"


@pytest.mark.parametrize("fails", [False, True])
def test_the_file_is_gone_once_the_cell_ends_however_it_ends(tmp_path, fails):
    import sys

    path = heartbeat_path(tmp_path, "c")
    with pytest.raises(RuntimeError) if fails else io.StringIO():
        with beating(path, 0.0):
            for _ in tqdm(range(4), desc="c none", mininterval=0):
                assert path.exists()
            assert isinstance(sys.stderr, BarFile)
            if fails:
                raise RuntimeError("simulator error")
    assert not path.exists() and not isinstance(sys.stderr, BarFile)


def test_the_driver_line_says_the_minutes_and_the_bar(tmp_path):
    path = heartbeat_path(tmp_path, "c")
    assert running_line(path, "c") is None  # not started
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps({"started": 1000.0, "line": "c mortar: 50%| 200/400"}))
    assert running_line(path, "c", now=1000.0 + 34 * 60) == "sweep: running c for 34 min: c mortar: 50%| 200/400"
    path.write_text('{"started": 10')  # torn by a writer that does not rename
    assert running_line(path, "c") is None
