"""One way to spread independent work over worker processes.

Workers start from a ``forkserver`` (``spawn`` where there is none): forking a parent that
has already run torch or a simulator copies its threads' locks in whatever state they
were, which can hang the child. One job runs in the calling process, with no pool."""
from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from typing import Callable, Sequence, TypeVar

from tqdm import tqdm

T = TypeVar("T")
R = TypeVar("R")


def pool_context() -> multiprocessing.context.BaseContext:
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")


def map_chunks(fn: Callable[[tuple[T, ...]], list[R]], items: Sequence[T], jobs: int = 1, chunk: int = 1,
               progress: bool = False, desc: str = "", unit: str = "it") -> list[R]:
    """``fn`` over consecutive chunks of ``items`` (``chunk`` at a time, so per-process set-up
    such as building a simulator is paid once per chunk); results in ``items`` order.

    ``fn`` must be picklable (a module-level function or a ``functools.partial`` of one)
    and return one result per item of its chunk."""
    chunks = [tuple(items[i:i + chunk]) for i in range(0, len(items), max(1, chunk))]
    results: list[R] = []
    with tqdm(total=len(items), desc=desc, unit=unit, disable=not progress, leave=False) as bar:
        if jobs <= 1 or len(chunks) <= 1:
            outputs = map(fn, chunks)
            for c, out in zip(chunks, outputs):
                results += out
                bar.update(len(c))
            return results
        with ProcessPoolExecutor(max_workers=min(jobs, len(chunks)), mp_context=pool_context()) as pool:
            for c, out in zip(chunks, pool.map(fn, chunks)):
                results += out
                bar.update(len(c))
    return results
