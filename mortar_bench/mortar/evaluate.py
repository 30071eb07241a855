"""Does repair help? The noisy (faulty) policy with and without MORTAR on the same seeds
and the same noise, so the difference is the repair's alone."""
from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np

from mortar_bench.parallel import map_chunks

#: evaluation episodes start here, apart from dataset and noise-search seeds
EVAL_SEED_OFFSET = 2_000_000


#: episodes per worker task: the predictor and policy load once per chunk
CHUNK = 10


#: what ``repair-eval`` can build its repairer from: :class:`Artefacts` fields of one file each
MODEL_KINDS = ("predictor", "safety_layer")


def _load_artefact(kind: str, path: str):
    """The fitted model at ``path`` as a repairer reads it, and its metadata (task, backend,
    policy, spec, σ of the dataset it was fitted on)."""
    if kind == "predictor":
        from mortar_bench.mortar.predictor import TrainedPredictor

        trained = TrainedPredictor.load(path)
        return trained.fast(), trained.meta
    from mortar_bench.baselines.safeexp import SafetyLayer

    layer = SafetyLayer.load(path)
    return layer, layer.meta


@dataclass(frozen=True)
class _Job:
    model: str
    kind: str
    backend: str
    task: str
    policy: str
    sigma: float
    alpha: float
    repairer: str = "mortar"


def _run(job: _Job, seeds: tuple[int, ...]) -> list[dict[str, Any]]:
    from mortar_bench.env import MortarEnv
    from mortar_bench.mortar.collect import NoisyPolicy
    from mortar_bench.mortar.repair import RepairedPolicy
    from mortar_bench.policies import make_policy
    from mortar_bench.repairers import Artefacts, make_repairer
    from mortar_bench.rollout import run_episode

    model, meta = _load_artefact(job.kind, job.model)
    spec = meta["spec"]
    repairer = make_repairer(job.repairer, Artefacts(**{job.kind: model}, alpha=job.alpha))
    env = MortarEnv(job.task, backend=job.backend)
    rows = []
    base_policy = make_policy(job.policy, env.task, backend=job.backend)
    for seed in seeds:
        row: dict[str, Any] = {"seed": seed}
        for repaired in (False, True):
            faulty = NoisyPolicy(base_policy, job.sigma,
                                 np.random.default_rng([EVAL_SEED_OFFSET, seed]), env.action_space.low,
                                 env.action_space.high, dt=env.task.dt)
            policy = RepairedPolicy(faulty, repairer) if repaired else faulty
            row["repaired" if repaired else "original"] = run_episode(env, policy, seed).robustness[spec]
            if repaired:
                row["repair_rate"] = policy.repairs / policy.calls
                row["repair_seconds_per_step"] = policy.seconds / policy.calls
        rows.append(row)
    env.close()
    return rows


def evaluate_repair(model: str, episodes: int, alpha: float, sigma: float | None = None, jobs: int = 1,
                    seed: int = 0, repairer: str = "mortar", kind: str = "predictor") -> dict[str, Any]:
    """Success of the noisy policy the model was fitted for, without and with ``repairer``:
    any registered repairer that the one fitted model alone can build. ``kind`` says what
    ``model`` is: a predictor (``mortar``, the ``sham`` control, the optimisers, a user's own)
    or a SafeExp safety layer (``safeexp``), so that a layer refitted with another seed can be
    measured on the same episodes as the first."""
    from mortar_bench.repairers import repairers_built_from
    from mortar_bench.tasks import UnknownNameError

    if kind not in MODEL_KINDS:
        raise ValueError(f"unknown model kind {kind!r}; choose one of: {', '.join(MODEL_KINDS)}")
    choices = repairers_built_from(kind)
    if repairer not in choices:
        what = kind.replace("_", " ")
        raise UnknownNameError(f"repair-eval cannot run {repairer!r} from a {what} alone; "
                               f"with a {what}, choose one of: {', '.join(choices)}")

    meta = _load_artefact(kind, model)[1]
    sigma = float(meta["sigma"]) if sigma is None else sigma
    seeds = [EVAL_SEED_OFFSET + seed + i for i in range(episodes)]
    job = _Job(model, kind, meta["backend"], meta["task"], meta["policy"], sigma, alpha, repairer)
    rows = map_chunks(partial(_run, job), seeds, jobs, CHUNK, desc="repair-eval", unit="ep")
    original = np.array([r["original"] for r in rows])
    repaired = np.array([r["repaired"] for r in rows])
    return {
        kind: model, "backend": meta["backend"], "task": meta["task"], "policy": meta["policy"],
        "spec": meta["spec"], "sigma": sigma, "alpha": alpha, "episodes": episodes, "repairer": repairer,
        "seeds": [seeds[0], seeds[-1]],
        "success_original": float(np.mean(original > 0)), "success_repaired": float(np.mean(repaired > 0)),
        "robustness_original": float(np.mean(original)), "robustness_repaired": float(np.mean(repaired)),
        "repair_rate": float(np.mean([r["repair_rate"] for r in rows])),
        "repair_seconds_per_step": float(np.mean([r["repair_seconds_per_step"] for r in rows])),
    }
