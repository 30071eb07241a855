"""MORTAR's per-step cost on one core (issue: MORTAR). Targets: monitor-only step (a safe
action, one prediction) median <= 20 us; repaired step (3 BIM iterations) median <= 100 us;
batched prediction of 4096 pairs >= 1,000,000 pairs/s. The torch-autograd implementation of
the same repair is timed in the same run as the baseline."""
import time

import numpy as np
import pytest
import torch
from threadpoolctl import threadpool_limits

from mortar_bench.mortar import MortarRepairer, TorchMortarRepairer, fit
from mortar_bench.tasks import TASKS
from tests.mortar.synthetic import synthetic_dataset

OBS_DIM = max(t.obs_dim for t in TASKS.values())  # the largest observation among the tasks (cube_stack)


@pytest.fixture(scope="module")
def trained():
    return fit(synthetic_dataset(trajectories=100, length=20, obs_dim=OBS_DIM), max_epochs=5)


@pytest.fixture(scope="module", autouse=True)
def one_core():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    with threadpool_limits(1):
        yield
    torch.set_num_threads(threads)


def _pair(repairer, want_evals, obs_dim=OBS_DIM, *others):
    """An (obs, action) pair whose repair takes ``want_evals`` model evaluations (by each of
    ``others`` too)."""
    rng = np.random.default_rng(0)
    for _ in range(100_000):
        obs = rng.normal(0, 0.5, obs_dim)
        obs[0] = rng.uniform(-1.5, 1.0)
        act = rng.uniform(-1, 1, 3)
        if all(r.repair(obs, act)[1]["model_evals"] == want_evals for r in (repairer, *others)):
            return obs, act
    raise AssertionError(f"no pair needing {want_evals} evaluations")


def _median_us(repairer, obs, act, warm: int, runs: int) -> float:
    """A baseline's median repair time, timed by hand beside the benchmarked one."""
    for _ in range(warm):
        repairer.repair(obs, act)
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        repairer.repair(obs, act)
        times.append(time.perf_counter() - start)
    return float(np.median(times)) * 1e6


def test_monitor_only_step(benchmark, trained):
    repairer = MortarRepairer(trained.fast())
    obs, act = _pair(repairer, 1)
    benchmark(repairer.repair, obs, act)
    median_us = benchmark.stats.stats.median * 1e6
    benchmark.extra_info["median_us"] = median_us
    assert median_us <= 20


def test_repaired_step_against_torch_autograd(benchmark, trained):
    repairer = MortarRepairer(trained.fast())
    obs, act = _pair(repairer, 5)  # 1 check + 3 BIM steps + the clipped result
    torch_us = _median_us(TorchMortarRepairer(trained.model, trained.meta), obs, act, warm=20, runs=300)
    benchmark(repairer.repair, obs, act)
    median_us = benchmark.stats.stats.median * 1e6
    benchmark.extra_info.update(median_us=median_us, torch_autograd_us=torch_us, speedup=torch_us / median_us)
    print(f"\nrepaired step: {median_us:.1f} us, torch autograd {torch_us:.0f} us ({torch_us / median_us:.0f}x)")
    assert median_us <= 100


def test_rank_scaled_monitor_step_against_the_papers(benchmark, trained):
    """mortar-sign's monitor on a safe action: the rank scaling of the observation plus one
    prediction, against the paper's monitor step timed in the same run."""
    rank_scaled = fit(synthetic_dataset(trajectories=100, length=20, obs_dim=OBS_DIM), max_epochs=5, diagnostics=False,
                      target="sign", obs_scaling="rank")
    paper, sign = MortarRepairer(trained.fast()), MortarRepairer(rank_scaled.fast())
    obs, act = _pair(sign, 1, OBS_DIM, paper)  # a safe action for both monitors
    paper_us = _median_us(paper, obs, act, warm=200, runs=2000)
    benchmark(sign.repair, obs, act)
    median_us = benchmark.stats.stats.median * 1e6
    benchmark.extra_info.update(median_us=median_us, paper_monitor_us=paper_us, ratio=median_us / paper_us)
    print(f"\nrank-scaled monitor step: {median_us:.1f} us, the paper's {paper_us:.1f} us ({median_us / paper_us:.1f}x)")
    assert median_us <= 20


def test_batched_prediction_throughput(benchmark, trained):
    fast = trained.fast()
    rng = np.random.default_rng(0)
    obs, act = rng.normal(size=(4096, OBS_DIM)).astype(np.float32), rng.uniform(-1, 1, (4096, 3)).astype(np.float32)
    benchmark(fast.predict, obs, act)
    rate = 4096 / benchmark.stats.stats.median
    benchmark.extra_info["pairs_per_second"] = rate
    print(f"\nbatched prediction: {rate:,.0f} pairs/s")
    assert rate >= 1_000_000


# --- every registered repairer on one pair, side by side (README's RQ3 timing table) ---------

REPAIRERS = ("mortar", "safeexp", "nm3", "nm100", "co3", "co100")


@pytest.fixture(scope="module")
def artefacts(trained):
    from mortar_bench.repairers import Artefacts
    from tests.repairers.test_conformance import random_safety_layer

    fitted = fit(synthetic_dataset(trajectories=100, length=20, obs_dim=TASKS["point_reach"].obs_dim), max_epochs=5)
    return Artefacts(predictor=fitted.fast(), safety_layer=random_safety_layer())


@pytest.fixture(scope="module")
def repair_pair(artefacts):
    """One pair that every repairer repairs, MORTAR with all 3 BIM steps."""
    from mortar_bench.repairers import make_repairer

    mortar, safeexp = (make_repairer(n, artefacts) for n in ("mortar", "safeexp"))
    rng = np.random.default_rng(0)
    dim = TASKS["point_reach"].obs_dim
    for _ in range(100_000):
        obs = rng.normal(0, 0.5, dim)
        obs[0] = rng.uniform(-1.5, 1.0)
        act = rng.uniform(-1, 1, 3)
        if mortar.repair(obs, act)[1]["model_evals"] == 5 and safeexp.repair(obs, act)[1]["repaired"]:
            return obs, act
    raise AssertionError("no pair that both MORTAR and SafeExp repair")


@pytest.mark.parametrize("name", REPAIRERS)
def test_repaired_step_of_every_repairer(benchmark, name, artefacts, repair_pair):
    from mortar_bench.repairers import make_repairer

    repairer = make_repairer(name, artefacts)
    _, info = repairer.repair(*repair_pair)
    assert info["repaired"]
    benchmark.group = "repairers"
    benchmark(repairer.repair, *repair_pair)
    median_us = benchmark.stats.stats.median * 1e6
    benchmark.extra_info.update(repairer=name, median_us=median_us, model_evals=info["model_evals"])
    print(f"\n{name}: {median_us:.1f} us, {info['model_evals']} model evaluations")
    limit = {"mortar": 100, "safeexp": 30}.get(name)
    if limit is not None:
        assert median_us <= limit
