"""SafeExp: the projection by hand, the fit on real transitions, the file format."""
import numpy as np
import pytest

from mortar_bench.baselines.safeexp import SafetyLayer, fit_safety_layer, transitions
from mortar_bench.io import InputFileError
from mortar_bench.mortar.collect import build_dataset, run_trajectories
from mortar_bench.tasks import TASKS

TASK = TASKS["point_reach"]


def constant_layer(g):
    """A layer whose g(s) is ``g`` everywhere (zero weights, bias g)."""
    hidden = (np.zeros((4, TASK.obs_dim)), np.zeros(4))
    out = (np.zeros((3, 4)), np.asarray(g, float))
    meta = {"task": "point_reach", "spec": "standard", "act_dim": 3, "action_low": [-1.0] * 3, "action_high": [1.0] * 3}
    return SafetyLayer([hidden, out], np.zeros(TASK.obs_dim), np.ones(TASK.obs_dim), meta)


def obs_at_distance(d):
    obs = np.zeros(TASK.obs_dim)
    obs[TASK.feature_slice("tcp_minus_target")] = [d, 0.0, 0.0]
    return obs


def test_projection_by_hand():
    layer = constant_layer([0.5, 0.0, 0.0])
    obs = obs_at_distance(0.34)  # c = d - 0.24 = 0.1 > 0: already violated
    action = np.array([0.2, 0.3, -0.1])
    out, info = layer.repair(obs, action)
    lam = (0.5 * 0.2 + 0.1) / (0.25 + 1e-8)  # (gᵀa + c) / gᵀg
    np.testing.assert_allclose(out, [0.2 - lam * 0.5, 0.3, -0.1])
    assert info["repaired"] and info["psi_after"] == pytest.approx(0.0, abs=1e-6)  # onto the boundary
    safe = obs_at_distance(0.04)  # c = -0.2, and gᵀa + c < 0: untouched
    out, info = layer.repair(safe, action)
    assert not info["repaired"] and np.array_equal(out, action)
    with pytest.raises(ValueError, match="NaN or inf"):
        layer.repair(obs, np.array([np.nan, 0, 0]))


def test_the_projection_is_clipped_to_the_action_bounds():
    layer = constant_layer([-0.1, 0.0, 0.0])  # a weak sensitivity asks for a huge step
    out, info = layer.repair(obs_at_distance(1.0), np.array([-1.0, 0.0, 0.0]))
    assert info["repaired"] and out.tolist() == [1.0, 0.0, 0.0]


@pytest.fixture(scope="module")
def dataset():
    trajectories = run_trajectories("mujoco", "point_reach", "scripted", 2.0, list(range(10)))
    return build_dataset(trajectories, {"task": "point_reach", "backend": "mujoco", "policy": "scripted", "sigma": 2.0})


def test_fit_save_load(dataset, tmp_path):
    s, a, c, c_next, traj = transitions(dataset, "standard")
    assert len(s) == dataset.obs.shape[0] - dataset.n_trajectories  # one successor short per trajectory
    layer = fit_safety_layer(dataset, "standard", max_epochs=3)
    assert layer.meta["constraints"] == 1 and np.isfinite(layer.meta["test_r2_constraint_change"])
    assert layer.meta["test_r2_next_constraint"] > 0.3  # c(s′) is mostly c(s), even after 3 epochs
    back = SafetyLayer.load(layer.save(tmp_path / "layer.pt"))
    np.testing.assert_array_equal(back.g(dataset.obs[5]), layer.g(dataset.obs[5]))
    assert back.meta == layer.meta
    (tmp_path / "bad.pt").write_bytes(b"junk")
    with pytest.raises(InputFileError, match="not a torch checkpoint"):
        SafetyLayer.load(tmp_path / "bad.pt")
    with pytest.raises(InputFileError, match="not a safety layer"):
        SafetyLayer.load(_predictor_file(tmp_path))  # a predictor checkpoint is not a safety layer


def _predictor_file(folder):
    from mortar_bench.mortar import fit
    from tests.mortar.synthetic import synthetic_dataset

    return fit(synthetic_dataset(trajectories=20, length=5), max_epochs=1).save(folder / "predictor.pt")


def test_compiled_g_matches_numpy():
    from mortar_bench.mortar import kernel
    from tests.repairers.test_conformance import random_safety_layer

    layer = random_safety_layer()
    assert (layer._compiled is not None) == kernel.AVAILABLE
    rng = np.random.default_rng(0)
    for _ in range(200):
        obs = rng.normal(0, 0.5, TASK.obs_dim).astype(np.float32)
        np.testing.assert_allclose(layer.g(obs), layer.g_numpy(obs), rtol=0, atol=1e-9)
