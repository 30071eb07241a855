"""collect -> fit -> repair-eval from the command line, as a user runs them (small sizes)."""
import json
import subprocess
import sys

import pytest

import numpy as np

from mortar_bench.env import MortarEnv
from mortar_bench.mortar import Dataset, TrainedPredictor
from mortar_bench.mortar.collect import find_noise, noisy_episode
from mortar_bench.mortar.evaluate import EVAL_SEED_OFFSET
from mortar_bench.mortar.predictor import rq1_metrics, split_trajectories
from mortar_bench.policies import ScriptedController

# one worker builds this module's shared pipeline once (`make test` runs pytest -n 2 --dist loadgroup)
pytestmark = pytest.mark.xdist_group("test_cli_pipeline")


def cli(*args):
    proc = subprocess.run([sys.executable, "-m", "mortar_bench.cli", *args], capture_output=True, text=True)
    return proc.returncode, proc.stdout, proc.stderr


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    path = tmp_path_factory.mktemp("data") / "peg.npz"
    code, out, err = cli("collect", "--task", "peg_in_hole", "--trajectories", "30", "--noise", "0.3",
                         "--jobs", "2", "--out", str(path), "--json")
    assert code == 0, err
    report = json.loads(out)
    assert report["trajectories"] == 30 and report["pairs"] == 30 * 300 and report["sigma"] == 0.3
    return path


def test_dataset_metadata(dataset):
    ds = Dataset.load(dataset)
    assert ds.meta["backend"] == "mujoco" and ds.meta["task"] == "peg_in_hole" and ds.meta["sigma"] == 0.3
    assert ds.meta["seeds"] == [0, 29] and ds.meta["specs"] == ["standard"]
    assert ds.meta["code_version"].startswith("0.1.0")
    assert ds.meta["summary"]["standard"]["success_rate"] == np.mean(ds.scores["standard"] > 0)
    assert 0 < ds.meta["summary"]["standard"]["success_rate"] < 1  # σ = 0.3 makes some of the 30 fail


def test_collection_is_reproducible(dataset, tmp_path):
    again = tmp_path / "again.npz"
    code, _, err = cli("collect", "--task", "peg_in_hole", "--trajectories", "30", "--noise", "0.3",
                       "--jobs", "1", "--out", str(again), "--json")
    assert code == 0, err
    a, b = Dataset.load(dataset), Dataset.load(again)
    assert (a.obs == b.obs).all() and (a.scores["standard"] == b.scores["standard"]).all()


def test_fit_then_repair_eval(dataset, tmp_path):
    code, out, err = cli("fit", "--dataset", str(dataset), "--out-dir", str(tmp_path), "--json")
    assert code == 0, err
    report = json.loads(out)["specs"]["standard"]
    trained = TrainedPredictor.load(report["predictor"])
    assert trained.meta["task"] == "peg_in_hole" and trained.meta["psi_max"] > 0
    # the printed metrics are those of the saved model on the dataset's test trajectories
    ds = Dataset.load(dataset)
    _, _, test = split_trajectories(ds.n_trajectories, seed=0)
    rows = np.isin(ds.traj, test)
    predicted = trained.fast().predict(ds.obs[rows], ds.act[rows])
    expected = rq1_metrics(ds.labels("standard")[rows], predicted)
    for key in ("accuracy", "f1", "roc_auc", "unsafe_predicted_safe"):
        assert report[key] == pytest.approx(expected[key], abs=1e-3), key

    code, out, err = cli("repair-eval", "--predictor", report["predictor"], "--episodes", "4", "--jobs", "2", "--json")
    assert code == 0, err
    result = json.loads(out)
    assert result["episodes"] == 4 and result["sigma"] == 0.3
    # "without repair" is the noisy policy alone on the evaluation seeds and noise
    env = MortarEnv("peg_in_hole")
    alone = [noisy_episode(env, ScriptedController(env.task), 0.3, EVAL_SEED_OFFSET + i,
                           np.random.default_rng([EVAL_SEED_OFFSET, EVAL_SEED_OFFSET + i])).robustness["standard"]
             for i in range(4)]
    assert result["robustness_original"] == pytest.approx(np.mean(alone), abs=1e-12)
    assert result["success_original"] == np.mean(np.array(alone) > 0)
    assert result["repair_rate"] > 0 and result["robustness_repaired"] != result["robustness_original"]

    # any repairer a predictor alone can build runs, through the registry
    code, out, err = cli("repair-eval", "--predictor", report["predictor"], "--episodes", "4",
                         "--repairer", "nm3", "--jobs", "1", "--json")
    assert code == 0, err
    optimised = json.loads(out)
    assert optimised["repairer"] == "nm3" and optimised["repair_rate"] > 0
    assert optimised["robustness_original"] == result["robustness_original"]
    assert optimised["robustness_repaired"] != result["robustness_repaired"]
    code, _, err = cli("repair-eval", "--predictor", report["predictor"], "--repairer", "safeexp")
    assert code == 2 and "'safeexp' from a predictor alone" in err and "mortar, " in err and "sham" in err


def test_repair_eval_measures_a_safety_layer_on_the_predictors_episodes(dataset, tmp_path):
    """A SafeExp layer from `fit-safeexp` runs through `repair-eval --safety-layer`: the same
    noisy episodes "without repair" as a predictor's run, and with repair exactly the episodes
    the layer's own projection makes."""
    from mortar_bench.baselines.safeexp import SafetyLayer
    from mortar_bench.mortar.collect import NoisyPolicy
    from mortar_bench.mortar.repair import RepairedPolicy
    from mortar_bench.rollout import run_episode

    code, out, err = cli("fit-safeexp", "--dataset", str(dataset), "--out-dir", str(tmp_path), "--json")
    assert code == 0, err
    layer_path = json.loads(out)["specs"]["standard"]["safety_layer"]
    code, out, err = cli("repair-eval", "--safety-layer", layer_path, "--episodes", "2", "--jobs", "1", "--json")
    assert code == 0, err
    result = json.loads(out)
    assert result["repairer"] == "safeexp" and result["safety_layer"] == layer_path and result["sigma"] == 0.3
    env = MortarEnv("peg_in_hole")
    layer, scripted = SafetyLayer.load(layer_path), ScriptedController(env.task)
    alone, repaired = [], []
    for i in range(2):
        seed = EVAL_SEED_OFFSET + i
        for kept, repairer in ((alone, None), (repaired, layer)):
            noisy = NoisyPolicy(scripted, 0.3, np.random.default_rng([EVAL_SEED_OFFSET, seed]),
                                env.action_space.low, env.action_space.high, dt=env.task.dt)
            policy = RepairedPolicy(noisy, repairer) if repairer else noisy
            kept.append(run_episode(env, policy, seed).robustness["standard"])
    assert result["robustness_original"] == pytest.approx(np.mean(alone), abs=1e-12)
    assert result["robustness_repaired"] == pytest.approx(np.mean(repaired), abs=1e-12)
    assert result["repair_rate"] > 0 and result["robustness_repaired"] != result["robustness_original"]

    code, _, err = cli("repair-eval", "--safety-layer", layer_path, "--repairer", "mortar")
    assert code == 2 and "'mortar' from a safety layer alone" in err and "choose one of: safeexp" in err
    code, _, err = cli("repair-eval", "--safety-layer", layer_path, "--predictor", layer_path)
    assert code == 2 and "not allowed with argument" in err


def test_fit_refuses_one_class_data(tmp_path):
    path = tmp_path / "clean.npz"
    code, _, err = cli("collect", "--task", "ball_catch", "--trajectories", "4", "--noise", "0", "--out", str(path))
    assert code == 0, err
    code, _, err = cli("fit", "--dataset", str(path), "--out-dir", str(tmp_path))
    assert code == 1 and "raise the noise" in err


def test_fit_can_fit_the_sign_on_rank_scaled_observations_beside_the_papers_m(dataset, tmp_path):
    code, out, err = cli("fit", "--dataset", str(dataset), "--out-dir", str(tmp_path), "--target", "sign",
                         "--obs-scaling", "rank", "--json")
    assert code == 0, err
    report = json.loads(out)["specs"]["standard"]
    assert report["predictor"].endswith("_standard_sign-rank.pt") and report["psi_max"] == 1.0
    trained = TrainedPredictor.load(report["predictor"])
    assert (trained.meta["target"], trained.meta["obs_scaling"]) == ("sign", "rank")
    code, out, err = cli("repair-eval", "--predictor", report["predictor"], "--episodes", "2", "--jobs", "1", "--json")
    assert code == 0, err
    assert json.loads(out)["episodes"] == 2
    code, _, err = cli("fit", "--dataset", str(dataset), "--target", "robustness")
    assert code == 2 and "invalid choice: 'robustness' (choose from 'psi', 'sign')" in err


def test_bad_inputs_exit_2():
    assert cli("fit", "--dataset", "/nonexistent.npz")[0] == 2
    code, _, err = cli("collect", "--task", "peg_in_hole", "--policy", "ppo")
    assert code == 2 and "unknown policy 'ppo'" in err


def test_noise_search_lands_in_the_band():
    sigma, curve = find_noise("mujoco", "peg_in_hole", "scripted", pilot=12, jobs=2)
    assert 0.4 <= curve[-1]["success_rate"] <= 0.8 and curve[-1]["sigma"] == sigma
    assert curve[0] == {"sigma": 0.0, "success_rate": 1.0}
