import numpy as np
import pytest
import torch

from mortar_bench.io import InputFileError
from mortar_bench.mortar import FitError, LabelBalanceError, TrainedPredictor, fit
from mortar_bench.mortar.predictor import SplitError
from mortar_bench.mortar.predictor import RANK_KNOTS, RankScaling, rank_knots, rq1_metrics, split_trajectories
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


# -- the sign fit: M to the sign of ψ on rank-scaled observations ---------------------------------

def _tied_observations(rng, n=3000):
    """Continuous features, one that sits at one value 40 % of the time, a coarse one, a constant."""
    return np.column_stack([rng.normal(size=n), np.round(rng.exponential(size=n), 1),
                            np.where(rng.random(n) < 0.4, 0.04, rng.normal(size=n)), np.full(n, 2.0)])


def test_rank_scaling_is_sklearns_quantile_transform_with_ties_in_the_middle():
    from scipy.special import ndtri
    from sklearn.preprocessing import QuantileTransformer

    rng = np.random.default_rng(0)
    train = _tied_observations(rng)
    scaling = RankScaling(rank_knots(train))
    assert scaling.knots.shape == (4, RANK_KNOTS)
    reference = QuantileTransformer(n_quantiles=RANK_KNOTS, output_distribution="normal", subsample=None).fit(train)
    probe = _tied_observations(rng, 500) * 1.5  # values between, on and beyond the knots
    probe[:100, 2] = 0.04
    probe[:, 3] = 2.0
    scaled = scaling(probe, compiled=False)
    # sklearn sends a value equal to the lowest or highest knot to the extreme, whatever the ties there
    at_bound = (probe == scaling.knots[:, 0]) | (probe == scaling.knots[:, -1])
    np.testing.assert_allclose(scaled[:, :3][~at_bound[:, :3]], reference.transform(probe)[:, :3][~at_bound[:, :3]],
                               atol=1e-8)
    zero = probe[:, 1] == 0.0  # the coarse feature's lowest value, shared by its first knots: their middle rank
    tied = np.flatnonzero(scaling.knots[1] == 0.0)
    assert zero.any() and np.allclose(scaled[zero, 1], ndtri(tied.mean() / (RANK_KNOTS - 1)))
    assert np.all(scaled[:, 3] == 0.0)  # a constant feature: the middle of its ranks (sklearn says −5.2)
    assert np.all(np.diff(scaling(np.sort(probe, axis=0), compiled=False)[:, :3], axis=0) >= 0)  # monotone
    broken = probe[0].copy()
    broken[1], broken[2] = np.nan, np.inf
    assert np.isnan(scaling(broken[None], compiled=False)[0, 1:3]).all()


def test_an_unknown_target_or_scaling_is_refused_with_the_choices():
    ds = synthetic_dataset(trajectories=20, length=3)
    with pytest.raises(ValueError, match="unknown target 'robustness'; choose one of: psi, sign"):
        fit(ds, target="robustness")
    with pytest.raises(ValueError, match="unknown observation scaling 'minmax'; choose one of: standard, rank"):
        fit(ds, obs_scaling="minmax")


@pytest.fixture(scope="module")
def sign_trained():
    ds = synthetic_dataset()
    ds.obs[:, 0] = np.sinh(3 * ds.obs[:, 0])  # heavy-tailed, as the running robustness is
    ds.scores["standard"] = ds.scores["standard"] * 1e-3  # ψ of millimetres: a ψ fit's outputs would be as small
    return ds, fit(ds, seed=0, max_epochs=60, target="sign", obs_scaling="rank")


def test_the_sign_fit_learns_the_sign_and_targets_the_safe_label(sign_trained):
    ds, trained = sign_trained
    meta = trained.meta
    assert (meta["target"], meta["obs_scaling"], meta["psi_max"]) == ("sign", "rank", 1.0)
    train, _, _ = split_trajectories(ds.n_trajectories, seed=0)
    np.testing.assert_allclose(meta["obs_rank_knots"], rank_knots(ds.obs[np.isin(ds.traj, train)]))
    assert meta["test_metrics"]["roc_auc"] > 0.95 and meta["test_metrics"]["accuracy"] > 0.9
    predicted = trained.fast().predict(ds.obs, ds.act)
    assert 0.3 < np.median(np.abs(predicted)) < 1.5  # the ±1 labels' scale, not ψ's


def test_a_rank_scaled_checkpoint_scales_raw_observations_itself(sign_trained, tmp_path):
    ds, trained = sign_trained
    back = TrainedPredictor.load(trained.save(tmp_path / "sign.pt"))
    assert back.meta == trained.meta
    fast = back.fast()
    scaled = RankScaling(np.asarray(trained.meta["obs_rank_knots"]))(ds.obs[:50], compiled=False)
    with torch.no_grad():
        reference = trained.model(torch.from_numpy(np.concatenate([scaled, ds.act[:50]], 1).astype(np.float32))).numpy()
    np.testing.assert_allclose(fast.predict(ds.obs[:50], ds.act[:50]), reference, atol=1e-5)
    np.testing.assert_allclose(fast.predict(ds.obs[3], ds.act[3]), reference[3], atol=1e-5)
    assert np.abs(fast.predict(ds.obs[:50] * 0 + np.median(ds.obs, 0), ds.act[:50]) - reference).max() > 1e-3
