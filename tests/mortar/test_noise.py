"""The collection noise: AR(1) on every step, or in one burst with the policy alone around it."""
import numpy as np
import pytest

from mortar_bench.mortar.collect import NoiseSearchError, NoisyPolicy


class Constant:
    def __call__(self, obs):
        return np.array([0.1, -0.2, 0.3])


def actions(burst, seed=0, steps=300, sigma=0.5):
    policy = NoisyPolicy(Constant(), sigma, np.random.default_rng(seed), -np.ones(3), np.ones(3), burst=burst,
                         horizon=steps)
    return policy, np.array([policy(None) for _ in range(steps)])


def test_burst_noise_lies_in_one_window_of_its_length():
    policy, acts = actions(burst=30)
    noisy = np.flatnonzero(np.any(acts != [0.1, -0.2, 0.3], axis=1))
    start, end = policy.window
    assert end - start == 30 and noisy.min() >= start and noisy.max() < end and len(noisy) == 30
    assert actions(burst=30, seed=1)[0].window != policy.window  # the window is drawn per trajectory


def test_without_a_burst_every_step_is_noisy_and_the_stream_is_unchanged():
    _, acts = actions(burst=None)
    assert np.all(np.any(acts != [0.1, -0.2, 0.3], axis=1))
    # the same generator drives the same AR(1) process as before bursts existed
    rng = np.random.default_rng(0)
    rho = np.exp(-(1 / 60) / 0.25)
    noise = rng.normal(0, 0.5, 3)
    expected = []
    for _ in range(300):
        expected.append(np.clip(np.array([0.1, -0.2, 0.3]) + noise, -1, 1))
        noise = rho * noise + np.sqrt(1 - rho**2) * rng.normal(0, 0.5, 3)
    np.testing.assert_array_equal(acts, np.array(expected))


def test_bad_bursts_and_the_search_curve():
    with pytest.raises(ValueError, match="1 to 300 steps"):
        actions(burst=301)
    err = NoiseSearchError("no σ", [{"sigma": 0.1, "success_rate": 0.9}])
    assert err.curve[0]["sigma"] == 0.1 and str(err) == "no σ"
