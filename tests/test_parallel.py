"""Worker pools: order, chunking, and one thread per worker."""
from __future__ import annotations

import os

import numpy as np
import torch

from mortar_bench.parallel import map_chunks, one_thread


def _square(chunk: tuple[int, ...]) -> list[int]:
    return [x * x for x in chunk]


def _threads(chunk: tuple[int, ...]) -> list[tuple[int, str | None]]:
    import torch as worker_torch

    return [(worker_torch.get_num_threads(), os.environ.get("OMP_NUM_THREADS")) for _ in chunk]


def _native_threads(chunk: tuple[int, ...]) -> list[tuple[str, int]]:
    """Thread counts of every BLAS/OpenMP library loaded where the chunk runs, numpy's OpenBLAS
    among them (imported by the forkserver before any worker starts)."""
    from threadpoolctl import threadpool_info

    np.ones((8, 8)) @ np.ones((8, 8))
    return [(lib["internal_api"], lib["num_threads"]) for _ in chunk for lib in threadpool_info()]


def test_map_chunks_keeps_the_order_of_the_items_over_workers():
    items = list(range(11))
    assert map_chunks(_square, items, jobs=2, chunk=3) == [x * x for x in items]
    assert map_chunks(_square, items, jobs=1, chunk=4) == [x * x for x in items]


def test_pool_workers_run_on_one_thread():
    # torch's default is one thread per core; two workers each starting one per core
    # oversubscribe the machine
    assert set(map_chunks(_threads, list(range(4)), jobs=2, chunk=2)) == {(1, "1")}


def test_native_thread_pools_have_one_thread_in_workers_and_in_process():
    # numpy's OpenBLAS starts one thread per core at import; the extra ones spin in
    # sched_yield after every product and took half of a 2-core machine from two workers
    for jobs in (2, 1):
        libraries = map_chunks(_native_threads, list(range(4)), jobs=jobs, chunk=2)
        assert ("openblas", 1) in libraries
        assert {threads for _, threads in libraries} == {1}, (jobs, libraries)


def test_one_thread_pins_torch_inside_the_block_and_restores_it_after():
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        with one_thread():
            assert torch.get_num_threads() == 1
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)
