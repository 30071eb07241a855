"""Sweeps: many cells on a local process pool or on a Ray cluster, resumable.

A sweep runs in three waves so that parallel cells never make the same artefact twice:
noise levels (one per policy), then datasets and the original policy's episodes (one per
policy, seed and fault), then the cells, one per worker. Workers return each cell's result
and the driver writes it atomically, so an interrupted sweep (Ctrl-C, a killed worker, a
lost Ray node) keeps every finished cell and leaves no half-written file; rerunning it
runs only the cells that are missing or failed, and a finished cell asked for more methods
runs only those (when its pipeline still replays). A cell that fails inside (a simulator
error, a degenerate dataset, a bug) is recorded as failed with its reason and does not
stop the others. The cache folder must be shared by the workers for the waves to help;
on a cluster without a shared disk each node makes what it lacks, which gives the same
results, only slower (and the driver hears nothing from a running cell: its heartbeat file
is on the node's disk)."""
from __future__ import annotations

import time
import traceback
from contextlib import nullcontext
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

from tqdm import tqdm

from mortar_bench.harness.cache import DEFAULT_DIR, Cache
from mortar_bench.harness.cell import CellConfig, CellResult, prepare, run_cell
from mortar_bench.harness.heartbeat import beating, heartbeat_path, running_line
from mortar_bench.harness.results import covers, stored, write_cell, write_result

EXECUTORS = ("local", "ray")


@dataclass
class SweepSummary:
    done: list[str] = field(default_factory=list)  # finished by this sweep
    skipped: list[str] = field(default_factory=list)  # finished before it
    failed: dict[str, str] = field(default_factory=dict)  # recorded as failed, with the reason
    lost: list[str] = field(default_factory=list)  # a worker or node died: not recorded, rerun to finish
    seconds: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


# -- what a worker runs (module level: picklable for process pools and Ray) ----------------

def prepare_task(config: dict[str, Any], stage: str, cache_dir: str, fresh: bool) -> None:
    prepare(_config(config), Cache(cache_dir, fresh), stage)


def cell_task(config: dict[str, Any], cache_dir: str, earlier: dict[str, Any] | None = None,
              heartbeat: float = 0.0, bars: bool = False) -> dict[str, Any]:
    """The cell's result as JSON; an unexpected error inside becomes a failed result.
    ``earlier``: its stored result, whose methods are kept if its pipeline replays;
    ``heartbeat`` > 0: the cell's progress bars go to its heartbeat file, for the driver to
    read, written at most every ``min(heartbeat, 5)`` seconds; ``bars``: they go to stderr
    (a cell run in the driver, which has no heartbeats to read)."""
    cfg = _config(config)
    start = time.perf_counter()
    beat = beating(heartbeat_path(cache_dir, cfg.cell_id), min(heartbeat, 5.0)) if heartbeat > 0 else nullcontext()
    with beat:
        try:
            result = run_cell(cfg, Cache(cache_dir), earlier=earlier, progress=heartbeat > 0 or bars)
        except Exception as err:  # noqa: BLE001 - recorded with its reason; the sweep goes on
            last = traceback.format_exception_only(type(err), err)[-1].strip()
            result = CellResult(cfg, "failed", f"{type(err).__name__} in the cell: {last}",
                                seconds=time.perf_counter() - start)
    return result.to_json()


def _config(data: dict[str, Any]) -> CellConfig:
    return CellConfig(**{**data, "methods": tuple(data["methods"])})


def _waves(configs: Sequence[CellConfig]) -> list[tuple[str, list[CellConfig]]]:
    """One representative config per noise level, then per dataset and original episodes."""
    noise, data = {}, {}
    for c in configs:
        noise.setdefault((c.backend, c.task, c.policy, c.profile), c)
        data.setdefault((c.backend, c.task, c.policy, c.profile, c.seed, c.fault), c)
    return [("noise", list(noise.values())), ("data", list(data.values()))]


# -- executors -------------------------------------------------------------------------------

#: what ``map_unordered`` yields: (index, result, error) as each job ends, and None each time
#: ``tick`` seconds pass without one ending (the driver's moment to read the heartbeats)
Outcome = tuple[int, Any, BaseException | None] | None


class LocalExecutor:
    """A process pool over the cores (forkserver), one thread per worker; no pool at all for
    one worker, which runs in the calling process on one thread."""

    lost_errors: tuple[type[BaseException], ...]

    def __init__(self, workers: int) -> None:
        from concurrent.futures.process import BrokenProcessPool

        self.workers = workers
        self.lost_errors = (BrokenProcessPool,)
        self.pool = None
        if workers > 1:
            from mortar_bench.parallel import worker_pool

            self.pool = worker_pool(workers)
        self.in_process = self.pool is None  # nobody is left to wait, so no ticks and no heartbeats

    def map_unordered(self, fn: Callable, args: list[tuple], tick: float | None = None) -> Iterable[Outcome]:
        """Outcomes in completion order (ticks only from a pool)."""
        if self.pool is None:
            from mortar_bench.parallel import one_thread

            for i, a in enumerate(args):
                try:
                    with one_thread():  # as a pool worker or a Ray task would
                        result = fn(*a)
                    yield i, result, None
                except Exception as err:  # noqa: BLE001
                    yield i, None, err
            return
        from concurrent.futures import FIRST_COMPLETED, wait

        futures = {self.pool.submit(fn, *a): i for i, a in enumerate(args)}
        pending = set(futures)
        while pending:
            done, pending = wait(pending, timeout=tick, return_when=FIRST_COMPLETED)
            if not done:
                yield None
            for future in done:
                err = future.exception()
                yield futures[future], None if err else future.result(), err

    def close(self, wait: bool = True) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=wait, cancel_futures=True)


class RayExecutor:
    """``@ray.remote`` tasks on an existing cluster (``address``: ``auto``, ``ray://...``,
    or None for a local one), drained with ``ray.wait`` in completion order."""

    def __init__(self, address: str | None, workers: int | None = None) -> None:
        try:
            import ray
        except ImportError:
            raise RuntimeError("the ray executor needs Ray: pip install 'mortar-bench[ray]'") from None
        from ray.exceptions import NodeDiedError, WorkerCrashedError

        self.ray = ray
        self.lost_errors = (WorkerCrashedError, NodeDiedError)
        self.started = not ray.is_initialized()
        if self.started:
            kwargs = {"include_dashboard": False, "log_to_driver": False}
            if address is None and workers:
                kwargs["num_cpus"] = workers
            ray.init(address=address, **kwargs)
        self.remote = {}
        self.in_process = False

    def map_unordered(self, fn: Callable, args: list[tuple], tick: float | None = None) -> Iterable[Outcome]:
        ray = self.ray
        remote = self.remote.setdefault(fn, ray.remote(num_cpus=1, max_retries=0)(fn))
        refs = {remote.remote(*a): i for i, a in enumerate(args)}
        pending = list(refs)
        while pending:
            ready, pending = ray.wait(pending, num_returns=1, timeout=tick)
            if not ready:
                yield None
            for ref in ready:
                try:
                    yield refs[ref], ray.get(ref), None
                except Exception as err:  # noqa: BLE001
                    cause = getattr(err, "cause", None)
                    yield refs[ref], None, cause if isinstance(cause, Exception) else err

    def close(self, wait: bool = True) -> None:
        if self.started:
            self.ray.shutdown()


def make_executor(kind: str, workers: int, address: str | None):
    if kind == "local":
        return LocalExecutor(workers)
    if kind == "ray":
        return RayExecutor(address, workers)
    raise ValueError(f"unknown executor {kind!r}; choose one of: {', '.join(EXECUTORS)}")


# -- the sweep -------------------------------------------------------------------------------

def _cell_line(cell_id: str, finished: int, total: int, seconds: float, status: str) -> str:
    """``sweep: cells 3/12, CELL done; 4.0 min so far, about 12 min left``: the time left
    extrapolates the cells finished so far, which is all a sweep of unequal cells can go on."""
    left = seconds / finished * (total - finished)
    return (f"sweep: cells {finished}/{total}, {cell_id} {status}; {seconds / 60:.1f} min so far, "
            f"about {left / 60:.0f} min left")


def _wave_line(stage: str, ended: int, total: int, seconds: float) -> str:
    """``sweep: data 2/6 jobs done; 12.3 min so far``, as each job ends and at each heartbeat:
    the waves of a PyBullet strict sweep run for half an hour before the first cell starts."""
    return f"sweep: {stage} {ended}/{total} jobs done; {seconds / 60:.1f} min so far"


def sweep(configs: Sequence[CellConfig], out: str | Path, executor: str = "local", workers: int = 1,
          address: str | None = None, cache_dir: str | Path = DEFAULT_DIR, fresh: bool = False,
          progress: bool = False, log: Callable[[str], Any] | None = None, heartbeat: float = 0.0) -> SweepSummary:
    """Run ``configs`` on ``executor``; ``progress`` draws bars (a terminal), ``log`` takes one
    line per finished cell with the estimated time left, and one per finished job of the waves
    before them (a log file, where a bar shows nothing until the sweep ends). ``heartbeat`` > 0:
    after that many seconds without a cell ending, one line per running cell says how long it
    has run and what its own progress bar shows (on the bar, or to ``log``), and during the
    waves a line to ``log`` says how far the wave is; a pool or Ray only: one job runs in the
    driver, which then draws each cell's own bars on stderr (with ``progress`` or ``log``), so
    that an hour-long cell is not silent either."""
    out, summary, start = Path(out), SweepSummary(), time.perf_counter()
    for config in configs:
        config.validate()
    todo, earlier = [], []  # the cells to run, and each one's stored result (its methods are kept)
    for config in configs:
        data = None if fresh else stored(out, config)
        if covers(data, config):
            summary.skipped.append(config.cell_id)
        else:
            todo.append(config)
            earlier.append(data)
    if not todo:
        summary.seconds = time.perf_counter() - start
        return summary
    pool = make_executor(executor, workers, address)
    beat = 0.0 if pool.in_process else heartbeat
    bars = pool.in_process and (progress or log is not None)
    try:
        for stage, group in _waves(todo):
            # one worker per job: spreading a small wave's trajectories over idle workers was
            # measured slower (a pool per noise probe costs more than the probe; docs/harness.md)
            args = [(asdict(c) | {"methods": list(c.methods)}, stage, str(cache_dir), fresh) for c in group]
            bar = tqdm(total=len(args), desc=f"sweep: {stage}", unit="job", disable=not progress, leave=False)
            wave_start, ended = time.perf_counter(), 0
            for outcome in pool.map_unordered(prepare_task, args, tick=beat or None):
                if outcome is not None:  # a failed job is not told here: its cell makes it again and records why
                    ended += 1
                    bar.update(1)
                if log is not None:
                    log(_wave_line(stage, ended, len(args), time.perf_counter() - wave_start))
            bar.close()
        args = [(asdict(c) | {"methods": list(c.methods)}, str(cache_dir), e, beat, bars) for c, e in zip(todo, earlier)]
        beats = {c.cell_id: heartbeat_path(cache_dir, c.cell_id) for c in todo}  # of the cells not ended yet
        for path in beats.values():
            path.unlink(missing_ok=True)  # left by a worker that died: not this sweep's word
        bar = tqdm(total=len(todo), desc="sweep: cells", unit="cell", disable=not progress)
        say = bar.write if progress else log
        cells_start, finished = time.perf_counter(), 0
        for outcome in pool.map_unordered(cell_task, args, tick=beat or None):
            if outcome is None:
                for cell_id, path in beats.items():
                    line = running_line(path, cell_id)
                    if line and say is not None:
                        say(line)
                continue
            i, result, err = outcome
            config, status, finished = todo[i], "failed", finished + 1
            beats.pop(config.cell_id)
            if err is not None and isinstance(err, pool.lost_errors):
                summary.lost.append(config.cell_id)
                status = "lost"
            elif err is not None:  # the task itself could not run: recorded, the sweep goes on
                last = traceback.format_exception_only(type(err), err)[-1].strip()
                failed = CellResult(config, "failed", f"{type(err).__name__} in the worker: {last}")
                write_cell(out, failed, earlier[i])
                summary.failed[config.cell_id] = failed.reason
            else:
                write_result(out, config, result, earlier[i])
                if result["status"] == "done":
                    summary.done.append(config.cell_id)
                    status = "done"
                else:
                    summary.failed[config.cell_id] = result["reason"]
            bar.update(1)
            if log is not None:
                log(_cell_line(config.cell_id, finished, len(todo), time.perf_counter() - cells_start, status))
        bar.close()
    except KeyboardInterrupt:
        pool.close(wait=False)  # the finished cells are on disk; running ones are abandoned
        raise
    else:
        pool.close()
    finally:
        for config in todo:  # a lost or abandoned worker's word is stale now
            heartbeat_path(cache_dir, config.cell_id).unlink(missing_ok=True)
    summary.seconds = time.perf_counter() - start
    return summary
