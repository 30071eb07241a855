"""One cell of the comparison: backend × task × policy × spec × pipeline seed × fault,
evaluated for a list of methods (repairer names).

Pipeline: the policy's noise level (cached search) → its noisy dataset → the predictor
and, when a method needs it, the SafeExp layer, all fitted on that dataset (and, for
mortar-cf, a counterfactual dataset of the policy's own episodes branched at saved states,
with its own predictor) → evaluation
episodes of the *original* policy under the fault, with every method on identical seeds →
one result. Datasets, models and the original policy's episodes come from the content-keyed
cache, so cells that share them (the two specs of a task, other methods) reuse them."""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from mortar_bench.harness.cache import Cache, code_digest
from mortar_bench.harness.faults import Fault
from mortar_bench.harness.profiles import Profile, get_profile
from mortar_bench.harness.stats import mcnemar, wilson
from mortar_bench.mortar.repair import PSI_THRES
from mortar_bench.parallel import map_chunks, one_thread
from mortar_bench.repairers import (NM_SELECTABLE, SELECTABLE, SIGN_SELECTABLE, UNION_SELECTABLE, artefacts_needed,
                                   repairer_entries)

#: seeds: a pipeline seed's dataset, then evaluation, apart from each other and from the
#: noise search's pilot seeds (1,000,000 + i); seed s uses [s·10⁷, s·10⁷ + 10⁶)
SEED_STRIDE = 10_000_000
EVAL_SEED_OFFSET = 2_000_000
VALIDATION_SEED_OFFSET = 3_000_000  # where methods tuned per cell choose their settings
#: mortar+'s candidates, the paper's first (it wins ties): larger steps and more of them
#: move M further than the paper's 3 × 0.1, which moves it by a few % of its spread; the last
#: is not repairing at all, so a cell whose validation seeds say that repair hurts gets the
#: original policy's actions
BIM_CANDIDATES = ({"epsilon": 0.1, "iterations": 3}, {"epsilon": 0.1, "iterations": 10},
                  {"epsilon": 0.3, "iterations": 3}, {"epsilon": 0.3, "iterations": 10},
                  {"epsilon": 0.0, "iterations": 0})
#: mortar-cf+'s candidates: mortar-cf as registered, or not repairing, chosen only when strictly
#: better on the validation seeds (the same rule as mortar+'s)
CF_CANDIDATES = ({"epsilon": 0.1, "iterations": 3}, {"epsilon": 0.0, "iterations": 0})
#: mortar-select's candidates (repairers.SELECTABLE): not repairing first, so it wins ties
SELECT_CANDIDATES = tuple({"method": m} for m in SELECTABLE)
SIGN_SELECT_CANDIDATES = tuple({"method": m} for m in SIGN_SELECTABLE)
NM_SELECT_CANDIDATES = tuple({"method": m} for m in NM_SELECTABLE)
UNION_SELECT_CANDIDATES = tuple({"method": m} for m in UNION_SELECTABLE)
#: each setting tuned on validation seeds: its repairer and candidates
TUNED = {"bim_settings": ("mortar+", BIM_CANDIDATES), "cf_settings": ("mortar-cf+", CF_CANDIDATES),
         "select_settings": ("mortar-select", SELECT_CANDIDATES),
         "sign_select_settings": ("mortar-select-sign", SIGN_SELECT_CANDIDATES),
         "nm_select_settings": ("mortar-select-nm", NM_SELECT_CANDIDATES),
         "union_select_settings": ("mortar-select-union", UNION_SELECT_CANDIDATES)}
CHUNK = 10  # episodes per worker task
NOISE_BAND = (0.4, 0.8)  # noisy success the dataset aims at (paper Table 3)
#: quantiles of the per-step times kept in a result, for distribution plots
TIME_QUANTILES = np.linspace(0.0, 1.0, 101)
#: a control step is a stall, left out of the time statistics, when the process spent more of
#: its wall time off the CPU than on it, and more than this: the run was paused (SIGSTOP, a
#: suspended machine). That is no method's cost, and one such step of half an hour outweighs
#: 30,000 steps of microseconds in a mean. Contention is not a stall: the scheduler or a cgroup
#: quota holding a worker back for a 0.1 s period, or three busy processes on two cores slowing
#: every step about 1.5 times, slow the steps that compute as much as the others, and a rule
#: that dropped them would drop an optimiser's long searches first. Time sweeps on an idle machine.
STALL_SECONDS = 1.0
DEFAULT_METHODS = ("none", "safeexp", "mortar")
#: mortar-cf's counterfactual data (mortar/branches.py): 4 undecided steps of each base episode,
#: 4 branches from each with AR(1) noise of σ 1 (actions are normalised to [-1, 1]) for 0.25 s,
#: then the policy. Chosen on `repair-eval` seeds (4,000,000 + i), never on the grid's.
BRANCH_PLAN = {"points": 4, "actions": 4, "sigma": 1.0, "hold": 0.25}
#: mortar-sign's M: the noisy dataset's pairs, fitted to the sign of ψ on rank-scaled observations
SIGN_FIT = {"target": "sign", "obs_scaling": "rank"}


class CellError(RuntimeError):
    """The cell cannot be evaluated (a degenerate dataset, say); the reason is recorded."""


@dataclass(frozen=True)
class CellConfig:
    backend: str
    task: str
    policy: str  # zoo:ppo, zoo:trpo or scripted
    spec: str
    seed: int = 0  # pipeline seed: dataset trajectories, split, fits and evaluation seeds
    fault: str = "none"
    methods: tuple[str, ...] = DEFAULT_METHODS
    profile: str = "quick"

    @property
    def cell_id(self) -> str:
        fault = Fault.parse(self.fault).label().replace(":", "-").replace(",", "-").replace("=", "")
        return f"{self.backend}_{self.task}_{self.policy.replace(':', '-')}_{self.spec}_{fault}_s{self.seed}_{self.profile}"

    def validate(self) -> None:
        """Fail on any bad name before a worker starts."""
        from mortar_bench.backends import get_backend
        from mortar_bench.policies.base import check_policy_kind
        from mortar_bench.tasks import UnknownNameError, get_task

        task = get_task(self.task)
        get_backend(self.backend)
        check_policy_kind(self.policy)
        if self.policy == "random":
            raise UnknownNameError("policy 'random' has nothing to repair; choose one of: zoo:ppo, zoo:trpo, scripted")
        if self.spec not in task.specs:
            raise UnknownNameError(f"task {self.task!r} has no {self.spec!r} spec; choose one of: {', '.join(task.specs)}")
        known = repairer_entries()
        for method in self.methods:
            if method not in known:
                raise UnknownNameError(f"unknown method {method!r}; choose one of: {', '.join(known)}")
        if "none" not in self.methods:
            raise UnknownNameError("methods must include 'none': every method is compared with the original policy")
        fault = Fault.parse(self.fault)
        if fault.name == "push" and task.pushable is None:
            raise UnknownNameError(f"the push fault needs a free object; task {self.task!r} has none")
        get_profile(self.profile)


# -- the pipeline's artefacts ---------------------------------------------------------------

def _policy_fields(config: CellConfig) -> dict[str, Any]:
    from mortar_bench.policies.zoo import policy_id

    return {"backend": config.backend, "task": config.task, "policy": config.policy,
            "policy_id": policy_id(config.backend, config.task, config.policy)}


def noise_level(config: CellConfig, profile: Profile, cache: Cache, jobs: int, progress: bool) -> dict[str, Any]:
    """σ whose noisy standard-spec success lies in the band (cached per policy and pilot size)."""
    from mortar_bench.mortar.collect import NoiseSearchError, find_noise

    def make() -> dict[str, Any]:
        try:
            sigma, curve = find_noise(config.backend, config.task, config.policy, NOISE_BAND, profile.pilot, jobs,
                                      progress)
        except NoiseSearchError as err:
            return {"sigma": None, "error": str(err)}
        return {"sigma": sigma, "search": curve}

    found = cache.get_json("noise", {**_policy_fields(config), "pilot": profile.pilot, "band": NOISE_BAND}, make)
    if found["sigma"] is None:
        raise CellError(f"noise search: {found['error']}")
    return found


def dataset_for(config: CellConfig, profile: Profile, sigma: float, cache: Cache, jobs: int, progress: bool):
    from mortar_bench.mortar.collect import collect
    from mortar_bench.mortar.dataset import Dataset

    start = config.seed * SEED_STRIDE
    fields = {**_policy_fields(config), "sigma": sigma, "trajectories": profile.trajectories, "first_seed": start}
    return cache.get("dataset", fields,
                     lambda: collect(config.backend, config.task, config.policy, profile.trajectories, sigma, start,
                                     jobs, progress),
                     lambda d, p: d.save(p), Dataset.load, ".npz")


def predictor_for(config: CellConfig, profile: Profile, dataset, dataset_path: Path, cache: Cache, progress: bool,
                  what: str = "predictor", recipe: dict[str, str] | None = None):
    """M fitted on ``dataset``: the paper's fit, or with ``recipe`` another target and
    observation scaling (:data:`SIGN_FIT`)."""
    from mortar_bench.mortar.predictor import FitError, TrainedPredictor, fit

    recipe = recipe or {}

    def make():
        try:
            with one_thread():
                return fit(dataset, config.spec, seed=config.seed, max_epochs=profile.max_epochs, progress=progress,
                           **recipe)
        except FitError as err:
            raise CellError(f"{what}: {err}") from None

    return cache.get("predictor", {"dataset": dataset_path.name, "spec": config.spec, "seed": config.seed,
                                   "max_epochs": profile.max_epochs, **recipe},
                     make, lambda t, p: t.save(p), TrainedPredictor.load, ".pt")


def branches_for(config: CellConfig, profile: Profile, cache: Cache, jobs: int, progress: bool):
    """The counterfactual dataset of mortar-cf: ``profile.branch_episodes`` base episodes of the
    policy alone from the pipeline seed's first seed, each with its branches (cached per policy
    and seed; both specs share it)."""
    from mortar_bench.mortar.branches import BranchPlan, collect_branches
    from mortar_bench.mortar.dataset import Dataset

    start = config.seed * SEED_STRIDE
    fields = {**_policy_fields(config), "plan": BRANCH_PLAN, "base_episodes": profile.branch_episodes,
              "first_seed": start}
    return cache.get("branches", fields,
                     lambda: collect_branches(config.backend, config.task, config.policy, profile.branch_episodes,
                                              BranchPlan(**BRANCH_PLAN), start, jobs, progress, fields["policy_id"]),
                     lambda d, p: d.save(p), Dataset.load, ".npz")


def safety_layer_for(config: CellConfig, profile: Profile, dataset, dataset_path: Path, cache: Cache):
    from mortar_bench.baselines.safeexp import SafetyLayer

    return cache.get("safety_layer", {"dataset": dataset_path.name, "spec": config.spec, "seed": config.seed,
                                      "max_epochs": profile.max_epochs},
                     lambda: _fit_layer(dataset, config.spec, config.seed, profile.max_epochs),
                     lambda s, p: s.save(p), SafetyLayer.load, ".pt")


def _fit_layer(dataset, spec: str, seed: int, max_epochs: int):
    from mortar_bench.baselines.safeexp import fit_safety_layer

    with one_thread():
        return fit_safety_layer(dataset, spec, seed=seed, max_epochs=max_epochs)


# -- evaluation episodes --------------------------------------------------------------------

@dataclass(frozen=True)
class _Evaluation:
    """Picklable job: episodes of one policy under one fault, for (method, seed) items."""

    backend: str
    task: str
    policy: str
    fault: Fault
    predictor: str | None
    safety_layer: str | None
    branch_predictor: str | None = None
    sign_predictor: str | None = None
    #: the settings chosen on validation seeds, per kind of :data:`TUNED` (an Artefacts field):
    #: ((kind, ((key, value), ...)), ...), hashable and picklable
    tuned: tuple[tuple[str, tuple[tuple[str, Any], ...]], ...] = ()

    def _repairer(self, method: str, loaded: dict[str, Any]):
        from mortar_bench.baselines.safeexp import SafetyLayer
        from mortar_bench.mortar.predictor import TrainedPredictor
        from mortar_bench.repairers import Artefacts, make_repairer

        if "artefacts" not in loaded:
            loaded["artefacts"] = Artefacts(
                predictor=TrainedPredictor.load(self.predictor).fast() if self.predictor else None,
                safety_layer=SafetyLayer.load(self.safety_layer) if self.safety_layer else None,
                branch_predictor=TrainedPredictor.load(self.branch_predictor).fast() if self.branch_predictor else None,
                sign_predictor=TrainedPredictor.load(self.sign_predictor).fast() if self.sign_predictor else None,
                **{kind: dict(chosen) for kind, chosen in self.tuned})
        return make_repairer(method, loaded["artefacts"])

    def __call__(self, items: tuple[tuple[str, int], ...]) -> list[dict[str, Any]]:
        from mortar_bench.env import MortarEnv
        from mortar_bench.mortar.repair import RepairWrapper
        from mortar_bench.policies import make_policy
        from mortar_bench.policies.base import reset_policy

        base = MortarEnv(self.task, backend=self.backend)
        plant = self.fault.wrap(base, "plant")
        policy = make_policy(self.policy, base.task, backend=self.backend)
        loaded: dict[str, Any] = {}
        rows = []
        warmed: set[str] = set()
        threads = timing_threads()
        try:
            for method, seed in items:
                repairer = self._repairer(method, loaded)
                if method not in warmed:  # start-up is no step's cost: a JIT compile, a lazy import (1-3 s)
                    warm_up(policy, repairer, base)
                    warmed.add(method)
                env = self.fault.wrap(RepairWrapper(plant, repairer), "policy")
                reset_policy(policy, seed)
                obs, info = env.reset(seed=seed)
                policy_s, repair_s, step_s, repairs, reached, gain, shift = [], [], [], 0, 0, 0.0, 0.0
                while True:
                    cpu = time.process_time()  # outside the timed spans: ~0.5 µs, not in any figure
                    start = time.perf_counter()
                    action = np.asarray(policy(obs), dtype=np.float64)
                    stepped = time.perf_counter()
                    obs, _, terminated, truncated, info = env.step(action)
                    done = time.perf_counter()
                    repair = info["repair"]["seconds"]
                    times = (stepped - start, repair, done - stepped - repair)  # policy, repair, env step alone
                    if stalled(done - start, time.process_time() - cpu):
                        times = (np.nan, np.nan, np.nan)
                    for kept, seconds in zip((policy_s, repair_s, step_s), times):
                        kept.append(seconds)
                    if info["repair"]["repaired"]:
                        repairs += 1
                        before, after = info["repair"]["psi_before"], info["repair"]["psi_after"]
                        reached += after >= PSI_THRES
                        gain += after - before
                        shift += info["repair"]["shift"]
                    if terminated or truncated:
                        break
                rows.append({"method": method, "seed": seed, "robustness": dict(info["robustness"]),
                             "sim_error": info.get("sim_error"), "steps": len(policy_s),
                             "stalled_steps": int(np.isnan(policy_s).sum()), "repairs": repairs,
                             "repairs_reaching_threshold": int(reached), "predicted_gain_sum": float(gain),
                             "action_shift_sum": shift, "timed_threads": threads,
                             "policy_seconds": np.asarray(policy_s, np.float32),
                             "repair_seconds": np.asarray(repair_s, np.float32),
                             "step_seconds": np.asarray(step_s, np.float32)})
        finally:
            base.close()
        return rows


def timing_threads() -> int:
    """The most threads any native thread pool of this process starts (torch's, OpenMP's, a
    BLAS's): 1 wherever the harness times steps (:mod:`mortar_bench.parallel`). Recorded with the
    times because an extra thread spins after each call and takes a core from the next process:
    a pool's workers once kept OpenBLAS at two threads, and their policy calls ran 1.3-12x slower."""
    import torch
    from threadpoolctl import threadpool_info

    return max([torch.get_num_threads(), *(lib["num_threads"] for lib in threadpool_info())])


def warm_up(policy, repairer, env) -> None:
    """One untimed call of ``policy`` and ``repairer`` on a zero observation and action before
    the timed episodes, so that what the first call alone pays (numba compiling MORTAR's kernel,
    torch's first forward pass) does not enter the per-step means. Episode state either of them
    keeps is reset before every episode, so the call changes no outcome."""
    obs = np.zeros(env.observation_space.shape)
    policy(obs)
    repairer.repair(obs, np.zeros(env.action_space.shape))


def _evaluate(job: _Evaluation, items: list[tuple[str, int]], jobs: int, progress: bool, desc: str) -> list[dict]:
    return map_chunks(job, items, jobs, CHUNK, progress, desc, "ep") if items else []


def _share(values: list[float], rows: list[dict]) -> float:
    repairs = sum(r["repairs"] for r in rows)
    return float(sum(values) / repairs) if repairs else float("nan")


def stalled(wall: float, cpu: float) -> bool:
    """Whether a step of ``wall`` seconds, in which the process used ``cpu`` seconds of CPU
    time (all its threads), was a stall (:data:`STALL_SECONDS`)."""
    return wall - cpu > max(STALL_SECONDS, cpu)


def _time_stats(seconds: np.ndarray, checked: bool = True) -> dict[str, Any]:
    """Statistics of per-step times, stalls (NaN) left out and counted, so that a run paused
    for half an hour cannot add minutes to a mean of microseconds. Episodes timed before
    stalls were detected (cached by an earlier version) leave ``checked`` false and the count
    out: unknown, not zero."""
    us = seconds.astype(np.float64) * 1e6
    kept = us[np.isfinite(us)]
    count = {"stalled_steps": int(us.size - kept.size)} if checked else {}
    if kept.size == 0:
        return {"mean_us": float("nan"), "median_us": float("nan"), "p99_us": float("nan"),
                "quantiles_us": [float("nan")] * TIME_QUANTILES.size, **count}
    return {"mean_us": float(kept.mean()), "median_us": float(np.median(kept)),
            "p99_us": float(np.quantile(kept, 0.99)),
            "quantiles_us": np.quantile(kept, TIME_QUANTILES).round(3).tolist(), **count}


def _method_result(rows: list[dict], spec: str, baseline: np.ndarray | None) -> dict[str, Any]:
    robustness = np.array([r["robustness"][spec] for r in rows])
    success = robustness > 0
    steps = sum(r["steps"] for r in rows)
    checked = all("stalled_steps" in r for r in rows)
    out = {
        "episodes": len(rows), "successes": int(success.sum()), "success_rate": float(success.mean()),
        "success_ci95": list(wilson(int(success.sum()), len(rows))),
        "robustness": robustness.tolist(),
        "robustness_all_specs": {s: [r["robustness"][s] for r in rows] for s in rows[0]["robustness"]},
        "sim_errors": int(sum(r["sim_error"] is not None for r in rows)),
        "repair_rate": sum(r["repairs"] for r in rows) / steps,
        # of the repaired steps: the share whose repaired action the model (or SafeExp's
        # linearisation) predicts safe, and the mean predicted gain of a repair
        "repairs_reaching_threshold": _share([r.get("repairs_reaching_threshold", 0) for r in rows], rows),
        "mean_predicted_gain": _share([r.get("predicted_gain_sum", 0.0) for r in rows], rows),
        # and how far it moved the action: the largest change to one dimension, in action units
        # (the noise M was fitted on has the cell's σ in the same units)
        **({"mean_action_shift": _share([r["action_shift_sum"] for r in rows], rows)}
           if all("action_shift_sum" in r for r in rows) else {}),
        **{f"{part}_time": _time_stats(np.concatenate([r[f"{part}_seconds"] for r in rows]), checked)
           for part in ("policy", "repair", "step")},
        # the processes' native thread pools while timing (absent for episodes cached before the record)
        **({"timed_threads": max(r["timed_threads"] for r in rows)} if all("timed_threads" in r for r in rows) else {}),
    }
    if baseline is not None:
        out["vs_none"] = mcnemar(baseline, success)
    return out


# -- the cell -------------------------------------------------------------------------------

@dataclass
class CellResult:
    config: CellConfig
    status: str  # "done" or "failed"
    reason: str | None = None
    methods: dict[str, Any] = field(default_factory=dict)
    pipeline: dict[str, Any] = field(default_factory=dict)
    seconds: float = 0.0
    fault: Fault | None = None  # with every parameter resolved (action-noise's σ from the dataset)
    #: the earlier result this one adds methods to (see :func:`reusable_methods`): its
    #: provenance stays the cell's, and each addition is listed under "extensions"
    extends: dict[str, Any] | None = None
    #: the methods this run evaluated besides ``none`` (an extension's additions, and any it re-ran)
    evaluated: tuple[str, ...] = ()
    #: each stored result this one replaced because its pipeline no longer replayed: why, and
    #: what it had said, so that a committed number that changes says so in its own file
    remade: tuple[dict[str, Any], ...] = ()

    def to_json(self) -> dict[str, Any]:
        from mortar_bench.mortar.collect import code_version

        made = {"code_version": code_version(), "code_digest": code_digest(), "machine": machine()}
        extensions = []
        if self.extends is not None:
            extensions = [*self.extends.get("extensions", []),
                          {"methods": list(self.evaluated), **made, "seconds": self.seconds}]
            made = {k: self.extends[k] for k in made}
        return {"format": "mortar-bench cell", "format_version": 1, "cell_id": self.config.cell_id,
                "config": {**asdict(self.config), "methods": list(self.config.methods)},
                "profile": get_profile(self.config.profile).as_dict(),
                "fault": _fault_json(self.fault or Fault.parse(self.config.fault)),
                "status": self.status, "reason": self.reason, **made,
                "seconds": self.seconds + (self.extends["seconds"] if self.extends else 0.0),
                "pipeline": self.pipeline, "methods": self.methods, "extensions": extensions,
                **({"remade": list(self.remade)} if self.remade else {})}


def machine() -> dict[str, Any]:
    """What made a result, for the report's provenance line."""
    import datetime
    import os
    import platform

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(), "system": platform.system(),
            "date": datetime.date.today().isoformat()}


def _fault_json(fault: Fault) -> dict[str, Any]:
    return {"name": fault.name, "side": fault.kind.side, "params": dict(fault.params)}


def eval_seeds(seed: int, episodes: int) -> list[int]:
    return [EVAL_SEED_OFFSET + seed * SEED_STRIDE + i for i in range(episodes)]


def validation_seeds(seed: int, episodes: int) -> list[int]:
    return [VALIDATION_SEED_OFFSET + seed * SEED_STRIDE + i for i in range(episodes)]


def tuned_settings(config: CellConfig, profile: Profile, fault: Fault, kind: str, method: str,
                   candidates: tuple[dict, ...], job_for, model: dict[str, str], cache: Cache, jobs: int,
                   progress: bool, unavailable: dict[str, str] | None = None) -> dict[str, Any]:
    """The Artefacts field ``kind`` of ``method`` (``job_for(candidate)`` evaluates it): the
    candidate with the highest success on validation seeds (never the evaluation seeds), the
    first winning ties: mortar+'s ε and iteration count, mortar-cf+'s repair or not,
    mortar-select's, mortar-select-sign's, mortar-select-nm's and mortar-select-union's
    repairer. ``model`` names the fitted files the candidates repair with, for the cache key.
    A candidate that is a repairer (``{"method": m}``) is validated once per cell, whichever
    selector asks, since its episodes depend on m and the models m reads alone: the selectors
    whose candidates overlap (mortar-select-union's are mortar-select's and mortar-select-nm's)
    then share them. A repairer that reads a model in ``unavailable`` (model → why it cannot be
    fitted) stays in the list, marked with why and never chosen: the choice is among the rest,
    and the stored list still names every candidate, so a finished cell is not tuned again."""
    unavailable = unavailable or {}
    seeds = validation_seeds(config.seed, profile.validation)
    entries, policy = repairer_entries(), _policy_fields(config)  # once, not per candidate

    def measured(candidate: dict) -> dict[str, float]:
        rows = _evaluate(job_for(candidate), [(method, s) for s in seeds], jobs, progress,
                         f"{_desc(config)} validate {method} {candidate}")
        return {"success_rate": float(np.mean([r["robustness"][config.spec] > 0 for r in rows]))}

    def success(candidate: dict) -> float:
        if set(candidate) != {"method"}:
            return measured(candidate)["success_rate"]
        reads = {need: model[need] for need in entries[candidate["method"]].needs}  # models only
        return cache.get_json("validation", {**policy, "spec": config.spec, "fault": fault.label(),
                                             "seeds": [seeds[0], len(seeds)], "method": candidate["method"],
                                             "models": reads}, lambda: measured(candidate))["success_rate"]

    def missing(candidate: dict) -> str | None:
        needs = entries[candidate["method"]].needs if set(candidate) == {"method"} else ()
        return next((unavailable[n] for n in needs if n in unavailable), None)

    def make() -> dict[str, Any]:
        tried = [{**candidate, "success_rate": None, "unavailable": why} if (why := missing(candidate))
                 else {**candidate, "success_rate": success(candidate)} for candidate in candidates]
        best = max((t for t in tried if t["success_rate"] is not None),
                   key=lambda t: t["success_rate"])  # max keeps the first of equals
        return {"chosen": {k: best[k] for k in candidates[0]}, "validation": tried,
                "seeds": [seeds[0], len(seeds)]}

    left_out = {"unavailable": sorted(unavailable)} if unavailable else {}  # keys made before it stay valid
    return cache.get_json(kind, {**model, "fault": fault.label(), "seeds": [seeds[0], len(seeds)],
                                 "candidates": candidates, **left_out}, make)


def _unavailable_to_selectors(model: str, err: CellError, methods: tuple[str, ...]) -> str:
    """Why ``model`` could not be fitted, when only selectors (methods tuned among repairers)
    would read it: they then choose among their other candidates. A method that repairs with
    the model itself cannot run without it, so the cell fails, naming what to leave out."""
    selectors = {method for method, candidates in TUNED.values() if all(set(c) == {"method"} for c in candidates)}
    direct = [m for m in methods if m not in selectors and model in repairer_entries()[m].needs]
    if direct:
        several = len(direct) > 1
        raise CellError(f"{err}; {', '.join(direct)} {'repair' if several else 'repairs'} with it: leave "
                        f"{'them' if several else 'it'} out of --methods to run the selectors among their other "
                        "candidates") from None
    return str(err)


def run_cell(config: CellConfig, cache: Cache | None = None, jobs: int = 1, progress: bool = False,
             earlier: dict[str, Any] | None = None) -> CellResult:
    """Evaluate ``config``; a degenerate pipeline is a ``failed`` result with its reason,
    not an exception, so a sweep goes on. ``earlier``: the cell's stored result, whose
    methods are kept and not rerun when its pipeline still replays (:func:`reusable_methods`)."""
    config.validate()
    cache = cache or Cache()
    profile = get_profile(config.profile)
    start = time.perf_counter()
    try:
        return _run(config, profile, cache, jobs, progress, start, earlier)
    except CellError as err:
        return CellResult(config, "failed", str(err), seconds=time.perf_counter() - start)


def original_episodes(config: CellConfig, profile: Profile, fault: Fault, cache: Cache, jobs: int,
                      progress: bool) -> list[dict]:
    """The original policy's episodes under ``fault``: they depend on neither the spec nor
    the models, so every cell of the same policy, seed and fault shares them."""
    seeds = eval_seeds(config.seed, profile.episodes)
    job = _Evaluation(config.backend, config.task, config.policy, fault, None, None)
    return cache.get("episodes", {**_policy_fields(config), "fault": fault.label(), "seeds": [seeds[0], len(seeds)]},
                     lambda: _evaluate(job, [("none", s) for s in seeds], jobs, progress, f"{_desc(config)} none"),
                     _save_rows, _load_rows, ".npz")[0]


def _desc(config: CellConfig) -> str:
    return f"{config.task}@{config.backend} {config.policy} {config.spec}"


def needs_noisy_data(config: CellConfig) -> bool:
    """Whether the cell needs the noise search and the noisy dataset: for the predictor or
    the safety layer fitted on it, or for a fault whose σ defaults to the dataset's. A cell
    of ``none`` and mortar-cf under fault ``none`` needs neither."""
    return (bool(artefacts_needed(config.methods) & {"predictor", "sign_predictor", "safety_layer"})
            or Fault.parse(config.fault).unset())


def prepare(config: CellConfig, cache: Cache, stage: str, jobs: int = 1, progress: bool = False) -> None:
    """Make what many cells share ahead of them, so parallel cells do not make it twice:
    ``noise`` (per policy), then ``data`` (its dataset and original episodes per seed and
    fault). A failure here is left for the cell itself to record."""
    profile = get_profile(config.profile)
    try:
        fault = Fault.parse(config.fault)
        if needs_noisy_data(config):
            noise = noise_level(config, profile, cache, jobs, progress)
            fault = fault.with_defaults(sigma=float(noise["sigma"]))
            if stage == "data":
                dataset_for(config, profile, float(noise["sigma"]), cache, jobs, progress)
        if stage == "data":
            if "branch_predictor" in artefacts_needed(config.methods):
                branches_for(config, profile, cache, jobs, progress)
            original_episodes(config, profile, fault, cache, jobs, progress)
    except CellError:
        pass


def reusable_methods(earlier: dict[str, Any] | None, original: list[dict],
                     pipeline: dict[str, Any]) -> tuple[dict[str, Any], dict[str, str]]:
    """The method results of ``earlier`` (a stored result of the same cell) that a new run
    would reproduce, and each stored method that it would not, with why. Nothing is kept
    unless the original episodes replay bit for bit. A model that comes out otherwise (other
    test metrics or repair bounds) makes the methods that use it stale, and so do settings
    tuned on validation seeds that are now chosen otherwise (a new candidate set, say); the
    rest replay and are kept. Adding a method to a finished cell thus costs that method's
    episodes and the stale ones', and a changed model is never mixed into a result it did
    not make: stale methods must be among those requested (:func:`_keep_or_refuse`)."""
    if not earlier or earlier.get("status") != "done":
        return {}, {}
    stored = [m for m in earlier["methods"] if m != "none"]
    old = earlier["methods"]["none"]["robustness_all_specs"]
    if {s: [r["robustness"][s] for r in original] for s in old} != old:
        return {}, dict.fromkeys(["none", *stored], "the original policy's episodes do not come out as stored")
    fitted = ("test_metrics", "psi_max", "a_min", "a_max")  # what tells two fits of a predictor apart
    fields = {"predictor": fitted, "branch_predictor": fitted, "sign_predictor": fitted,
              "safety_layer": ("test_r2_next_constraint", "test_r2_constraint_change")}
    entries = repairer_entries()

    def users(artefact: str) -> list[str]:  # a method no longer registered is assumed to use everything
        return [m for m in stored if m not in entries or artefact in entries[m].needs]

    stale: dict[str, str] = {}
    for model, keys in fields.items():
        if model in pipeline and model in earlier["pipeline"]:
            if any(pipeline[model][k] != earlier["pipeline"][model][k] for k in keys):
                for m in users(model):
                    stale.setdefault(m, f"the {model.replace('_', ' ')} comes out otherwise than stored")
    for kind in TUNED:
        new, old = pipeline.get(kind), earlier["pipeline"].get(kind)
        if new and old and new["chosen"] != old["chosen"]:
            for m in users(kind):
                stale.setdefault(m, f"the tuned settings of {m} come out otherwise than stored")
    return {m: earlier["methods"][m] for m in stored if m not in stale}, stale


def _keep_or_refuse(stale: dict[str, str], requested: tuple[str, ...]) -> None:
    """A stale method not requested could be neither kept (it no longer replays) nor run
    again, and measuring the cell without it would drop a stored result (a cell extended on
    another machine, where the episodes replay otherwise, say): refused instead, so the file
    keeps it and notes why."""
    lost = [m for m in stale if m not in requested]
    if lost:
        why = "; ".join(dict.fromkeys(stale[m] for m in lost))
        raise CellError(f"cannot extend the stored cell: {why}, and measuring it anew would drop "
                        f"{', '.join(lost)}; ask for them too "
                        f"(--methods {','.join(dict.fromkeys([*requested, *lost]))}) "
                        "to measure them anew here, or --fresh to replace the cell")


def _replaced(earlier: dict[str, Any], stale: dict[str, str]) -> list[dict[str, Any]]:
    """What the stored methods measured anew had said, grouped by why: enough to see which
    of a cell's numbers moved, in the cell's own file."""
    if not stale:
        return []
    made = {"code_digest": earlier.get("code_digest"), "machine": earlier.get("machine"),
            "extensions": [e["code_digest"] for e in earlier.get("extensions", [])]}
    return [{"because": why, **made,
             "success_rate": {m: earlier["methods"][m]["success_rate"] for m in stale if stale[m] == why}}
            for why in dict.fromkeys(stale.values())]


def _run(config: CellConfig, profile: Profile, cache: Cache, jobs: int, progress: bool, start: float,
         earlier: dict[str, Any] | None = None) -> CellResult:
    needs = artefacts_needed(config.methods)
    fault = Fault.parse(config.fault)
    seeds = eval_seeds(config.seed, profile.episodes)
    pipeline: dict[str, Any] = {"policy_id": _policy_fields(config)["policy_id"], "eval_seeds": [seeds[0], seeds[-1]]}
    dataset = dataset_path = None
    if needs_noisy_data(config):
        noise = noise_level(config, profile, cache, jobs, progress)
        sigma = float(noise["sigma"])
        dataset, dataset_path = dataset_for(config, profile, sigma, cache, jobs, progress)
        fault = fault.with_defaults(sigma=sigma)
        pipeline.update({
            "sigma": sigma, "noise_search": noise.get("search", []), "dataset": dataset_path.name,
            "dataset_trajectories": dataset.n_trajectories,
            "dataset_dropped_sim_errors": dataset.meta.get("dropped_sim_errors", 0),
            "dataset_success_rate": float(np.mean(dataset.scores[config.spec] > 0))})
    predictor = predictor_path = layer = layer_path = branch_predictor = branch_path = branches = None
    sign_predictor = sign_path = None
    if "predictor" in needs:
        predictor, predictor_path = predictor_for(config, profile, dataset, dataset_path, cache, progress)
    if "sign_predictor" in needs:
        sign_predictor, sign_path = predictor_for(config, profile, dataset, dataset_path, cache, progress,
                                                  "sign predictor", SIGN_FIT)
    unavailable: dict[str, str] = {}  # a model only selectors would read, which cannot be fitted: why
    if "branch_predictor" in needs:
        branches, branches_path = branches_for(config, profile, cache, jobs, progress)
        try:
            branch_predictor, branch_path = predictor_for(config, profile, branches, branches_path, cache, progress,
                                                          "branch predictor")
        except CellError as err:
            unavailable["branch_predictor"] = _unavailable_to_selectors("branch_predictor", err, config.methods)
            pipeline["unavailable"] = dict(unavailable)
    if "safety_layer" in needs:
        layer, layer_path = safety_layer_for(config, profile, dataset, dataset_path, cache)
    paths = {"predictor": str(predictor_path) if predictor_path else None,
             "safety_layer": str(layer_path) if layer_path else None,
             "branch_predictor": str(branch_path) if branch_path else None,
             "sign_predictor": str(sign_path) if sign_path else None}
    models = {"predictor": predictor_path, "branch_predictor": branch_path, "sign_predictor": sign_path}
    settings: dict[str, dict[str, Any]] = {}
    for kind, (method, candidates) in TUNED.items():
        if kind in needs:
            used = {m: models[m].name for m in repairer_entries()[method].needs if models.get(m)}
            # the validation workers load only the models the method repairs with
            own = {**dict.fromkeys(paths), **{m: paths[m] for m in used}}
            settings[kind] = tuned_settings(
                config, profile, fault, kind, method, candidates,
                lambda c, kind=kind, own=own: _Evaluation(config.backend, config.task, config.policy, fault,
                                                          **own, tuned=((kind, tuple(sorted(c.items()))),)),
                used, cache, jobs, progress, unavailable)
    job = _Evaluation(config.backend, config.task, config.policy, fault, **paths,
                      tuned=tuple((kind, tuple(sorted(t["chosen"].items()))) for kind, t in settings.items()))
    original = original_episodes(config, profile, fault, cache, jobs, progress)
    if predictor is not None:
        pipeline["predictor"] = _model_summary(predictor, predictor_path)
    if sign_predictor is not None:
        pipeline["sign_predictor"] = {**_model_summary(sign_predictor, sign_path), "recipe": SIGN_FIT}
    if branch_predictor is not None:
        pipeline["branch_predictor"] = {**_model_summary(branch_predictor, branch_path), "plan": BRANCH_PLAN,
                                        "dataset": branches_path.name, "base_episodes": profile.branch_episodes,
                                        "dataset_trajectories": branches.n_trajectories,
                                        "dataset_pairs": int(len(branches.obs)),
                                        "branch_labels": branches.meta["branch_labels"][config.spec]}
    pipeline.update(settings)
    if layer is not None:
        pipeline["safety_layer"] = {"file": layer_path.name, **{k: layer.meta[k] for k in (
            "constraints", "test_r2_next_constraint", "test_r2_constraint_change")}}
    kept, stale = reusable_methods(earlier, original, pipeline)
    _keep_or_refuse(stale, config.methods)
    others = [m for m in config.methods if m != "none" and m not in kept]
    desc = _desc(config)
    rows = _evaluate(job, [(m, s) for m in others for s in seeds], jobs, progress, f"{desc} {'/'.join(others)}")
    by_method = {"none": original, **{m: [r for r in rows if r["method"] == m] for m in others}}
    baseline = np.array([r["robustness"][config.spec] > 0 for r in original])
    methods = {m: _method_result(by_method[m], config.spec, None if m == "none" else baseline)
               for m in ("none", *others)}
    if kept:  # the earlier methods first, in their order, then the added ones
        order = [*earlier["config"]["methods"], *(m for m in config.methods if m not in earlier["methods"])]
        methods = {m: kept.get(m, methods.get(m)) for m in order}
        pipeline = {**earlier["pipeline"], **pipeline}
        config = replace(config, methods=tuple(order))
    else:
        methods = {m: methods[m] for m in config.methods}
    remade = tuple(earlier.get("remade", ())) if earlier and earlier.get("status") == "done" else ()
    return CellResult(config, "done", None, methods, pipeline, time.perf_counter() - start, fault,
                      earlier if kept else None, tuple(others), (*remade, *_replaced(earlier, stale)))


def _model_summary(trained, path: Path) -> dict[str, Any]:
    meta = trained.meta
    return {"file": path.name, "test_metrics": meta["test_metrics"], "rq1": meta.get("rq1"), "epochs": meta["epochs"],
            "psi_max": meta["psi_max"], "a_min": meta["a_min"], "a_max": meta["a_max"]}


_TIMES = ("policy_seconds", "repair_seconds", "step_seconds")


# the original policy's episodes in the cache: arrays in an npz, the rest as JSON inside
def _save_rows(rows: list[dict], path: Path) -> None:
    import io
    import json

    from mortar_bench.io import write_atomic_bytes

    scalars = [{k: v for k, v in r.items() if not k.endswith("_seconds")} for r in rows]
    arrays = {f"{k}_{i}": r[k] for i, r in enumerate(rows) for k in _TIMES}
    buffer = io.BytesIO()
    np.savez(buffer, rows=np.array(json.dumps(scalars)), **arrays)
    write_atomic_bytes(path, buffer.getvalue())


def _load_rows(path: Path) -> list[dict]:
    import json

    with np.load(path, allow_pickle=False) as data:
        rows = json.loads(str(data["rows"]))
        for i, r in enumerate(rows):
            r.update({k: data[f"{k}_{i}"] for k in _TIMES})
    return rows
