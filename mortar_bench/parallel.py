"""One way to spread independent work over worker processes.

Workers start from a ``forkserver`` (``spawn`` where there is none): forking a parent that
has already run torch or a simulator copies its threads' locks in whatever state they
were, which can hang the child. One job runs in the calling process, with no pool.

Every worker runs on one thread. By default torch and the BLAS libraries start one
OpenMP thread per core in every process, and those threads spin while they wait: one
worker alone kept both cores of a 2-core machine busy for no gain, and two workers fought
over them (docs/harness.md, "Scaling and projection"). Setting ``OMP_NUM_THREADS`` is not
enough on its own: the forkserver imports numpy before any worker starts, and numpy's
OpenBLAS sizes its pool at import, so each worker also caps the libraries already loaded.
Without that, every worker kept one OpenBLAS thread spinning in ``sched_yield`` after each
small matrix product, and two workers on two cores timed their policy calls 1.3-12x slower (median)."""
from __future__ import annotations

import multiprocessing
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from typing import Callable, Iterator, Sequence, TypeVar

from tqdm import tqdm

T = TypeVar("T")
R = TypeVar("R")


def pool_context() -> multiprocessing.context.BaseContext:
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")


#: the variables that torch, OpenMP and the BLAS libraries read when they load
THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")


def one_thread_worker() -> None:
    """A pool worker's initializer: one thread for the rest of the process's life. The
    variables reach libraries not yet loaded; those a forkserver preloaded (numpy's OpenBLAS,
    torch) are told directly."""
    from threadpoolctl import threadpool_limits

    for name in THREAD_VARIABLES:
        os.environ[name] = "1"
    threadpool_limits(1)  # called, not entered: the limit stays for the worker's life
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


@contextmanager
def one_thread() -> Iterator[None]:
    """One thread inside the block, for work that runs in the calling process. Also keeps a
    fit's last bits independent of where it runs: a reduction's order depends on the thread
    count, which differs between a process pool and a Ray worker (OMP_NUM_THREADS=1)."""
    import torch
    from threadpoolctl import threadpool_limits

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with threadpool_limits(1):
            yield
    finally:
        torch.set_num_threads(threads)


def worker_pool(workers: int) -> ProcessPoolExecutor:
    """``workers`` processes from a forkserver, each on one thread."""
    return ProcessPoolExecutor(max_workers=workers, mp_context=pool_context(), initializer=one_thread_worker)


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
            with one_thread():  # as in a worker: the same sums in the same order, no idle spinning thread
                for c in chunks:
                    results += fn(c)
                    bar.update(len(c))
            return results
        with worker_pool(min(jobs, len(chunks))) as pool:
            for c, out in zip(chunks, pool.map(fn, chunks)):
                results += out
                bar.update(len(c))
    return results
