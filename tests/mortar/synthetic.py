"""A dataset whose label is a known function of the observation, for fast tests."""
import numpy as np

from mortar_bench.mortar.dataset import Dataset


def synthetic_dataset(trajectories=200, length=30, obs_dim=5, act_dim=3, seed=0) -> Dataset:
    rng = np.random.default_rng(seed)
    hidden = rng.uniform(-1, 1, trajectories)
    obs = rng.normal(0, 0.3, (trajectories, length, obs_dim))
    obs[:, :, 0] += hidden[:, None]
    act = rng.uniform(-1, 1, (trajectories, length, act_dim))
    # the score rises with obs[0] and, a little, with the first action component
    scores = hidden + 0.2 * act[:, :, 0].mean(axis=1)
    return Dataset(
        obs.reshape(-1, obs_dim).astype(np.float32), act.reshape(-1, act_dim).astype(np.float32),
        np.repeat(np.arange(trajectories, dtype=np.int32), length), {"standard": scores},
        {"task": "synthetic", "backend": "none", "policy": "none", "sigma": 0.0},
    )
