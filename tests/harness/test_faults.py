"""Each fault wrapper does what its name says, reproducibly per seed, on any env."""
from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest

from mortar_bench.harness.faults import FAULTS, ActionDelay, ActionNoise, Fault, ObservationNoise
from mortar_bench.tasks import UnknownNameError


class Recorder(gym.Env):
    """Observation = step count; keeps every action it receives."""

    observation_space = gym.spaces.Box(-5.0, 5.0, (2,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
    task = SimpleNamespace(control_hz=60, pushable=None, name="recorder")

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.actions, self.t = [], 0
        return np.zeros(2, np.float32), {}

    def step(self, action):
        self.actions.append(np.asarray(action, float))
        self.t += 1
        return np.full(2, self.t / 100, np.float32), 0.0, False, self.t >= 20, {}


def actions_through(wrapper, seed, action=np.array([0.2, -0.1, 0.0])):
    wrapper.reset(seed=seed)
    for _ in range(20):
        wrapper.step(action)
    return np.array(wrapper.unwrapped.actions)


def test_action_noise_is_seeded_correlated_and_clipped():
    first = actions_through(ActionNoise(Recorder(), sigma=0.5, correlation=0.25), seed=3)
    again = actions_through(ActionNoise(Recorder(), sigma=0.5, correlation=0.25), seed=3)
    other = actions_through(ActionNoise(Recorder(), sigma=0.5, correlation=0.25), seed=4)
    np.testing.assert_array_equal(first, again)
    assert not np.allclose(first, other)
    assert np.all(np.abs(first) <= 1.0) and not np.allclose(first, [0.2, -0.1, 0.0])
    noise = first - [0.2, -0.1, 0.0]
    assert np.corrcoef(noise[:-1, 0], noise[1:, 0])[0, 1] > 0.5  # AR(1) with ρ = e^{-1/15}


def test_observation_noise_leaves_actions_alone():
    env = ObservationNoise(Recorder(), sigma=0.01)
    obs, _ = env.reset(seed=1)
    assert obs.dtype == np.float32 and 0 < np.abs(obs).max() < 0.05
    obs, *_ = env.step(np.zeros(3))
    assert np.abs(obs - 0.01).max() < 0.05 and not np.allclose(obs, 0.01)
    np.testing.assert_array_equal(env.unwrapped.actions[0], np.zeros(3))


@pytest.mark.parametrize("steps", [1, 2])
def test_delay_shifts_actions_by_its_steps(steps):
    env = ActionDelay(Recorder(), steps=steps)
    env.reset(seed=0)
    sent = [np.full(3, 0.01 * k) for k in range(10)]
    for a in sent:
        env.step(a)
    applied = np.array(env.unwrapped.actions)
    np.testing.assert_array_equal(applied[:steps], 0.0)
    np.testing.assert_array_equal(applied[steps:], np.array(sent[:10 - steps]))


def test_push_changes_the_ball_velocity_once_at_a_seeded_step():
    from mortar_bench.env import MortarEnv

    env = Fault.parse("push:speed=0.8,earliest=0.1,latest=0.3").wrap(MortarEnv("ball_balance", backend="mujoco"), "plant")
    plain = MortarEnv("ball_balance", backend="mujoco")
    env.reset(seed=5)
    plain.reset(seed=5)
    assert 6 <= env.at <= 18
    gaps = []
    for _ in range(25):
        env.step(np.zeros(3))
        plain.step(np.zeros(3))
        gaps.append(np.abs(env.unwrapped.backend.read().bodies["ball"].linvel
                           - plain.backend.read().bodies["ball"].linvel).max())
    gaps = np.array(gaps)
    assert np.all(gaps[:env.at] < 1e-9) and gaps[env.at] > 0.3  # nothing before, the impulse at the drawn step
    with pytest.raises(ValueError, match="has none"):
        Fault.parse("push").wrap(MortarEnv("point_reach", backend="mujoco"), "plant")


def test_faults_sit_on_their_side():
    env = Recorder()
    assert Fault.parse("action-noise:sigma=0.1").wrap(env, "plant") is env
    assert isinstance(Fault.parse("action-noise:sigma=0.1").wrap(env, "policy"), ActionNoise)
    assert Fault.parse("delay:steps=2").wrap(env, "policy") is env
    assert Fault.parse("none").wrap(env, "plant") is env and Fault.parse("none").wrap(env, "policy") is env


def test_parsing_names_the_choices():
    assert Fault.parse("delay:steps=2").label() == "delay:steps=2"
    assert Fault.parse("action-noise").with_defaults(sigma=0.3).label() == "action-noise:correlation=0.25,sigma=0.3"
    with pytest.raises(UnknownNameError, match="unknown fault 'wind'; choose one of: " + ", ".join(FAULTS)):
        Fault.parse("wind")
    with pytest.raises(UnknownNameError, match="has no parameter 'sigma'; parameters: steps"):
        Fault.parse("delay:sigma=1")
    with pytest.raises(ValueError, match="unset parameters"):
        Fault.parse("action-noise").wrap(Recorder(), "policy")
