"""Sweeps: the same cells give the same files from the local pool and from Ray (timings
aside); finished cells are skipped, failed ones recorded with their reason and rerun, and a
lost worker leaves nothing behind for its cell."""
import json

import pytest

from mortar_bench.harness import CellConfig
from mortar_bench.harness import sweep as sweep_module
from mortar_bench.harness.sweep import sweep

# one worker builds this module's shared pipeline once (`make test` runs pytest -n 2 --dist loadgroup)
pytestmark = pytest.mark.xdist_group("test_sweep")

CONFIGS = [CellConfig("mujoco", "point_reach", "scripted", spec, methods=("none", "safeexp", "mortar"), profile="smoke")
           for spec in ("standard", "strict")]
TIMINGS = {"seconds", "machine", "policy_time", "repair_time", "step_time"}


def without_timings(value):
    if isinstance(value, dict):
        return {k: without_timings(v) for k, v in value.items() if k not in TIMINGS}
    if isinstance(value, list):
        return [without_timings(v) for v in value]
    return value


def cell_files(folder):
    return {p.name: without_timings(json.loads(p.read_text())) for p in sorted(folder.glob("*.json"))}


@pytest.fixture(scope="module")
def local_run(tmp_path_factory):
    """With heartbeats (the cells' own progress bars on) every 0.2 s, which Ray's run below
    goes without: equal files then also say that drawing the bars changes nothing."""
    out, cache = tmp_path_factory.mktemp("local"), tmp_path_factory.mktemp("local_cache")
    said = []
    summary = sweep(CONFIGS, out, "local", workers=2, cache_dir=cache, heartbeat=0.2, log=said.append)
    return out, cache, summary, said


def test_local_pool_runs_every_cell_then_skips_them(local_run):
    out, cache, summary, _ = local_run
    assert sorted(summary.done) == sorted(c.cell_id for c in CONFIGS) and not summary.failed
    again = sweep(CONFIGS, out, "local", workers=2, cache_dir=cache)
    assert sorted(again.skipped) == sorted(summary.done) and not again.done


def test_a_sweep_asked_for_one_more_method_adds_it_to_the_finished_cells(local_run, tmp_path):
    import shutil

    out, cache, _, _ = local_run
    shutil.copytree(out, tmp_path / "cells")
    more = [CellConfig(**{**c.__dict__, "methods": ("none", "safeexp", "mortar", "sham")}) for c in CONFIGS]
    summary = sweep(more, tmp_path / "cells", "local", workers=1, cache_dir=cache)
    assert sorted(summary.done) == sorted(c.cell_id for c in CONFIGS)
    before, after = cell_files(out), cell_files(tmp_path / "cells")
    for name, cell in after.items():
        assert [e["methods"] for e in cell["extensions"]] == [["sham"]]
        assert {m: cell["methods"][m] for m in before[name]["methods"]} == before[name]["methods"]


def test_one_job_draws_its_cells_own_bars_where_the_log_goes(local_run, tmp_path, capsys):
    """One job runs in the driver, where no heartbeat is read: the cell's own bars must reach
    stderr (the log) when the sweep logs, or an hour-long cell says nothing until it ends; a
    quiet sweep (a library call) stays quiet."""
    import re
    import shutil

    out, cache, _, _ = local_run
    more = [CellConfig(**{**c.__dict__, "methods": ("none", "safeexp", "mortar", "sham")}) for c in CONFIGS]
    shutil.copytree(out, tmp_path / "quiet")
    sweep(more, tmp_path / "quiet", "local", workers=1, cache_dir=cache)
    assert "sham" not in capsys.readouterr().err
    shutil.copytree(out, tmp_path / "logged")
    said = []
    sweep(more, tmp_path / "logged", "local", workers=1, cache_dir=cache, log=said.append)
    err = capsys.readouterr().err
    for spec in ("standard", "strict"):
        assert re.search(rf"point_reach@mujoco scripted {spec} sham: .*\b(\d+)/\1\b", err), err
    assert [line.split(",")[0] for line in said if line.startswith("sweep: cells")] == ["sweep: cells 1/2", "sweep: cells 2/2"]


def test_a_failed_extension_keeps_the_finished_cell(local_run, tmp_path, monkeypatch):
    """Adding a method whose pipeline fails (a degenerate counterfactual dataset, say) must not
    destroy the cell's finished methods: the file keeps them and notes the failure; the sweep
    counts the cell failed, and a rerun tries the method again."""
    import shutil

    from mortar_bench.harness.cell import CellResult

    out, cache, _, _ = local_run
    shutil.copytree(out, tmp_path / "cells")
    reason = "branch predictor: every training trajectory satisfies the standard spec"
    monkeypatch.setattr(sweep_module, "prepare_task", lambda *a: None)
    monkeypatch.setattr(sweep_module, "run_cell", lambda config, cache, earlier=None, progress=False: CellResult(config, "failed", reason))
    more = [CellConfig(**{**CONFIGS[0].__dict__, "methods": ("none", "safeexp", "mortar", "mortar-cf")})]
    for attempt in (1, 2):
        summary = sweep(more, tmp_path / "cells", "local", workers=1, cache_dir=cache)
        assert summary.failed == {CONFIGS[0].cell_id: reason} and not summary.skipped
        stored = json.loads((tmp_path / "cells" / f"{CONFIGS[0].cell_id}.json").read_text())
        assert stored["status"] == "done" and stored["methods"] == json.loads(
            (out / f"{CONFIGS[0].cell_id}.json").read_text())["methods"]
        assert [(f["methods"], f["reason"]) for f in stored["failed_extensions"]] == [(["mortar-cf"], reason)] * attempt


def test_a_pool_says_what_each_running_cell_is_doing_and_clears_its_word_after(local_run):
    """A PyBullet strict cell runs for an hour; the log must not be silent meanwhile."""
    import re

    from mortar_bench.harness.heartbeat import FOLDER

    _, cache, _, said = local_run
    running = [line for line in said if line.startswith("sweep: running ")]
    assert running, said
    ids = "|".join(re.escape(c.cell_id) for c in CONFIGS)
    pattern = re.compile(rf"sweep: running ({ids}) for \d+ min: (starting|.*\d+/\d+.*)")
    assert all(pattern.fullmatch(line) for line in running), running
    assert any(re.search(r"\d+/\d+", line) for line in running), running  # a bar's count, not only "starting"
    assert not list((cache / FOLDER).glob("*")), "heartbeat files left behind"


def test_a_pool_says_how_far_each_wave_is_before_the_cells_start(local_run):
    """The waves of a PyBullet strict sweep run for half an hour before any cell: the log must
    say each finished job, and between them (a heartbeat) that the wave is still running."""
    import re

    _, _, _, said = local_run
    first_cell = next(i for i, line in enumerate(said) if line.startswith(("sweep: running ", "sweep: cells ")))
    waves = [line for line in said if re.match(r"sweep: (noise|data) ", line)]
    assert waves and said[:first_cell] == waves, said
    pattern = re.compile(r"sweep: (noise|data) (\d+)/1 jobs done; \d+\.\d min so far")
    assert all(pattern.fullmatch(line) for line in waves), waves
    stages = [pattern.fullmatch(line).groups() for line in waves]
    assert [s for s in dict.fromkeys(stage for stage, _ in stages)] == ["noise", "data"]
    assert ("noise", "0") in stages, "no heartbeat while the first job ran"
    for stage in ("noise", "data"):
        assert stages[max(i for i, (s, _) in enumerate(stages) if s == stage)] == (stage, "1")


def test_ray_gives_the_same_cell_files_as_the_local_pool(local_run, tmp_path):
    ray = pytest.importorskip("ray")
    out, _, _, _ = local_run
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        summary = sweep(CONFIGS, tmp_path / "ray", "ray", workers=2, cache_dir=tmp_path / "ray_cache")
    finally:
        ray.shutdown()
    assert sorted(summary.done) == sorted(c.cell_id for c in CONFIGS)
    local, remote = cell_files(out), cell_files(tmp_path / "ray")
    assert local.keys() == remote.keys()
    for name in local:  # as JSON text, so that a NaN metric equals itself
        assert json.dumps(remote[name], sort_keys=True) == json.dumps(local[name], sort_keys=True), name


def test_a_sweep_into_a_log_file_writes_a_line_per_finished_cell(local_run, tmp_path, capsys):
    """Where stderr is no terminal (a log file; pytest's capture), `mortar-bench sweep` says
    each cell as it finishes, counting the cells that run, not those finished before."""
    import shutil

    from mortar_bench.cli import main

    out, cache, _, _ = local_run
    shutil.copytree(out, tmp_path / "cells")
    (tmp_path / "cells" / f"{CONFIGS[1].cell_id}.json").unlink()
    assert main(["sweep", "--backends", "mujoco", "--tasks", "point_reach", "--algos", "scripted", "--profile", "smoke",
                 "--seeds", "1", "--out", str(tmp_path / "cells"), "--cache", str(cache), "--jobs", "1"]) == 0
    lines = [line for line in capsys.readouterr().err.splitlines() if line.startswith("sweep: cells")]
    assert len(lines) == 1
    assert lines[0].startswith(f"sweep: cells 1/1, {CONFIGS[1].cell_id} done; ")
    assert lines[0].endswith("min so far, about 0 min left")


def test_a_wave_line_counts_its_jobs_and_minutes():
    from mortar_bench.harness.sweep import _wave_line

    assert _wave_line("data", 2, 6, 738.0) == "sweep: data 2/6 jobs done; 12.3 min so far"


def test_the_time_left_extrapolates_the_cells_finished_so_far():
    from mortar_bench.harness.sweep import _cell_line

    assert _cell_line("c", 3, 12, 360.0, "failed") == "sweep: cells 3/12, c failed; 6.0 min so far, about 18 min left"


def test_a_failing_cell_is_recorded_and_rerun_the_others_go_on(tmp_path, monkeypatch):
    real = sweep_module.run_cell

    def flaky(config, cache, earlier=None, progress=False):
        if config.spec == "strict":
            raise RuntimeError("simulated simulator crash")
        return real(config, cache, earlier=earlier)

    monkeypatch.setattr(sweep_module, "run_cell", flaky)
    out = tmp_path / "cells"
    first = sweep(CONFIGS, out, "local", workers=1, cache_dir=tmp_path / "cache")  # one worker: in this process
    assert first.done == [CONFIGS[0].cell_id]
    assert "RuntimeError in the cell: RuntimeError: simulated simulator crash" in first.failed[CONFIGS[1].cell_id]
    stored = json.loads((out / f"{CONFIGS[1].cell_id}.json").read_text())
    assert stored["status"] == "failed" and "simulated" in stored["reason"]
    monkeypatch.setattr(sweep_module, "run_cell", real)
    second = sweep(CONFIGS, out, "local", workers=1, cache_dir=tmp_path / "cache")
    assert second.skipped == [CONFIGS[0].cell_id] and second.done == [CONFIGS[1].cell_id]


def test_a_lost_worker_leaves_its_cell_unwritten(tmp_path, monkeypatch):
    class Lost(Exception):
        pass

    class FakeExecutor:
        lost_errors, in_process = (Lost,), False

        def map_unordered(self, fn, args, tick=None):
            for i, a in enumerate(args):
                if fn is sweep_module.prepare_task:
                    yield i, None, None
                elif i == 0:
                    yield i, fn(*a), None
                else:
                    yield i, None, Lost("node died")

        def close(self, wait=True):
            pass

    monkeypatch.setattr(sweep_module, "make_executor", lambda *a: FakeExecutor())
    out = tmp_path / "cells"
    summary = sweep(CONFIGS, out, "local", cache_dir=tmp_path / "cache")
    assert summary.done == [CONFIGS[0].cell_id] and summary.lost == [CONFIGS[1].cell_id]
    assert [p.name for p in out.iterdir()] == [f"{CONFIGS[0].cell_id}.json"]  # no temporary or partial file



def _torch_threads() -> int:
    import torch

    return torch.get_num_threads()


@pytest.mark.parametrize("workers", [1, 2])
def test_every_local_worker_runs_its_jobs_on_one_thread(workers):
    # a worker on more threads than its core spins them against the other workers
    pool = sweep_module.LocalExecutor(workers)
    try:
        results = [(err, threads) for _, threads, err in pool.map_unordered(_torch_threads, [()] * 3)]
    finally:
        pool.close()
    assert results == [(None, 1)] * 3
