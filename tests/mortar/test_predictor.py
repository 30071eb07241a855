import numpy as np
import pytest
import torch

from mortar_bench.io import InputFileError
from mortar_bench.mortar import FitError, LabelBalanceError, TrainedPredictor, fit
from mortar_bench.mortar.predictor import SplitError
from mortar_bench.mortar.predictor import rq1_metrics, split_trajectories
from tests.mortar.synthetic import synthetic_dataset


@pytest.fixture(scope="module")
def trained():
    return fit(synthetic_dataset(), seed=0, max_epochs=60)


def test_split_is_by_trajectory_7_1_2():
    train, val, test = split_trajectories(100, seed=3)
    assert (len(train), len(val), len(test)) == (70, 10, 20)
    assert not set(train) & set(test) and not set(val) & set(test) and not set(train) & set(val)


def test_learns_a_learnable_score(trained):
    m = trained.meta["test_metrics"]
    assert m["accuracy"] > 0.9 and m["roc_auc"] > 0.95
    assert trained.meta["split_trajectories"] == [140, 20, 40]


def test_repair_statistics_follow_the_paper_on_the_training_split_alone(trained):
    ds = synthetic_dataset()
    train, _, test = split_trajectories(ds.n_trajectories, seed=0)
    s = ds.scores["standard"][train]
    assert trained.meta["psi_max"] == pytest.approx(s.mean() + 2 * s.std())
    act = ds.act[np.isin(ds.traj, train)].astype(float)
    expected_min = np.maximum(act.mean(0) - 2 * act.std(0), act.min(0))
    np.testing.assert_allclose(trained.meta["a_min"], expected_min)
    everything = ds.scores["standard"]
    assert trained.meta["psi_max"] != pytest.approx(everything.mean() + 2 * everything.std(), abs=1e-6)


def test_one_class_labels_are_refused_with_advice():
    ds = synthetic_dataset(trajectories=20, length=3)
    ds.scores["standard"] = np.abs(ds.scores["standard"]) + 0.1
    with pytest.raises(LabelBalanceError, match="raise the noise"):
        fit(ds)
    ds.scores["standard"] = -ds.scores["standard"]
    with pytest.raises(LabelBalanceError, match="lower the noise"):
        fit(ds)


def test_too_few_trajectories_for_a_split_are_refused_with_advice():
    """Five trajectories split 4/0/1: without validation pairs early stopping has nothing to
    keep, so ``fit`` says so (one error class with the label check, which the CLI and cells catch)."""
    ds = synthetic_dataset(trajectories=5, length=3)
    with pytest.raises(SplitError, match=r"too few trajectories for a 7:1:2 .* \(4/0/1\); collect at least 10"):
        fit(ds)
    assert issubclass(SplitError, FitError) and issubclass(LabelBalanceError, FitError)
    ds.meta["groups"] = [0, 0, 1, 1, 2]  # a counterfactual dataset: base episodes are what is split
    with pytest.raises(SplitError, match="too few base episodes"):
        fit(ds)


def test_checkpoint_round_trip_and_fast_path_agree(trained, tmp_path):
    path = trained.save(tmp_path / "m.pt")
    back = TrainedPredictor.load(path)
    assert back.meta == trained.meta
    ds = synthetic_dataset(trajectories=5, length=4, seed=9)
    x = torch.from_numpy(np.concatenate([ds.obs, ds.act], 1))
    with torch.no_grad():
        reference = trained.model(x).numpy()
    np.testing.assert_allclose(back.fast().predict(ds.obs, ds.act), reference, atol=1e-5)
    np.testing.assert_allclose(back.fast().predict(ds.obs[0], ds.act[0]), reference[0], atol=1e-5)


def test_a_checkpoint_that_would_run_code_is_refused(tmp_path):
    class Exploit:
        def __reduce__(self):
            return (print, ("pwned",))

    path = tmp_path / "evil.pt"
    torch.save({"meta": Exploit()}, path)
    with pytest.raises(InputFileError, match="pickled Python objects"):
        TrainedPredictor.load(path)


def test_wrong_shapes_name_both(trained):
    fast = trained.fast()
    with pytest.raises(ValueError, match=r"expects obs \(5,\) and action \(3,\), got obs \(7,\)"):
        fast.predict(np.zeros(7), np.zeros(3))


def test_rq1_metrics_by_hand():
    score = np.array([0.5, 0.2, -0.1, -0.3])
    predicted = np.array([0.4, -0.05, -0.2, 0.1])  # pair 1 false alarm, pair 3 missed
    m = rq1_metrics(score, predicted)
    assert m["accuracy"] == 0.5
    assert m["unsafe_predicted_safe"] == 0.5
    assert m["f1"] == pytest.approx(0.5)
    assert m["roc_auc"] == pytest.approx(0.75)
