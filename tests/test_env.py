"""MortarEnv behaviour that is not backend-specific: ids, specs, info, failure handling."""
import math

import gymnasium as gym
import numpy as np
import pytest

import mortar_bench
from mortar_bench.backends import SimulationError
from mortar_bench.tasks import TASKS, UnknownNameError


@pytest.mark.parametrize("task", list(TASKS))
def test_registered_gymnasium_ids(task):
    env = gym.make(f"mortar_bench/{TASKS[task].env_id}", backend="mujoco")
    obs, info = env.reset(seed=0)
    assert obs.shape == (TASKS[task].obs_dim,)
    assert env.spec.max_episode_steps == 300
    env.close()


def test_unknown_spec_names_the_tasks_specs():
    with pytest.raises(UnknownNameError, match="no 'strict' spec; choose one of: standard"):
        mortar_bench.make("peg_in_hole", spec="strict")


def test_unknown_backend_lists_installed_ones():
    with pytest.raises(UnknownNameError, match="installed backends: mujoco"):
        mortar_bench.make("point_reach", backend="isaac")


def test_spec_option_decides_is_success():
    env = mortar_bench.make("point_reach", spec="strict")
    env.reset(seed=0)
    for _ in range(300):
        *_, info = env.step(np.zeros(3, np.float32))
    assert info["is_success"] == (info["robustness"]["strict"] > 0)
    assert info["robustness"]["standard"] > info["robustness"]["strict"]


def test_reward_is_the_sum_of_named_terms():
    env = mortar_bench.make("cube_stack")
    env.reset(seed=0)
    _, reward, *_, info = env.step(np.zeros(3, np.float32))
    assert reward == pytest.approx(sum(info["reward_terms"].values()))
    assert set(info["reward_terms"]) == {"xy_distance", "height_error", "stacked_bonus"}


def test_simulation_error_ends_the_episode_without_nan(monkeypatch):
    env = mortar_bench.make("ball_catch")
    obs, _ = env.reset(seed=0)
    env.step(np.zeros(3, np.float32))

    def explode():
        raise SimulationError("MuJoCo rejected the accelerations")

    monkeypatch.setattr(env.backend, "advance", explode)
    obs, reward, terminated, truncated, info = env.step(np.zeros(3, np.float32))
    assert terminated and not truncated
    assert "rejected" in info["sim_error"]
    assert np.all(np.isfinite(obs)) and reward == 0.0
    assert all(v == -math.inf for v in info["robustness"].values())
    with pytest.raises(RuntimeError, match=r"simulation error \(MuJoCo rejected the accelerations\); call reset"):
        env.step(np.zeros(3, np.float32))  # the broken simulator is not driven further
    monkeypatch.undo()
    env.reset(seed=0)
    assert not env.step(np.zeros(3, np.float32))[2]  # a reset starts afresh


def test_object_through_the_floor_is_a_simulation_error():
    env = mortar_bench.make("ball_catch")
    env.reset(seed=0)
    data, model = env.backend.data, env.backend.model
    adr = model.jnt_qposadr[model.body_jntadr[model.body("ball").id]]
    data.qpos[adr + 2] = -1.0
    *_, terminated, _, info = env.step(np.zeros(3, np.float32))
    assert terminated and "fell through the floor" in info["sim_error"]


def test_step_before_reset_is_an_error():
    env = mortar_bench.make("point_reach")
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(3))


def test_two_fresh_environments_with_one_seed_agree():
    actions = np.random.default_rng(5).uniform(-1, 1, (60, 3))

    def run():
        env = mortar_bench.make("peg_in_hole")
        obs = [env.reset(seed=21)[0]]
        obs += [env.step(a)[0] for a in actions]
        env.close()
        return np.array(obs)

    np.testing.assert_array_equal(run(), run())


@pytest.mark.parametrize("task", ["cube_stack", "peg_in_hole", "ball_balance"])
def test_final_robustness_from_the_running_monitors_equals_rtamts(task):
    """The last step reports the running monitors' values; rtamt over the recorded signals
    stays the reference (◇ with a conjunction, □ over a window, □ with two specs)."""
    from mortar_bench.env import MortarEnv
    from mortar_bench.policies import make_policy

    env = MortarEnv(task, backend="mujoco")
    policy = make_policy("random", env.task, seed=3)
    obs, _ = env.reset(seed=3)
    truncated = False
    while not truncated:
        obs, _, _, truncated, info = env.step(policy(obs))
    assert info["robustness"] == env.trajectory_robustness()
