"""The compiled repair matches the numpy reference: same decisions, same evaluations,
actions and predictions within 1e-9, the same refusals."""
import numpy as np
import pytest

from mortar_bench.mortar import MortarRepairer, fit
from mortar_bench.mortar import kernel
from tests.mortar.synthetic import synthetic_dataset

pytestmark = pytest.mark.skipif(not kernel.AVAILABLE, reason="numba is not installed")


@pytest.fixture(scope="module")
def fast():
    return fit(synthetic_dataset(obs_dim=16), max_epochs=20).fast()


@pytest.mark.parametrize("settings", [{}, {"epsilon": 0.3, "iterations": 10}, {"alpha": 2.0}])
def test_compiled_matches_numpy(fast, settings):
    compiled, reference = MortarRepairer(fast, **settings), MortarRepairer(fast, compiled=False, **settings)
    assert compiled.compiled and not reference.compiled
    rng = np.random.default_rng(1)
    repaired = 0
    for _ in range(3000):
        obs = rng.normal(0, 0.5, 16)
        obs[0] = rng.uniform(-1.5, 1.0)
        act = rng.uniform(-1, 1, 3).astype(np.float32)  # what an env's policy returns
        a, info_a = compiled.repair(obs.astype(np.float32), act)
        b, info_b = reference.repair(obs.astype(np.float32), act)
        assert info_a["repaired"] == info_b["repaired"] and info_a["model_evals"] == info_b["model_evals"]
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)
        assert info_a["psi_before"] == pytest.approx(info_b["psi_before"], abs=1e-9)
        assert info_a["psi_after"] == pytest.approx(info_b["psi_after"], abs=1e-9)
        repaired += info_a["repaired"]
    assert 500 < repaired < 2900  # both branches exercised


def test_compiled_refuses_what_numpy_refuses(fast):
    repairer = MortarRepairer(fast)
    with pytest.raises(ValueError, match="observation contains NaN or inf"):
        repairer.repair(np.full(16, np.nan), np.zeros(3))
    with pytest.raises(ValueError, match="action contains NaN or inf"):
        repairer.repair(np.zeros(16), np.array([0.0, np.inf, 0.0]))
    with pytest.raises(ValueError, match="expects obs"):
        repairer.repair(np.zeros(15), np.zeros(3))
    with pytest.raises(ValueError, match="one pair"):
        repairer.repair(np.zeros((2, 16)), np.zeros((2, 3)))


def test_one_observation_is_rank_scaled_as_the_numpy_reference_does():
    from mortar_bench.mortar.predictor import RankScaling, rank_knots

    rng = np.random.default_rng(4)
    train = np.column_stack([rng.normal(size=2000), np.round(rng.normal(size=2000), 1),
                             np.where(rng.random(2000) < 0.5, 0.0, rng.exponential(size=2000)), np.ones(2000)])
    scaling = RankScaling(rank_knots(train))
    rows = np.vstack([train[:300], rng.normal(0, 3, (300, 4)), np.zeros((1, 4)), [[np.nan, np.inf, -np.inf, 1.0]]])
    batch = scaling(rows, compiled=False)
    for row, expected in zip(rows, batch):
        np.testing.assert_allclose(scaling(row), expected, rtol=0, atol=1e-12)


def test_a_rank_scaled_predictor_repairs_alike_compiled_and_in_numpy():
    ds = synthetic_dataset(obs_dim=6)
    fast = fit(ds, max_epochs=20, target="sign", obs_scaling="rank").fast()
    compiled, reference = MortarRepairer(fast), MortarRepairer(fast, compiled=False)
    assert compiled.compiled
    repaired = 0
    for obs, act in zip(ds.obs[::7], ds.act[::7]):
        a, info_a = compiled.repair(obs, act)
        b, info_b = reference.repair(obs, act)
        assert info_a["repaired"] == info_b["repaired"] and info_a["model_evals"] == info_b["model_evals"]
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)
        assert info_a["psi_before"] == pytest.approx(info_b["psi_before"], abs=1e-9)
        repaired += info_a["repaired"]
    assert 0 < repaired < len(ds.obs[::7])
    broken = ds.obs[0].copy()
    broken[2] = np.nan
    with pytest.raises(ValueError, match="observation contains NaN or inf"):
        compiled.repair(broken, ds.act[0])
