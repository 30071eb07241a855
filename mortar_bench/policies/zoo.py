"""Trained controllers shipped with the package, and the only door through which a policy
file is loaded.

An SB3 zip holds pickled objects, so loading one can run code. A zoo file loads only if its
sha256 matches the manifest; any other file needs ``trust=True`` (``--trust-policy PATH``).
Once loaded, the actor network is copied into numpy: inference is a few matrix products
and no SB3 machinery runs in the control loop."""
from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from mortar_bench.io import InputFileError, check_file, read_json, read_npz, sha256, write_atomic
from mortar_bench.policies.hyperparams import ALGOS, check_algo
from mortar_bench.policies.train import algorithm_class

ZOO = Path(__file__).parent / "zoo"
MANIFEST = ZOO / "manifest.json"
EVAL_EPISODES = 100  # seeds 0..99, deterministic actions


class PolicyFileError(RuntimeError):
    """A policy file that is missing, altered, or not trusted."""


MANIFEST_KEYS = ("algo", "backend", "task", "file", "sha256", "normalizer", "normalizer_sha256")
NORMALIZER_KEYS = ("obs_mean", "obs_var", "clip_obs", "epsilon")


def manifest() -> list[dict[str, Any]]:
    """The zoo's rows; an absent manifest is an empty zoo, a damaged one an error."""
    if not MANIFEST.exists():
        return []
    return read_json(MANIFEST, "the zoo manifest, a JSON list of rows written by `mortar-bench train --add-to-zoo`",
                     "Restore it from the repository (git checkout) or rebuild its rows with "
                     "`mortar-bench train ... --add-to-zoo`", kind=list, keys=MANIFEST_KEYS)


def zoo_name(backend: str, task: str, algo: str) -> str:
    return f"{backend}_{task}_{algo}"


class NumpyActor:
    """Deterministic action of an SB3 MlpPolicy: normalise, tanh MLP, mean action, clip."""

    def __init__(self, layers: list[tuple[np.ndarray, np.ndarray]], obs_mean: np.ndarray, obs_var: np.ndarray,
                 clip_obs: float, epsilon: float) -> None:
        self.layers = layers
        self.obs_mean, self.obs_scale = obs_mean, 1.0 / np.sqrt(obs_var + epsilon)
        self.clip_obs = clip_obs

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        x = np.clip((np.asarray(obs, np.float64) - self.obs_mean) * self.obs_scale, -self.clip_obs, self.clip_obs)
        *hidden, (w, b) = self.layers
        for hw, hb in hidden:
            x = np.tanh(hw @ x + hb)
        return np.clip(w @ x + b, -1.0, 1.0).astype(np.float32)


_POLICY_EXPECTED = "a stable-baselines3 policy zip written by `mortar-bench train`"
_NORMALIZER_EXPECTED = "the observation normaliser that `mortar-bench train` writes beside its policy zip"


def _actor_from_files(zip_path: Path, normalizer: Path, algo: str, remedy: str) -> NumpyActor:
    f = read_npz(normalizer, _NORMALIZER_EXPECTED, remedy, keys=NORMALIZER_KEYS)
    check_file(zip_path, _POLICY_EXPECTED, remedy)
    try:
        # custom_objects keeps SB3 from unpickling the schedules; the checksum guards the rest
        model = algorithm_class(algo).load(zip_path, device="cpu", custom_objects={
            "learning_rate": 0.0, "lr_schedule": lambda _: 0.0, "clip_range": lambda _: 0.0})
        policy = model.policy
        linears = [m for m in policy.mlp_extractor.policy_net if hasattr(m, "weight")] + [policy.action_net]
    except Exception as err:  # SB3 raises whatever its zip, pickle and torch readers raise
        raise InputFileError(zip_path, f"not a loadable {algo.upper()} policy ({type(err).__name__}: "
                             f"{str(err).splitlines()[0] if str(err) else ''})", _POLICY_EXPECTED, remedy) from None
    layers = [(m.weight.detach().double().numpy(), m.bias.detach().double().numpy()) for m in linears]
    if f["obs_mean"].shape != (layers[0][0].shape[1],):
        raise InputFileError(normalizer, f"normalises {f['obs_mean'].shape} observations but the policy reads "
                             f"({layers[0][0].shape[1]},)", _NORMALIZER_EXPECTED, remedy)
    return NumpyActor(layers, f["obs_mean"], f["obs_var"], float(f["clip_obs"]), float(f["epsilon"]))


def _retrain(backend: str, task: str, algo: str) -> str:
    return f"mortar-bench train --backend {backend} --task {task} --algo {algo} --add-to-zoo"


def zoo_row(backend: str, task: str, algo: str) -> dict[str, Any]:
    """The manifest row of a zoo policy."""
    check_algo(algo)
    name = zoo_name(backend, task, algo)
    row = next((r for r in manifest() if zoo_name(r["backend"], r["task"], r["algo"]) == name), None)
    if row is None:
        raise PolicyFileError(f"the zoo has no {algo} policy for {task} on {backend}; train one with: "
                              f"{_retrain(backend, task, algo)}")
    return row


def policy_id(backend: str, task: str, policy: str) -> str:
    """What identifies a policy kind in a dataset's metadata: a zoo policy's file checksum
    (so that results made with it go stale when it is re-trained), else the kind's name."""
    if not policy.startswith("zoo:"):
        return policy
    return "sha256:" + zoo_row(backend, task, policy.split(":", 1)[1])["sha256"]


def load_zoo_policy(backend: str, task: str, algo: str) -> NumpyActor:
    """The zoo's policy for this backend, task and algorithm, after checking its files."""
    row = zoo_row(backend, task, algo)
    retrain = _retrain(backend, task, algo)
    for file, digest in ((row["file"], row["sha256"]), (row["normalizer"], row["normalizer_sha256"])):
        path = ZOO / file
        if not path.exists():
            raise PolicyFileError(f"zoo file {path} is missing; restore it from git or re-train with: {retrain}")
        if sha256(path) != digest:
            raise PolicyFileError(f"zoo file {path} does not match the manifest's sha256 (altered or corrupted); "
                                  f"refusing to load it. Restore it from git or re-train with: {retrain}")
    return _actor_from_files(ZOO / row["file"], ZOO / row["normalizer"], algo, f"Restore it from git or re-train with: {retrain}")


def load_trusted_policy(zip_path: str | Path, algo: str) -> NumpyActor:
    """A policy file from outside the zoo, which the user has explicitly chosen to trust;
    its normaliser is the ``*_normalizer.npz`` beside it."""
    check_algo(algo)
    zip_path = Path(zip_path)
    normalizer = zip_path.with_name(zip_path.stem + "_normalizer.npz")
    return _actor_from_files(zip_path, normalizer, algo, "Make one with: mortar-bench train --task TASK --algo ALGO")


def evaluate_for_zoo(backend: str, task: str, policy, progress: bool = False) -> dict[str, Any]:
    """The manifest's evaluation columns: seeded episodes under every spec of the task, with
    each episode's robustness so that a test can replay them exactly."""
    from mortar_bench.env import MortarEnv
    from mortar_bench.rollout import run_episodes, summarise

    env = MortarEnv(task, backend=backend)
    try:
        episodes = run_episodes(env, policy, EVAL_EPISODES, seed=0, progress=progress)
    finally:
        env.close()
    summary = summarise(episodes)
    return {"eval_episodes": EVAL_EPISODES, "eval_seeds": [0, EVAL_EPISODES - 1],
            "success_standard": summary["standard"]["success_rate"],
            "success_strict": summary["strict"]["success_rate"] if "strict" in summary else None,
            "eval_robustness": {spec: [e.robustness[spec] for e in episodes] for spec in summary}}


def replay_zoo_row(row: dict[str, Any], episodes: int = EVAL_EPISODES, progress: bool = False) -> dict[str, Any]:
    """Rerun the first ``episodes`` evaluation episodes of a manifest row and compare them, spec
    by spec, with the recorded robustness under the backend's measured cross-machine tolerance:
    how a user checks that the shipped policies behave on their machine as where they were made."""
    from mortar_bench.env import MortarEnv
    from mortar_bench.policies.replay import compare_replay, tolerance_for
    from mortar_bench.rollout import run_episodes

    if not 1 <= episodes <= row["eval_episodes"]:
        raise ValueError(f"episodes must be between 1 and the row's {row['eval_episodes']}, got {episodes}")
    env = MortarEnv(row["task"], backend=row["backend"])
    try:
        replayed = run_episodes(env, load_zoo_policy(row["backend"], row["task"], row["algo"]), episodes,
                                seed=row["eval_seeds"][0], progress=progress)
    finally:
        env.close()
    return {spec: compare_replay(recorded[:episodes], [e.robustness[spec] for e in replayed],
                                 tolerance_for(row["backend"]))
            for spec, recorded in row["eval_robustness"].items()}


def add_to_zoo(run: dict[str, Any], backend: str, task: str, algo: str, evaluation: dict[str, Any],
               note: str = "") -> dict[str, Any]:
    """Copy a finished run's policy into the zoo and write its manifest row (replacing any
    row for the same backend, task and algorithm)."""
    name = zoo_name(backend, task, algo)
    ZOO.mkdir(exist_ok=True)
    src = Path(run["policy"])
    shutil.copyfile(src, ZOO / f"{name}.zip")
    shutil.copyfile(src.with_name(src.stem + "_normalizer.npz"), ZOO / f"{name}_normalizer.npz")
    hp = run["hyperparameters"]
    row = {
        "algo": algo, "backend": backend, "task": task, "timesteps": run["timesteps"],
        "wall_seconds": round(run["wall_seconds"], 1), "stopped_early": run["stopped_early"],
        "stop_rule": run.get("stop_rule"), "resumed_at": run.get("resumed_at", []),
        "seed": run["seed"], "n_envs": run["n_envs"],
        "hyperparameters": hp["file"], "hyperparameters_version": hp["version"],
        "file": f"{name}.zip", "sha256": sha256(ZOO / f"{name}.zip"),
        "normalizer": f"{name}_normalizer.npz", "normalizer_sha256": sha256(ZOO / f"{name}_normalizer.npz"),
        **({"checkpoint_selection": run["checkpoint_selection"]} if run.get("checkpoint_selection") else {}),
        **evaluation, "note": note,
    }
    rows = [r for r in manifest() if zoo_name(r["backend"], r["task"], r["algo"]) != name] + [row]
    rows.sort(key=lambda r: (r["backend"], r["task"], r["algo"]))
    write_atomic(MANIFEST, json.dumps(rows, indent=1) + "\n")
    return row


def reevaluate_zoo_row(backend: str, task: str, algo: str, note: str, progress: bool = False) -> dict[str, Any]:
    """Evaluate a zoo policy again and replace its row's evaluation (and note): what a change
    of a backend's behaviour needs, since the row's recorded episodes are what the replay
    test holds the simulator to. The policy file and its training record stay as they are."""
    row = zoo_row(backend, task, algo)
    evaluation = evaluate_for_zoo(backend, task, load_zoo_policy(backend, task, algo), progress=progress)
    updated = {**row, **evaluation, "note": note}
    rows = [updated if zoo_name(r["backend"], r["task"], r["algo"]) == zoo_name(backend, task, algo) else r
            for r in manifest()]
    write_atomic(MANIFEST, json.dumps(rows, indent=1) + "\n")
    return updated


def train_for_zoo(backend: str, task: str, algo: str, steps: int | None, seed: int, envs: int | None, resume: bool,
                  run_dir: str | None, add: bool, note: str, progress: bool = False) -> dict[str, Any]:
    """``mortar-bench train``: train (checkpointed, resumable), evaluate the result on the
    zoo's episodes, and add it to the zoo and its manifest if ``add``."""
    from mortar_bench.policies.train import train

    run = train(backend, task, algo, steps, seed, envs, resume, run_dir=run_dir, progress=progress)
    policy = load_trusted_policy(run["policy"], algo)  # written by this very run
    evaluation = evaluate_for_zoo(backend, task, policy, progress=progress)
    report = {**{k: v for k, v in run.items() if k != "hyperparameters"},
              **{k: v for k, v in evaluation.items() if k != "eval_robustness"}}
    if add:
        add_to_zoo(run, backend, task, algo, evaluation, note)
        report["added_to_zoo"] = True
    return report


def zoo_table(rows: list[dict[str, Any]], markdown: bool = False) -> str:
    """The manifest as the README's Markdown table, or as aligned text for a terminal."""
    fmt = lambda v: "–" if v is None else f"{v:.2f}"  # noqa: E731
    if markdown:
        lines = ["| backend | task | algo | steps | wall time | standard | strict | note |", "|---|---|---|---|---|---|---|---|"]
        for r in rows:
            steps = f"{r['timesteps']:,}" + (" (early stop)" if r.get("stopped_early") else "")
            if r.get("checkpoint_selection"):
                steps += f" (best validated checkpoint of {r['checkpoint_selection']['trained_timesteps']:,})"
            if r.get("resumed_at"):
                steps += " (resumed at " + ", ".join(f"{t:,}" for t in r["resumed_at"]) + ")"
            lines.append(f"| {r['backend']} | {r['task']} | {r['algo']} | {steps} | {r['wall_seconds'] / 60:.1f} min | "
                         f"{fmt(r['success_standard'])} | {fmt(r['success_strict'])} | {r['note']} |")
        return "\n".join(lines) + "\n"
    lines = [f"{'backend':<9} {'task':<13} {'algo':<5} {'steps':>9} {'minutes':>7} {'standard':>8} {'strict':>6}  note"]
    for r in rows:
        lines.append(f"{r['backend']:<9} {r['task']:<13} {r['algo']:<5} {r['timesteps']:>9} {r['wall_seconds'] / 60:7.1f} "
                     f"{fmt(r['success_standard']):>8} {fmt(r['success_strict']):>6}  {r['note']}")
    return "\n".join(lines) + "\n"
