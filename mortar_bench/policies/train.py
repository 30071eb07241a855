"""Train PPO (stable-baselines3) or TRPO (sb3-contrib) on a task x backend, with
checkpoints that ``--resume`` picks up and a final seeded evaluation."""
from __future__ import annotations

import json
import time
from functools import partial
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from mortar_bench.io import sha256, write_atomic
from mortar_bench.policies.hyperparams import check_algo, hyperparameters

CHECKPOINT_EVERY = 50_000  # environment steps
SUCCESS_WINDOW = 100  # training episodes behind the early-stop success rate
STOP_EVAL_EPISODES = 50  # deterministic episodes that confirm an early stop
STOP_EVAL_SEED = 10_000  # their first seed, apart from the zoo's evaluation seeds 0..99
#: an early stop needs the one-sided 95 % Clopper–Pearson lower bound of those episodes' success
#: to reach the zoo's target, ``confirm_success`` (0.9; not ``stop_at_success``, 0.95, which no
#: 50 episodes can confirm: 50 of 50 give a bound of 0.94). A policy of true success 0.89
#: passes that first draw with probability 0.02 (49 of 50 needed), against 0.62 under the
#: earliest rule (18 of 20 episodes). A draw that passes is checked by a second draw of as many
#: episodes (the seeds after them), and the bound is taken over both (96 of 100 needed): robosuite
#: ball_balance TRPO stopped on 49 of 50 alone and then scored 0.82 on the zoo's seeds (175 of 200
#: on other seeds). Per checkpoint, a policy of true success 0.89 now stops with probability 0.004
#: and 0.88 with 0.002; one of 0.97 still stops with probability 0.53
STOP_CONFIDENCE = 0.95
STOP_RULE = (f"{STOP_EVAL_EPISODES} deterministic episodes from seed {STOP_EVAL_SEED}, then {STOP_EVAL_EPISODES} more "
             f"if they clear the target; stop when the one-sided {STOP_CONFIDENCE:.0%} Clopper–Pearson lower bound of "
             "the standard-spec success over all of them reaches confirm_success")
#: rl-zoo's EvalCallback(best_model_save_path), for tasks whose training success swings instead of
#: settling (``keep_best`` in the hyper-parameter table): the same validation episodes at every
#: checkpoint, never the zoo's evaluation seeds, so the zoo's figure for the chosen one is unbiased
SELECTION_RULE = (f"the checkpoint with the highest standard-spec success on {STOP_EVAL_EPISODES} deterministic "
                  f"episodes from seed {STOP_EVAL_SEED}, evaluated every {{every:,}} steps and at the end; "
                  "the latest among ties")


def stop_confirmed(successes: int, episodes: int, target: float) -> bool:
    """STOP_RULE: the one-sided lower confidence bound of the success rate reaches ``target``."""
    from scipy.stats import binomtest

    ci = binomtest(int(successes), int(episodes)).proportion_ci(2 * STOP_CONFIDENCE - 1, method="exact")
    return ci.low >= target


def algorithm_class(algo: str):
    check_algo(algo)
    if algo == "ppo":
        from stable_baselines3 import PPO

        return PPO
    from sb3_contrib import TRPO

    return TRPO


def _make_env(task: str, backend: str):
    from stable_baselines3.common.monitor import Monitor

    from mortar_bench.env import MortarEnv

    return Monitor(MortarEnv(task, backend=backend), info_keywords=("is_success",))


def save_normalizer(venv, path: Path) -> None:
    """VecNormalize statistics as plain arrays (VecNormalize.save would pickle them)."""
    import io

    from mortar_bench.io import write_atomic_bytes

    buffer = io.BytesIO()
    np.savez(buffer, obs_mean=venv.obs_rms.mean, obs_var=venv.obs_rms.var, obs_count=venv.obs_rms.count,
             ret_mean=venv.ret_rms.mean, ret_var=venv.ret_rms.var, ret_count=venv.ret_rms.count,
             clip_obs=venv.clip_obs, epsilon=venv.epsilon)
    write_atomic_bytes(path, buffer.getvalue())


def load_normalizer(venv, path: Path) -> None:
    with np.load(path, allow_pickle=False) as f:
        venv.obs_rms.mean, venv.obs_rms.var, venv.obs_rms.count = f["obs_mean"], f["obs_var"], float(f["obs_count"])
        venv.ret_rms.mean, venv.ret_rms.var, venv.ret_rms.count = f["ret_mean"], f["ret_var"], float(f["ret_count"])


class Run:
    """A training run's folder: checkpoints with checksums, normaliser, progress."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        folder.mkdir(parents=True, exist_ok=True)

    @property
    def state_file(self) -> Path:
        return self.folder / "state.json"

    def state(self) -> dict[str, Any] | None:
        return json.loads(self.state_file.read_text()) if self.state_file.exists() else None

    def _write_policy(self, model, venv, name: str) -> dict[str, Any]:
        """The model and its normaliser under ``name``, with the checksums a later load verifies."""
        zip_path = self.folder / f"{name}.zip"
        tmp = self.folder / f".{name}.tmp.zip"
        model.save(tmp)
        tmp.replace(zip_path)
        save_normalizer(venv, self.folder / f"{name}_normalizer.npz")
        return {"timesteps": int(model.num_timesteps), "zip": zip_path.name, "sha256": sha256(zip_path),
                "normalizer": f"{name}_normalizer.npz",
                "normalizer_sha256": sha256(self.folder / f"{name}_normalizer.npz")}

    def save(self, model, venv, elapsed: float, name: str = "checkpoint", stopped_early: bool = False,
             resumed_at: Sequence[int] = ()) -> Path:
        state = {**self._write_policy(model, venv, name), "wall_seconds": elapsed, "stopped_early": stopped_early,
                 "resumed_at": list(resumed_at)}
        write_atomic(self.state_file, json.dumps(state, indent=1))
        return self.folder / state["zip"]

    @property
    def best_file(self) -> Path:
        return self.folder / "best.json"

    def best(self) -> dict[str, Any] | None:
        """The checkpoint with the highest validation success so far (``keep_best`` runs)."""
        return json.loads(self.best_file.read_text()) if self.best_file.exists() else None

    def save_best(self, model, venv, validation_success: float) -> None:
        record = {**self._write_policy(model, venv, "best"), "validation_success": validation_success}
        write_atomic(self.best_file, json.dumps(record, indent=1))

    def verified_best(self) -> tuple[Path, Path, dict[str, Any]]:
        best = self.best()
        return *self._verified(best, "best checkpoint"), best

    def _verified(self, record: dict[str, Any], what: str) -> tuple[Path, Path]:
        """A record's policy and normaliser, refused if their bytes are not the ones this run wrote."""
        zip_path, norm = self.folder / record["zip"], self.folder / record["normalizer"]
        if sha256(zip_path) != record["sha256"] or sha256(norm) != record["normalizer_sha256"]:
            raise RuntimeError(f"{what} in {self.folder} does not match its recorded sha256; delete the folder to restart")
        return zip_path, norm

    def log_progress(self, record: dict[str, Any]) -> None:
        """One line per checkpoint: the learning curve that explains a manifest row."""
        with (self.folder / "progress.jsonl").open("a") as f:
            f.write(json.dumps(record) + "\n")

    def verified_checkpoint(self) -> tuple[Path, Path, dict[str, Any]]:
        """The last checkpoint, refused if its bytes are not the ones this run wrote."""
        state = self.state()
        return *self._verified(state, "checkpoint"), state


def train(backend: str, task: str, algo: str, steps: int | None = None, seed: int = 0, n_envs: int | None = None,
          resume: bool = False, run_dir: str | Path | None = None, progress: bool = False) -> dict[str, Any]:
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize
    from tqdm import tqdm

    import torch

    # The networks are small: one thread is faster, and leaves the cores to the env workers.
    torch.set_num_threads(1)
    hp = hyperparameters(algo, task)
    total = int(steps or hp["total_timesteps"])
    n_envs = int(n_envs or hp["n_envs"])
    run = Run(Path(run_dir or f".cache/training/{backend}_{task}_{algo}_s{seed}"))
    factories = [partial(_make_env, task, backend) for _ in range(n_envs)]
    venv = SubprocVecEnv(factories) if n_envs > 1 else DummyVecEnv(factories)
    venv.seed(seed)
    venv = VecNormalize(venv, norm_obs=hp["normalize_observations"], norm_reward=hp["normalize_rewards"],
                        gamma=hp["model"]["gamma"])
    cls = algorithm_class(algo)
    previous = run.state() if resume else None
    elapsed_before = 0.0
    resumed_at: list[int] = []
    if previous:
        zip_path, norm, previous = run.verified_checkpoint()
        model = cls.load(zip_path, env=venv, device="cpu")
        load_normalizer(venv, norm)
        elapsed_before = previous["wall_seconds"]
        # A resumed run re-seeds its environments, so it is not the run an uninterrupted
        # training would have been: the manifest says where that happened.
        resumed_at = list(previous.get("resumed_at", []))
        if not previous.get("stopped_early") and model.num_timesteps < total:
            resumed_at.append(int(model.num_timesteps))
    else:
        model = cls("MlpPolicy", venv, seed=seed, device="cpu", verbose=0, **hp["model"])
    # SB3's default logger makes an empty folder in the system's temp dir on every learn();
    # the run's own progress.jsonl is the record, so its logger writes nowhere.
    model.set_logger(Logger(folder=None, output_formats=[]))
    start = time.perf_counter()
    stop_at, confirm_at = hp.get("stop_at_success"), hp["confirm_success"]
    keep_best = bool(hp["keep_best"])
    if not previous:  # a fresh run inherits neither another run's learning curve nor its best
        (run.folder / "progress.jsonl").unlink(missing_ok=True)
        run.best_file.unlink(missing_ok=True)
    best_so_far = {"success": (run.best() or {}).get("validation_success", -1.0)}

    def consider_best(success: float) -> None:
        if success >= best_so_far["success"]:
            run.save_best(model, venv, success)
            best_so_far["success"] = success

    def training_success() -> float | None:
        """Success (the env's default, standard spec) of the last training episodes, stochastic actions."""
        episodes = list(model.ep_info_buffer)[-SUCCESS_WINDOW:]
        if len(episodes) < SUCCESS_WINDOW:
            return None
        return float(np.mean([e["is_success"] for e in episodes]))

    eval_env = None

    def deterministic_success(first_seed: int = STOP_EVAL_SEED) -> float:
        """Success of the deterministic policy, which is what the zoo ships: a stochastic
        policy's training success can be above it (ball_catch: 0.95 against 0.85)."""
        nonlocal eval_env
        from mortar_bench.env import MortarEnv
        from mortar_bench.rollout import run_episodes, summarise

        eval_env = eval_env or MortarEnv(task, backend=backend)

        def act(obs: np.ndarray) -> np.ndarray:
            return model.predict(venv.normalize_obs(obs.astype(np.float32)), deterministic=True)[0]

        episodes = run_episodes(eval_env, act, STOP_EVAL_EPISODES, seed=first_seed)
        return summarise(episodes)["standard"]["success_rate"]


    class Progress(BaseCallback):
        def _on_training_start(self) -> None:
            self.bar = tqdm(total=total, initial=self.model.num_timesteps, desc=f"{algo} {task}@{backend}",
                            unit="step", disable=not progress)
            self.next_checkpoint = (self.model.num_timesteps // CHECKPOINT_EVERY + 1) * CHECKPOINT_EVERY

        def _on_step(self) -> bool:
            self.bar.update(self.training_env.num_envs)
            if self.model.num_timesteps < self.next_checkpoint:
                return True
            elapsed = elapsed_before + time.perf_counter() - start
            run.save(self.model, venv, elapsed, resumed_at=resumed_at)
            self.next_checkpoint += CHECKPOINT_EVERY
            success = training_success()
            # rl-zoo's StopTrainingOnRewardThreshold, on success instead of return and confirmed
            # with deterministic actions: easy tasks need far fewer steps than the budget, and
            # the wall time goes to the hard ones.
            candidate = stop_at is not None and success is not None and success >= stop_at
            confirmed = deterministic_success() if candidate or keep_best else None
            if keep_best:
                consider_best(confirmed)
            second = None
            if candidate and stop_confirmed(round(confirmed * STOP_EVAL_EPISODES), STOP_EVAL_EPISODES, confirm_at):
                second = deterministic_success(STOP_EVAL_SEED + STOP_EVAL_EPISODES)
            returns = [e["r"] for e in self.model.ep_info_buffer]
            run.log_progress({"timesteps": int(self.model.num_timesteps), "wall_seconds": round(elapsed, 1),
                              "train_success": success, "deterministic_success": confirmed,
                              "second_draw_success": second,
                              "episode_return": float(np.mean(returns)) if returns else None})
            return not (second is not None and stop_confirmed(round((confirmed + second) * STOP_EVAL_EPISODES),
                                                              2 * STOP_EVAL_EPISODES, confirm_at))

        def _on_training_end(self) -> None:
            self.bar.close()

    remaining = 0 if previous and previous.get("stopped_early") else total - model.num_timesteps
    if remaining > 0:
        model.learn(total_timesteps=remaining, callback=Progress(), reset_num_timesteps=previous is None)
    if keep_best:
        # A checkpoint inside the last rollout saw the weights before its update: validate the last ones.
        consider_best(deterministic_success())
    if eval_env is not None:
        eval_env.close()
    wall = elapsed_before + time.perf_counter() - start
    stopped_early = model.num_timesteps < total
    policy = run.save(model, venv, wall, name="final", stopped_early=stopped_early, resumed_at=resumed_at)
    venv.close()
    result = {"run_dir": str(run.folder), "policy": str(policy), "timesteps": int(model.num_timesteps),
              "wall_seconds": wall, "stopped_early": stopped_early, "resumed_at": resumed_at, "hyperparameters": hp,
              "seed": seed, "n_envs": n_envs, "stop_rule": STOP_RULE if stop_at is not None else None}
    if keep_best:
        best_zip, _, best = run.verified_best()
        result.update(policy=str(best_zip), timesteps=best["timesteps"], checkpoint_selection={
            "rule": SELECTION_RULE.format(every=CHECKPOINT_EVERY), "validation_success": best["validation_success"],
            "trained_timesteps": int(model.num_timesteps)})
    return result
