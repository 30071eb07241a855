import copy

import gymnasium as gym
import numpy as np
import pytest
import torch

from mortar_bench.mortar import MortarRepairer, RepairedPolicy, RepairWrapper, TorchMortarRepairer, fit
from mortar_bench.mortar.repair import EPSILON, ITERATIONS
from tests.mortar.synthetic import synthetic_dataset


@pytest.fixture(scope="module")
def trained():
    return fit(synthetic_dataset(), seed=0, max_epochs=40)


@pytest.fixture(scope="module")
def fast(trained):
    return MortarRepairer(trained.fast())


def random_pairs(n, seed=1):
    rng = np.random.default_rng(seed)
    obs = rng.normal(0, 0.5, (n, 5))
    obs[:, 0] = rng.uniform(-1.2, 0.6, n)  # mostly unsafe to mostly safe
    return obs, rng.uniform(-1, 1, (n, 3))


@pytest.fixture(scope="module")
def sign_trained():
    return fit(synthetic_dataset(), seed=0, max_epochs=40, target="sign", obs_scaling="rank")


@pytest.mark.parametrize("dtype", ["float64", "float32", "sign fit"])
def test_fast_path_matches_torch_autograd(trained, sign_trained, fast, dtype):
    if dtype == "sign fit":  # a rank-scaled predictor: both paths scale the raw observation
        trained, fast, dtype = sign_trained, MortarRepairer(sign_trained.fast()), "float32"
    model = copy.deepcopy(trained.model)  # the module-scoped model stays float32 for the other tests
    reference = TorchMortarRepairer(model.double() if dtype == "float64" else model, trained.meta)
    assert next(reference.model.parameters()).dtype == getattr(torch, dtype)
    obs, act = random_pairs(300)
    repaired = 0
    for o, a in zip(obs, act):
        x, ix = fast.repair(o, a)
        y, iy = reference.repair(o, a)
        np.testing.assert_allclose(x, y, atol=1e-5)
        assert ix["repaired"] == iy["repaired"]
        assert ix["psi_after"] == pytest.approx(iy["psi_after"], abs=1e-5)
        repaired += ix["repaired"]
    assert 30 < repaired < 270  # both branches exercised


def test_batched_prediction_matches_single_pairs(trained):
    obs, act = random_pairs(100, seed=5)
    fast = trained.fast()
    single = np.array([fast.predict(o, a) for o, a in zip(obs, act)])
    np.testing.assert_allclose(fast.predict(obs, act), single, rtol=1e-5, atol=1e-5)


def test_batch_gives_the_single_pair_results(fast):
    obs, act = random_pairs(200, seed=2)
    batch, info = fast.repair_batch(obs, act)
    for i in range(len(obs)):
        single, sinfo = fast.repair(obs[i], act[i])
        np.testing.assert_array_equal(batch[i], single)
        assert info["repaired"][i] == sinfo["repaired"]
        assert info["model_evals"][i] == sinfo["model_evals"]
        assert info["psi_after"][i] == pytest.approx(sinfo["psi_after"])


def test_safe_actions_pass_unchanged_after_one_evaluation(fast):
    obs = np.array([1.0, 0, 0, 0, 0])
    action = np.array([0.3, -0.2, 0.1])
    out, info = fast.repair(obs, action)
    assert not info["repaired"] and info["model_evals"] == 1 and info["seconds"] > 0
    np.testing.assert_array_equal(out, action)


def test_repair_raises_the_prediction_within_bounds(fast):
    obs, act = random_pairs(300, seed=4)
    out, info = fast.repair_batch(obs, act)
    r = info["repaired"]
    assert r.any()
    # sign steps and the final clip guarantee no increase for a single pair, but on a
    # smooth model nearly all repaired pairs gain
    assert np.mean(info["psi_after"][r] > info["psi_before"][r]) > 0.9
    assert np.all(out[r] >= np.asarray(fast.a_min) - 1e-12) and np.all(out[r] <= np.asarray(fast.a_max) + 1e-12)
    # at most 3 BIM steps of 0.1 per dimension
    assert np.all(np.abs(out[r] - act[r]) <= 0.3 + 1e-9)
    assert np.all(info["model_evals"][r] <= 5)


def test_nan_is_refused_before_it_reaches_a_simulator(fast):
    with pytest.raises(ValueError, match="action contains NaN"):
        fast.repair(np.zeros(5), np.array([0.0, np.nan, 0.0]))
    with pytest.raises(ValueError, match="observation contains NaN"):
        fast.repair(np.full(5, np.inf), np.zeros(3))


def test_repaired_policy_wraps_any_callable(fast):
    policy = RepairedPolicy(lambda obs: np.array([-1.0, -1.0, -1.0]), fast)
    out = policy(np.array([-0.5, 0, 0, 0, 0]))
    assert out.shape == (3,) and policy.last_info["repaired"]


class FiveByThree(gym.Env):
    observation_space = gym.spaces.Box(-np.inf, np.inf, (5,), np.float64)
    action_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.array([-0.5, 0, 0, 0, 0]), {}

    def step(self, action):
        self.last_action = action
        return np.array([-0.5, 0, 0, 0, 0]), 0.0, False, False, {}


def test_env_wrapper_repairs_with_the_current_observation(fast):
    env = RepairWrapper(FiveByThree(), fast)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([-1.0, -1.0, -1.0], np.float32))
    assert info["repair"]["repaired"]
    assert env.unwrapped.last_action.dtype == np.float32
    assert not np.allclose(env.unwrapped.last_action, -1.0)
    assert info["repair"]["shift"] == pytest.approx(np.max(np.abs(env.unwrapped.last_action + 1.0)), abs=1e-6)
    assert 0 < info["repair"]["shift"] <= EPSILON * ITERATIONS + 1e-9  # three sign steps of ε at most


def test_env_wrapper_refuses_mismatched_spaces(fast):
    with pytest.raises(ValueError, match="expects obs"):
        RepairWrapper(gym.make("Pendulum-v1"), fast)


def test_the_sham_flags_the_same_steps_with_the_same_budget_and_random_signs(trained):
    """The control differs from MORTAR in the step signs alone: same monitor, same number of
    ±ε moves, directions that disagree with ∇ₐM's on some pairs, and the same output twice."""
    from mortar_bench.mortar.repair import EPSILON, ShamRepairer

    mortar, sham = MortarRepairer(trained.fast(), compiled=False), ShamRepairer(trained.fast())
    disagree = 0
    for obs, act in zip(*random_pairs(200)):
        m, m_info = mortar.repair(obs, act)
        s, s_info = sham.repair(obs, act)
        assert s_info["repaired"] == m_info["repaired"] and s_info["psi_before"] == m_info["psi_before"]
        if not s_info["repaired"]:
            np.testing.assert_array_equal(s, act)
            continue
        # every component moved by a whole number of ε (a sum of ±ε steps), unless the box clipped it
        steps = (s - act) / EPSILON
        inside = (s > sham.a_min + 1e-9) & (s < sham.a_max - 1e-9)
        np.testing.assert_allclose(steps[inside], np.round(steps[inside]), atol=1e-6)
        disagree += bool(np.any(np.sign(s - act) != np.sign(m - act)))
        np.testing.assert_array_equal(sham.repair(obs, act)[0], s)
    assert disagree > 0


def test_a_carried_patch_decays_over_the_next_actions_and_reset_drops_it(trained):
    """After a repair, the next action is π's plus ρ times the executed patch; a repairer that
    carries nothing (ρ = 0) is MORTAR step for step; reset starts the next episode clean."""
    from mortar_bench.mortar.repair import CarriedMortarRepairer

    mortar = MortarRepairer(trained.fast(), compiled=False)
    obs, act = random_pairs(200, seed=7)
    flagged = next(i for i in range(len(obs)) if mortar.repair(obs[i], act[i])[1]["repaired"])
    carry = CarriedMortarRepairer(trained.fast(), decay=0.5, compiled=False)
    first, info = carry.repair(obs[flagged], act[flagged])
    assert info["repaired"] and not info["carried"]
    np.testing.assert_array_equal(first, mortar.repair(obs[flagged], act[flagged])[0])
    safe = next(i for i in range(len(obs))
                if not mortar.repair(obs[i], np.clip(act[i] + 0.5 * (first - act[flagged]), mortar.a_min, mortar.a_max))[1]["repaired"])
    expected = np.clip(act[safe] + 0.5 * (first - act[flagged]), carry.a_min, carry.a_max)
    second, info = carry.repair(obs[safe], act[safe])
    assert info["carried"] and not info["repaired"]
    np.testing.assert_array_equal(second, expected)
    carry.reset(0)
    np.testing.assert_array_equal(carry.repair(obs[safe], act[safe])[0], mortar.repair(obs[safe], act[safe])[0])

    memoryless = CarriedMortarRepairer(trained.fast(), decay=0.0, compiled=False)
    for o, a in zip(obs, act):
        np.testing.assert_array_equal(memoryless.repair(o, a)[0], mortar.repair(o, a)[0])


def test_the_wrapper_and_the_repaired_policy_reset_a_carried_patch(trained):
    from mortar_bench.mortar.repair import CarriedMortarRepairer

    carry = CarriedMortarRepairer(trained.fast(), decay=0.9)
    carry._patch = np.ones(3)
    RepairedPolicy(lambda obs: np.zeros(3), carry).reset(0)
    assert carry._patch is None
    carry._patch = np.ones(3)
    RepairWrapper(FiveByThree(), carry).reset(seed=0)
    assert carry._patch is None
