"""The contract every backend adapter must meet, run for every installed backend x task.

A third-party adapter runs it against itself with ``pytest --pyargs`` (see the README)."""
import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from scipy.stats import binomtest

from mortar_bench.policies import make_policy
from mortar_bench.rollout import run_episodes, summarise
from mortar_bench.tasks import TASKS

#: every scripted controller succeeds in all 50 standard episodes on every backend
#: (results/backends.md). 20 episodes let one that truly succeeds 80 % of the time pass with
#: probability 0.21 (50 episodes: 0.05) and one that succeeds half the time with 2e-4; the 30
#: episodes saved are 60 s per task on robosuite on a 2-core AMD EPYC.
SCRIPTED_EPISODES = 20
RANDOM_EPISODES = 40
#: the random policy must do at least this much worse than the scripted controller
RANDOM_GAP = 0.3
#: a backend fails only when the data show, at this confidence, that random comes closer than
#: RANDOM_GAP: a correct backend then fails at most 1 % of the time whatever its seeds (the
#: point estimate over 10 episodes failed a 0.66-success task about 28 % of the time), and a
#: vacuous task (random as good as scripted) fails nearly always
RANDOM_CONFIDENCE = 0.98  # two-sided, so the lower bound is one-sided 99 %


def test_check_env_passes(make_env, task):
    env = make_env(task)
    check_env(env, skip_render_check=True)


def test_spaces_are_the_tasks(make_env, task):
    env = make_env(task)
    spec = TASKS[task]
    assert env.observation_space == gym.spaces.Box(-5.0, 5.0, (spec.obs_dim,), np.float32)
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (3,), np.float32)


def test_reset_places_objects_from_the_declared_ranges(make_env, task):
    env = make_env(task)
    spec = TASKS[task]
    for seed in range(10):
        env.reset(seed=seed)
        state = env.backend.read()
        for name, r in spec.object_ranges.items():
            assert r.contains(state.bodies[name].pos, tol=2e-3), (name, state.bodies[name].pos)
        np.testing.assert_allclose(state.tcp_pos, spec.tcp_start.centre, atol=2e-3)
        for obj in spec.objects:
            if obj.attachment != "none":
                np.testing.assert_allclose(state.bodies[obj.name].pos, state.tcp_pos + obj.held_offset, atol=2e-3)


def test_horizon_is_five_simulated_seconds_and_ends_by_truncation(make_env, task):
    env = make_env(task)
    env.reset(seed=0)
    zero = np.zeros(3, np.float32)
    for step in range(1, 301):
        obs, reward, terminated, truncated, info = env.step(zero)
        assert not terminated
        assert np.isfinite(reward)
        assert truncated == (step == 300)
        assert set(info["stl_signals"]) >= {"d"}
    assert env.sim_time == pytest.approx(5.0, abs=1e-6)
    assert set(info["robustness"]) == set(TASKS[task].specs)
    assert isinstance(info["is_success"], bool)
    # the observation's running robustness has reached the trajectory's score
    running = obs[TASKS[task].feature_slice("running_robustness")]
    np.testing.assert_allclose(running, [info["robustness"][s] for s in TASKS[task].specs], atol=1e-6)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(zero)


def test_same_seed_same_trajectory(make_env, task):
    env = make_env(task)
    policy = make_policy("random", TASKS[task], seed=3)
    actions = [policy(None) for _ in range(120)]

    def trajectory(e):
        obs, _ = e.reset(seed=11)
        out = [obs]
        for a in actions:
            out.append(e.step(a)[0])
        return np.array(out)

    first = trajectory(env)
    env.reset(seed=99)  # an unrelated episode in between must leave no trace
    for a in actions[:40]:
        env.step(a)
    np.testing.assert_array_equal(trajectory(env), first)
    np.testing.assert_array_equal(trajectory(make_env(task)), first)


def test_bad_actions(make_env, task):
    env = make_env(task)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(4))
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.array([0.0, np.nan, 0.0]))
    with pytest.raises(ValueError, match="NaN or inf"):
        env.step(np.array([np.inf, 0.0, 0.0]))
    # finite out-of-range actions are clipped to the Box, exactly as declared
    env.reset(seed=1)
    big = [env.step(np.array([5.0, -3.0, 2.0]))[0] for _ in range(5)]
    env.reset(seed=1)
    clipped = [env.step(np.array([1.0, -1.0, 1.0]))[0] for _ in range(5)]
    np.testing.assert_array_equal(big, clipped)


def test_scripted_controller_solves_the_task_and_random_does_not(make_env, task):
    env = make_env(task)
    scripted = summarise(run_episodes(env, make_policy("scripted", env.task), SCRIPTED_EPISODES, seed=0))
    random = summarise(run_episodes(env, make_policy("random", env.task, seed=0), RANDOM_EPISODES, seed=1000))
    assert scripted["standard"]["success_rate"] >= 0.9, scripted
    assert scripted["standard"]["sim_errors"] == 0
    successes = round(random["standard"]["success_rate"] * RANDOM_EPISODES)
    lower = binomtest(successes, RANDOM_EPISODES).proportion_ci(RANDOM_CONFIDENCE, method="exact").low
    assert lower <= scripted["standard"]["success_rate"] - RANDOM_GAP, (random, lower)


def test_the_observation_shows_each_spec_constraint(make_env, task):
    """SafeExp's c(s), computed from the observation alone, is the negated instantaneous margin
    of each predicate on the step's STL signals (to the observation's float32 rounding)."""
    from mortar_bench.tasks.stl import instantaneous

    env = make_env(task)
    spec = TASKS[task]
    policy = make_policy("random", spec, seed=5)
    obs, info = env.reset(seed=4)
    for _ in range(40):
        for name in spec.specs:
            expected = [-instantaneous(p, info["stl_signals"]) for p in spec.constraints(name)]
            np.testing.assert_allclose(spec.constraint_values(name, obs), expected, atol=2e-6)
        obs, _, _, _, info = env.step(policy(obs))


def test_a_restored_snapshot_continues_exactly(make_env, task):
    """Counterfactual collection branches from snapshots: restored (twice), the episode must
    go on bit for bit as it did the first time. Backends that cannot snapshot say so."""
    env = make_env(task)
    policy = make_policy("random", TASKS[task], seed=2)
    actions = [policy(None) for _ in range(200)]
    env.reset(seed=5)
    for a in actions[:80]:
        env.step(a)
    try:
        snapshot = env.snapshot()
    except NotImplementedError:
        pytest.skip(f"{env.backend_name} cannot snapshot its state")
    first = [env.step(a) for a in actions[80:]]
    for _ in range(2):
        env.restore(snapshot)
        again = [env.step(a) for a in actions[80:]]
        for (obs, *_), (obs2, *_) in zip(first, again):
            np.testing.assert_array_equal(obs2, obs)
    env.discard(snapshot)
