"""Training, the zoo's manifest and the checksum door, on a tiny run."""
import json

import numpy as np
import pytest
import torch

from mortar_bench.policies import zoo
from mortar_bench.policies.train import algorithm_class, train
from mortar_bench.tasks import TASKS
from mortar_bench.policies.zoo import PolicyFileError, add_to_zoo, load_trusted_policy, load_zoo_policy


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    return train("mujoco", "point_reach", "ppo", steps=1024, n_envs=1, run_dir=tmp_path_factory.mktemp("run"))


def test_training_leaves_no_sb3_log_folders_in_the_temp_dir(tmp_path, monkeypatch):
    import tempfile

    temp = tmp_path / "temp"
    temp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(temp))
    monkeypatch.delenv("SB3_LOGDIR", raising=False)
    train("mujoco", "point_reach", "ppo", steps=256, n_envs=1, run_dir=tmp_path / "run")
    assert list(temp.glob("SB3-*")) == []  # (torch may keep its own caches there)


@pytest.fixture
def temp_zoo(tmp_path, monkeypatch):
    monkeypatch.setattr(zoo, "ZOO", tmp_path / "zoo")
    monkeypatch.setattr(zoo, "MANIFEST", tmp_path / "zoo" / "manifest.json")
    return tmp_path / "zoo"


def test_resume_continues_from_the_checkpoint_and_records_where(tiny_run, tmp_path):
    assert tiny_run["resumed_at"] == []
    more = train("mujoco", "point_reach", "ppo", steps=2048, n_envs=1, run_dir=tiny_run["run_dir"], resume=True)
    assert more["timesteps"] >= 2048 and more["wall_seconds"] > tiny_run["wall_seconds"]
    assert more["resumed_at"] == [tiny_run["timesteps"]]  # the manifest row will say so


def test_training_stops_once_successful_and_resume_keeps_it_stopped(tmp_path, monkeypatch):
    from mortar_bench.policies import train as train_module

    hp = train_module.hyperparameters("ppo", "point_reach")
    monkeypatch.setattr(train_module, "hyperparameters",
                        lambda algo, task: {**hp, "stop_at_success": 0.0, "confirm_success": 0.0})
    monkeypatch.setattr(train_module, "CHECKPOINT_EVERY", 512)
    monkeypatch.setattr(train_module, "SUCCESS_WINDOW", 1)
    monkeypatch.setattr(train_module, "STOP_EVAL_EPISODES", 2)
    hp["model"] = {**hp["model"], "n_steps": 512, "batch_size": 64, "n_epochs": 1}
    run = train("mujoco", "point_reach", "ppo", steps=8192, n_envs=1, run_dir=tmp_path / "run")
    assert 512 <= run["timesteps"] < 8192
    curve = [json.loads(line) for line in (tmp_path / "run" / "progress.jsonl").read_text().splitlines()]
    assert curve[-1]["train_success"] is not None and curve[-1]["timesteps"] == run["timesteps"]
    assert curve[-1]["deterministic_success"] is not None  # the stop was confirmed without noise
    assert run["stop_rule"] == train_module.STOP_RULE

    again = train("mujoco", "point_reach", "ppo", steps=8192, n_envs=1, run_dir=tmp_path / "run", resume=True)
    assert again["timesteps"] == run["timesteps"] and again["resumed_at"] == []  # nothing was trained


@pytest.mark.parametrize("second, stops", [(1.0, True), (0.8, False)])
def test_a_passing_draw_is_checked_by_a_second_one(tmp_path, monkeypatch, second, stops):
    """50 of 50 on the first draw and 50 of 50 on the second stop the run; 40 of 50 on the second
    (90 of 100 in all, lower bound 0.84) do not, and it trains to its budget."""
    from mortar_bench import rollout
    from mortar_bench.policies import train as train_module

    hp = train_module.hyperparameters("ppo", "point_reach")
    hp = {**hp, "stop_at_success": 0.0, "model": {**hp["model"], "n_steps": 512, "batch_size": 64, "n_epochs": 1}}
    monkeypatch.setattr(train_module, "hyperparameters", lambda algo, task: hp)
    monkeypatch.setattr(train_module, "CHECKPOINT_EVERY", 512)
    monkeypatch.setattr(train_module, "SUCCESS_WINDOW", 1)
    seeds = []
    monkeypatch.setattr(rollout, "run_episodes", lambda env, act, n, seed: seeds.append(seed) or [seed])
    monkeypatch.setattr(rollout, "summarise", lambda episodes: {"standard": {
        "success_rate": 1.0 if episodes[0] == train_module.STOP_EVAL_SEED else second}})
    run = train("mujoco", "point_reach", "ppo", steps=1536, n_envs=1, run_dir=tmp_path / "run")
    assert seeds[:2] == [train_module.STOP_EVAL_SEED, train_module.STOP_EVAL_SEED + train_module.STOP_EVAL_EPISODES]
    assert run["stopped_early"] == stops and (run["timesteps"] == 512) == stops
    curve = [json.loads(line) for line in (tmp_path / "run" / "progress.jsonl").read_text().splitlines()]
    assert curve[0]["second_draw_success"] == second


def test_an_early_stop_needs_the_lower_confidence_bound_to_clear_the_target():
    """50 episodes at 49/50 clear a 0.9 target (lower bound 0.91); 48/50 do not (0.88), though
    their rate 0.96 would have under the old rule; a target of 0 is always cleared."""
    from mortar_bench.policies.train import STOP_EVAL_EPISODES, stop_confirmed

    assert STOP_EVAL_EPISODES == 50
    assert stop_confirmed(49, 50, 0.9) and not stop_confirmed(48, 50, 0.9)
    assert stop_confirmed(0, 2, 0.0) and not stop_confirmed(2, 2, 0.9)


@pytest.mark.parametrize("algo", ["ppo", "trpo"])
def test_the_shipped_stop_rule_can_stop(algo):
    """A flawless confirmation stops every task's run early: confirming stop_at_success (0.95)
    itself could not (50 of 50 give a lower bound of 0.94), so no run ever stopped."""
    from mortar_bench.policies.hyperparams import hyperparameters
    from mortar_bench.policies.train import STOP_EVAL_EPISODES, stop_confirmed
    from mortar_bench.tasks import TASKS

    for task in TASKS:
        hp = hyperparameters(algo, task)
        assert stop_confirmed(STOP_EVAL_EPISODES, STOP_EVAL_EPISODES, hp["confirm_success"])
        assert not stop_confirmed(STOP_EVAL_EPISODES - 3, STOP_EVAL_EPISODES, hp["confirm_success"])


def test_numpy_actor_matches_sb3_deterministic_actions(tiny_run):
    actor = load_trusted_policy(tiny_run["policy"], "ppo")
    model = algorithm_class("ppo").load(tiny_run["policy"], device="cpu")
    rng = np.random.default_rng(0)
    for _ in range(20):
        obs = rng.normal(0, 1, TASKS["point_reach"].obs_dim).astype(np.float32)
        normalised = np.clip((obs - actor.obs_mean) * actor.obs_scale, -actor.clip_obs, actor.clip_obs)
        expected, _ = model.predict(normalised.astype(np.float32), deterministic=True)
        np.testing.assert_allclose(actor(obs), np.clip(expected, -1, 1), atol=1e-5)


def test_zoo_round_trip_and_tampering_is_refused(tiny_run, temp_zoo):
    row = add_to_zoo(tiny_run, "mujoco", "point_reach", "ppo", {"success_standard": 0.5, "success_strict": 0.1})
    assert json.loads((temp_zoo / "manifest.json").read_text()) == [row]
    assert row["hyperparameters"].endswith("ppo.toml") and len(row["sha256"]) == 64
    actor = load_zoo_policy("mujoco", "point_reach", "ppo")
    assert actor(np.zeros(TASKS["point_reach"].obs_dim)).shape == (3,)
    path = temp_zoo / row["file"]
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(PolicyFileError, match="does not match the manifest's sha256"):
        load_zoo_policy("mujoco", "point_reach", "ppo")
    path.unlink()
    with pytest.raises(PolicyFileError, match="is missing.*mortar-bench train --backend mujoco --task point_reach --algo ppo"):
        load_zoo_policy("mujoco", "point_reach", "ppo")


def test_absent_policy_names_the_training_command(temp_zoo):
    with pytest.raises(PolicyFileError, match="no trpo policy for ball_catch on pybullet"):
        load_zoo_policy("pybullet", "ball_catch", "trpo")


def test_reevaluation_rewrites_the_evaluation_and_note_only(tiny_run, temp_zoo, monkeypatch):
    """After a backend change: the row's episodes and note are new, its file and training
    record are the same, and the other rows are untouched."""
    first = add_to_zoo(tiny_run, "mujoco", "point_reach", "ppo", {"success_standard": 0.5, "eval_robustness": {}})
    other = add_to_zoo(tiny_run, "mujoco", "point_reach", "trpo", {"success_standard": 0.7})
    monkeypatch.setattr(zoo, "evaluate_for_zoo", lambda backend, task, policy, progress=False:
                        {"success_standard": 0.9, "eval_robustness": {"standard": [0.1]}})
    row = zoo.reevaluate_zoo_row("mujoco", "point_reach", "ppo", "re-evaluated after a change")
    rows = {r["algo"]: r for r in zoo.manifest()}
    assert rows["ppo"] == row and rows["trpo"] == other
    assert row["success_standard"] == 0.9 and row["eval_robustness"] == {"standard": [0.1]}
    assert row["note"] == "re-evaluated after a change"
    assert {k: row[k] for k in ("sha256", "timesteps", "file")} == {k: first[k] for k in ("sha256", "timesteps", "file")}


def _keep_best_training(tmp_path, monkeypatch, successes, steps, resume=False):
    """A tiny keep_best run whose validation successes are scripted, one per evaluation."""
    from mortar_bench import rollout
    from mortar_bench.policies import train as train_module

    hp = train_module.hyperparameters("ppo", "point_reach")
    hp = {**hp, "keep_best": True, "stop_at_success": None,
          "model": {**hp["model"], "n_steps": 512, "batch_size": 64, "n_epochs": 1}}
    monkeypatch.setattr(train_module, "hyperparameters", lambda algo, task: hp)
    monkeypatch.setattr(train_module, "CHECKPOINT_EVERY", 512)
    script = iter(successes)
    monkeypatch.setattr(rollout, "run_episodes", lambda *args, **kwargs: [])
    monkeypatch.setattr(rollout, "summarise", lambda episodes: {"standard": {"success_rate": next(script)}})
    return train("mujoco", "point_reach", "ppo", steps=steps, n_envs=1, run_dir=tmp_path / "run", resume=resume)


def test_keep_best_ships_the_best_validated_checkpoint(tmp_path, monkeypatch, temp_zoo):
    """Checkpoints at 512, 1024, 1536 and 2048 steps and the last weights score 0.5, 1.0, 0.2,
    1.0 and 0.1: the later of the two tied at 1.0 (2048) is shipped, not the last weights."""
    run = _keep_best_training(tmp_path, monkeypatch, [0.5, 1.0, 0.2, 1.0, 0.1], steps=2048)
    assert run["timesteps"] == 2048 and run["policy"].endswith("best.zip")
    assert run["checkpoint_selection"]["validation_success"] == 1.0
    assert run["checkpoint_selection"]["trained_timesteps"] == 2048
    best, final = (algorithm_class("ppo").load(tmp_path / "run" / name, device="cpu") for name in ("best.zip", "final.zip"))
    assert not all(torch.equal(a, b) for a, b in zip(best.policy.state_dict().values(), final.policy.state_dict().values()))
    row = add_to_zoo(run, "mujoco", "point_reach", "ppo", {"success_standard": 1.0, "success_strict": None}, "n")
    assert row["checkpoint_selection"] == run["checkpoint_selection"]
    assert "(best validated checkpoint of 2,048)" in zoo.zoo_table([row], markdown=True)


def test_keep_best_remembers_the_best_across_a_resume(tmp_path, monkeypatch):
    """The first run's best (1.0 at 512 steps) outranks everything the resumed run validates."""
    first = _keep_best_training(tmp_path, monkeypatch, [1.0, 0.5], steps=512)
    assert first["timesteps"] == 512
    again = _keep_best_training(tmp_path, monkeypatch, [0.5, 0.9, 0.9], steps=1536, resume=True)
    assert again["timesteps"] == 512 and again["checkpoint_selection"]["trained_timesteps"] == 1536


def test_a_tampered_best_checkpoint_is_refused(tmp_path, monkeypatch):
    from mortar_bench.policies.train import Run

    _keep_best_training(tmp_path, monkeypatch, [1.0, 0.5], steps=512)
    run = Run(tmp_path / "run")
    assert run.verified_best()[0].name == "best.zip"
    with open(tmp_path / "run" / "best.zip", "ab") as f:
        f.write(b"\0")
    with pytest.raises(RuntimeError, match="best checkpoint .* does not match its recorded sha256"):
        run.verified_best()
