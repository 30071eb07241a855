import numpy as np
import pytest

from mortar_bench.io import InputFileError
from mortar_bench.mortar.dataset import Dataset
from tests.mortar.synthetic import synthetic_dataset


def test_round_trip_keeps_arrays_metadata_and_summary(tmp_path):
    ds = synthetic_dataset(trajectories=20, length=5)
    path = ds.save(tmp_path / "d.npz")
    back = Dataset.load(path)
    np.testing.assert_array_equal(back.obs, ds.obs)
    np.testing.assert_array_equal(back.traj, ds.traj)
    np.testing.assert_array_equal(back.scores["standard"], ds.scores["standard"])
    assert back.meta["task"] == "synthetic"
    assert back.meta["summary"]["trajectories"] == 20
    assert not list(tmp_path.glob("*.tmp"))


def test_every_pair_carries_its_trajectory_score():
    ds = synthetic_dataset(trajectories=4, length=3)
    np.testing.assert_array_equal(ds.labels("standard"), np.repeat(ds.scores["standard"], 3))
    with pytest.raises(KeyError, match="has: standard"):
        ds.labels("strict")


def test_a_file_with_pickled_objects_is_refused(tmp_path):
    path = tmp_path / "evil.npz"
    np.savez(path, obs=np.array([object()], dtype=object))
    with pytest.raises(InputFileError, match="pickled Python objects"):
        Dataset.load(path)
