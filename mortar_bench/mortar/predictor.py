"""The prediction model M(s, a) -> ψ (paper §3.2.2): a small MLP trained on a dataset's
pairs, its RQ1 metrics, a checkpoint format that cannot run code on load, and a numpy
mirror of the network for the control loop (no torch dispatch per step)."""
from __future__ import annotations

import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from mortar_bench.io import InputFileError, read_torch, write_atomic_bytes
from mortar_bench.mortar.dataset import Dataset
from mortar_bench.tasks import TASKS, get_task

HIDDEN = (64, 64)
SPLIT = (0.7, 0.1, 0.2)

#: what M is fitted to: the trajectory's robustness ψ (the paper's), or its sign (+1 safe,
#: −1 unsafe; ψ = 0 counts as unsafe, as everywhere in the suite)
TARGETS = ("psi", "sign")
#: how observations enter M: standardised (the paper's), or through their training quantiles
#: to normal scores ("rank"), which spreads a feature whose decisive range is a sliver of its
#: spread, as the running robustness is near 0
OBS_SCALINGS = ("standard", "rank")
RANK_KNOTS = 101
_RANK_CLIP = 1e-7  # as sklearn's QuantileTransformer: normal scores within about ±5.2

#: what a checkpoint's ``meta["format"]`` says; bumped when the network or its meta change
FORMAT = "mortar-bench predictor"
FORMAT_VERSION = 2
_EXPECTED = f"a predictor checkpoint written by `mortar-bench fit` ({FORMAT} format {FORMAT_VERSION})"
_REMEDY = "Make one with: mortar-bench fit --dataset DATASET"


class FitError(ValueError):
    """The dataset cannot give a predictor; the message says why and what to collect instead."""


class LabelBalanceError(FitError):
    """The training labels are all safe or all unsafe: nothing to separate."""


class SplitError(FitError):
    """Too few trajectories (or base episodes) for a train, a validation and a test part."""


def rank_knots(obs: np.ndarray, knots: int = RANK_KNOTS) -> np.ndarray:
    """Each feature's quantiles over ``obs`` (the training pairs), shape (features, knots)."""
    return np.quantile(np.asarray(obs, np.float64), np.linspace(0.0, 1.0, knots), axis=0).T.copy()


class RankScaling:
    """Observations to normal scores of their rank among the training pairs (``knots``, see
    :func:`rank_knots`), piecewise linear between the knots. A value shared by several knots
    (a feature that sits at one value much of the time) gets the middle of their ranks, a
    constant feature 0. Monotone per feature, so M loses nothing it could read from the raw
    value; a non-finite value stays NaN, for the repairer's input check. Called once per
    control step: one observation goes through the compiled :func:`kernel.rank_row` (the
    numpy path below stays the reference; the tests hold both to 1e-12)."""

    def __init__(self, knots: np.ndarray) -> None:
        from scipy.special import ndtri

        from mortar_bench.mortar import kernel

        # resolved once here, not in the per-step call: two import statements cost about a microsecond
        self._ndtri, self._rank_row = ndtri, kernel.rank_row
        self.knots = np.asarray(knots, np.float64)
        self.k = self.knots.shape[1]
        self._flat = self.knots.ravel()
        self._offsets = np.arange(self.knots.shape[0]) * self.k
        self._row = np.empty(self.knots.shape[0])  # one step's ranks (ndtri returns a new array)

    def _rank(self, x: np.ndarray, count: np.ndarray) -> np.ndarray:
        """The rank in [0, 1] of each ``x[..., j]`` given ``count`` of feature j's knots at or below it."""
        k = self.k
        inner = np.clip(count, 1, k - 1)
        low, high = self._flat[self._offsets + inner - 1], self._flat[self._offsets + inner]
        width = high - low
        rank = (inner - 1 + np.clip((x - low) / np.where(width > 0, width, 1.0), 0.0, 1.0)) / (k - 1)
        rank[count <= 0] = 0.0
        rank[count >= k] = 1.0
        return rank

    def __call__(self, obs: np.ndarray, chunk: int = 4096, compiled: bool = True) -> np.ndarray:
        obs = np.asarray(obs, np.float64)
        if obs.ndim == 1 and compiled and self._rank_row is not None:  # one step: numpy's call overhead dominates
            self._rank_row(obs, self.knots, _RANK_CLIP, self._row)
            return self._ndtri(self._row)
        flat = obs.reshape(-1, obs.shape[-1])
        out = np.empty_like(flat)
        for start in range(0, len(flat), chunk):
            x = flat[start:start + chunk]
            # the last and the first of tied knots
            rank = 0.5 * (self._rank(x, (self.knots <= x[..., None]).sum(-1))
                          + self._rank(x, (self.knots < x[..., None]).sum(-1)))
            out[start:start + chunk] = self._ndtri(np.clip(rank, _RANK_CLIP, 1.0 - _RANK_CLIP))
        out[~np.isfinite(flat)] = np.nan
        return out.reshape(obs.shape)


def _torch():
    import torch

    return torch


def build_network(in_dim: int, hidden: tuple[int, ...] = HIDDEN):
    """ReLU MLP with normalisation buffers, so a checkpoint carries its own scaling."""
    torch = _torch()
    nn = torch.nn

    class ScoreModel(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            dims = (in_dim, *hidden)
            layers: list[nn.Module] = []
            for a, b in zip(dims[:-1], dims[1:]):
                layers += [nn.Linear(a, b), nn.ReLU()]
            layers.append(nn.Linear(dims[-1], 1))
            self.net = nn.Sequential(*layers)
            for name in ("in_mean", "in_std"):
                self.register_buffer(name, torch.zeros(in_dim) if name == "in_mean" else torch.ones(in_dim))
            self.register_buffer("out_mean", torch.zeros(()))
            self.register_buffer("out_std", torch.ones(()))

        def forward(self, x):  # x: (N, obs_dim + act_dim), raw units -> ψ in raw units
            return self.net((x - self.in_mean) / self.in_std).squeeze(-1) * self.out_std + self.out_mean

    return ScoreModel()


def split_trajectories(n: int, seed: int, groups: Sequence[int] | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """7:1:2 split of trajectory ids: pairs of one trajectory are strongly correlated, so
    a split over pairs would leak test trajectories into training. With ``groups`` (one id per
    trajectory: the branches of one counterfactual base episode share its states) whole groups
    go to one side."""
    if groups is None:
        order = np.random.default_rng(seed).permutation(n)
        a, b = int(round(SPLIT[0] * n)), int(round((SPLIT[0] + SPLIT[1]) * n))
        return order[:a], order[a:b], order[b:]
    groups = np.asarray(groups)
    if groups.shape != (n,):
        raise ValueError(f"groups must give one id per trajectory ({n}), got shape {groups.shape}")
    ids = np.unique(groups)
    parts = split_trajectories(len(ids), seed)
    return tuple(np.flatnonzero(np.isin(groups, ids[p])) for p in parts)


def rq1_metrics(score: np.ndarray, predicted: np.ndarray, threshold: float = 0.0) -> dict[str, float]:
    """The paper's RQ1 metrics with "unsafe" as the positive class (what the monitor must
    catch), plus the rate of unsafe pairs predicted safe, the risk the paper names."""
    from sklearn.metrics import accuracy_score, f1_score, mean_squared_error, roc_auc_score

    unsafe = score <= 0.0
    predicted_unsafe = predicted < threshold
    both_classes = 0 < unsafe.sum() < unsafe.size
    return {
        "accuracy": float(accuracy_score(unsafe, predicted_unsafe)),
        "f1": float(f1_score(unsafe, predicted_unsafe, zero_division=0.0)),
        "mse": float(mean_squared_error(score, predicted)),
        "roc_auc": float(roc_auc_score(unsafe, -predicted)) if both_classes else float("nan"),
        "unsafe_predicted_safe": float(np.mean(~predicted_unsafe[unsafe])) if unsafe.any() else float("nan"),
        "pairs": int(score.size),
        "unsafe_fraction": float(unsafe.mean()),
    }


@dataclass
class TrainedPredictor:
    model: Any  # torch module
    meta: dict[str, Any]

    def save(self, path: str | Path) -> Path:
        torch = _torch()
        buffer = io.BytesIO()
        meta = {**self.meta, "format": FORMAT, "format_version": FORMAT_VERSION}
        torch.save({"state_dict": self.model.state_dict(), "meta": json.dumps(meta)}, buffer)
        return write_atomic_bytes(path, buffer.getvalue())

    @classmethod
    def load(cls, path: str | Path) -> "TrainedPredictor":
        """Tensors and strings only (``weights_only=True``); anything else is an
        :class:`InputFileError`."""
        blob = read_torch(path, _EXPECTED, _REMEDY)
        try:
            meta = json.loads(blob["meta"])
        except (TypeError, KeyError, json.JSONDecodeError):
            raise InputFileError(path, "not a mortar-bench predictor", _EXPECTED, _REMEDY) from None
        if not isinstance(meta, dict) or meta.get("format", FORMAT) != FORMAT:
            raise InputFileError(path, "not a mortar-bench predictor", _EXPECTED, _REMEDY)
        if meta.pop("format_version", 1) != FORMAT_VERSION:
            raise InputFileError(path, f"written in an older predictor format, an incompatible version",
                                 _EXPECTED, _REMEDY)
        meta.pop("format", None)
        model = build_network(meta["obs_dim"] + meta["act_dim"], tuple(meta["hidden"]))
        try:
            model.load_state_dict(blob["state_dict"])
        except (KeyError, RuntimeError) as err:
            raise InputFileError(path, f"its weights do not fit its metadata ({str(err).splitlines()[0]})",
                                 _EXPECTED, _REMEDY) from None
        model.eval()
        return cls(model, meta)

    def fast(self) -> "FastPredictor":
        return FastPredictor.from_model(self.model, self.meta)


def fit_target(scores: np.ndarray, target: str) -> np.ndarray:
    """What M learns for trajectory scores ψ under ``target`` (one of :data:`TARGETS`)."""
    if target not in TARGETS:
        raise ValueError(f"unknown target {target!r}; choose one of: {', '.join(TARGETS)}")
    return scores if target == "psi" else np.where(scores > 0, 1.0, -1.0)


def repair_statistics(dataset: Dataset, spec: str, trajectories: np.ndarray, target: str = "psi") -> dict[str, Any]:
    """ψ_max = mean + 2σ of the trajectory scores; A_min/A_max = mean ∓ 2σ of the actions,
    within the recorded min/max (paper eq. 6–8). From ``trajectories`` alone (the training
    split): statistics over the test split would leak it into the repairer. For the sign
    target ψ_max is the safe label, 1: mean + 2σ of ±1 labels says nothing and falls below 0
    where most trajectories fail."""
    scores = fit_target(dataset.scores[spec][trajectories], target)
    act = dataset.act[np.isin(dataset.traj, trajectories)].astype(np.float64)
    mean, std = act.mean(axis=0), act.std(axis=0)
    return {
        "psi_mean": float(scores.mean()), "psi_std": float(scores.std()),
        "psi_max": float(scores.mean() + 2 * scores.std()) if target == "psi" else 1.0,
        "a_min": np.maximum(mean - 2 * std, act.min(axis=0)).tolist(),
        "a_max": np.minimum(mean + 2 * std, act.max(axis=0)).tolist(),
    }


def _train(x_all: np.ndarray, y_all: np.ndarray, tr: np.ndarray, va: np.ndarray, seed: int, max_epochs: int,
           patience: int, batch_size: int, lr: float, progress: bool, desc: str):
    """An MLP on rows ``tr`` of (x, y), MSE in standardised units, early stopping on ``va``."""
    torch = _torch()
    from tqdm import tqdm

    torch.manual_seed(seed)
    model = build_network(x_all.shape[1])
    x_tr = torch.from_numpy(x_all[tr])
    y_tr = torch.from_numpy(y_all[tr])
    model.in_mean.copy_(x_tr.mean(0))
    model.in_std.copy_(x_tr.std(0).clamp_min(1e-6))
    model.out_mean.copy_(y_tr.mean())
    model.out_std.copy_(y_tr.std().clamp_min(1e-6))
    x_va, y_va = torch.from_numpy(x_all[va]), torch.from_numpy(y_all[va])
    optimiser = torch.optim.Adam(model.parameters(), lr=lr)
    out_std = model.out_std.item()
    best, best_state, stale, epochs = float("inf"), None, 0, 0
    generator = torch.Generator().manual_seed(seed)
    for epoch in tqdm(range(max_epochs), desc=desc, unit="epoch", disable=not progress, leave=False):
        model.train()
        for idx in torch.randperm(len(tr), generator=generator).split(batch_size):
            optimiser.zero_grad()
            loss = torch.mean(((model(x_tr[idx]) - y_tr[idx]) / out_std) ** 2)
            loss.backward()
            optimiser.step()
        model.eval()
        with torch.no_grad():
            val = torch.mean((model(x_va) - y_va) ** 2).item()
        epochs = epoch + 1
        if val < best - 1e-9:
            best, stale = val, 0
            best_state = {k: v.clone() for k, v in model.state_dict().items()}
        else:
            stale += 1
            if stale >= patience:
                break
    model.load_state_dict(best_state)
    model.eval()
    return model, best, epochs


def _predict(model, x: np.ndarray) -> np.ndarray:
    torch = _torch()
    with torch.no_grad():
        return model(torch.from_numpy(x)).numpy().astype(np.float64)


def fit(dataset: Dataset, spec: str = "standard", seed: int = 0, max_epochs: int = 200, patience: int = 10,
        batch_size: int = 1024, lr: float = 1e-3, progress: bool = False, diagnostics: bool = True,
        target: str = "psi", obs_scaling: str = "standard") -> TrainedPredictor:
    """Train M on the train split with early stopping on validation MSE; report RQ1 metrics
    on the test split, and with ``diagnostics`` (for datasets of the suite's tasks) the
    trivial baselines, a state-only model and the undecided pairs beside them
    (:mod:`mortar_bench.mortar.diagnostics`). The defaults are the paper's M; ``target="sign"``
    with ``obs_scaling="rank"`` is the sign fit (docs/mortar.md: what closes RQ1's gap on
    cube_stack strict). Its metrics are against its own target, whose sign is ψ's."""
    if obs_scaling not in OBS_SCALINGS:
        raise ValueError(f"unknown observation scaling {obs_scaling!r}; choose one of: {', '.join(OBS_SCALINGS)}")
    fit_target(np.zeros(1), target)  # refuses an unknown target before any work
    train_t, val_t, test_t = split_trajectories(dataset.n_trajectories, seed, dataset.meta.get("groups"))
    scores = dataset.scores[spec]
    train_scores = scores[train_t]
    if np.all(train_scores > 0):
        raise LabelBalanceError(f"every training trajectory satisfies the {spec} spec: raise the noise (--noise)")
    if np.all(train_scores <= 0):
        raise LabelBalanceError(f"no training trajectory satisfies the {spec} spec: lower the noise (--noise)")
    if not (len(val_t) and len(test_t)):
        unit = "base episodes" if dataset.meta.get("groups") is not None else "trajectories"
        raise SplitError(f"too few {unit} for a 7:1:2 train/validation/test split "
                         f"({len(train_t)}/{len(val_t)}/{len(test_t)}); collect at least 10")

    def rows(trajs: np.ndarray) -> np.ndarray:
        return np.flatnonzero(np.isin(dataset.traj, trajs))

    tr, va, te = rows(train_t), rows(val_t), rows(test_t)
    knots = rank_knots(dataset.obs[tr]) if obs_scaling == "rank" else None
    obs = dataset.obs if knots is None else RankScaling(knots)(dataset.obs)
    x_all = np.concatenate([obs, dataset.act], axis=1).astype(np.float32)
    y_all = fit_target(dataset.labels(spec), target).astype(np.float32)
    settings = (seed, max_epochs, patience, batch_size, lr, progress)
    model, best, epochs = _train(x_all, y_all, tr, va, *settings, desc=f"fit {spec}")
    predicted = _predict(model, x_all[te])
    y_te = y_all[te].astype(np.float64)
    metrics = rq1_metrics(y_te, predicted)
    meta = {
        "spec": spec, "task": dataset.meta.get("task"), "backend": dataset.meta.get("backend"),
        "policy": dataset.meta.get("policy"), "policy_id": dataset.meta.get("policy_id"),
        "sigma": dataset.meta.get("sigma"), "obs_dim": int(dataset.obs.shape[1]), "act_dim": int(dataset.act.shape[1]),
        "hidden": list(HIDDEN), "seed": seed, "epochs": epochs, "best_val_mse": best,
        "split_trajectories": [len(train_t), len(val_t), len(test_t)], "test_metrics": metrics,
        "target": target, "obs_scaling": obs_scaling, **repair_statistics(dataset, spec, train_t, target),
    }
    if knots is not None:
        meta["obs_rank_knots"] = knots.tolist()
    trained = TrainedPredictor(model, meta)
    if diagnostics and dataset.meta.get("task") in TASKS:
        obs_dim = int(dataset.obs.shape[1])
        state_model = _train(np.ascontiguousarray(x_all[:, :obs_dim]), y_all, tr, va, *settings, desc=f"fit {spec} M(s)")[0]
        state_only = _predict(state_model, np.ascontiguousarray(x_all[te, :obs_dim]))
        meta["rq1"] = rq1_diagnostics(get_task(dataset.meta["task"]), spec, dataset.obs[te], dataset.act[te], y_te,
                                      predicted, state_only, float(np.mean(y_all[tr] <= 0)), trained.fast())
    return trained


def rq1_diagnostics(task, spec: str, obs: np.ndarray, act: np.ndarray, score: np.ndarray, model: np.ndarray,
                    state_only: np.ndarray, train_unsafe_fraction: float, fast: "FastPredictor") -> dict[str, Any]:
    """Every predictor's metrics on all test pairs and on the undecided ones, side by side."""
    from mortar_bench.mortar.diagnostics import (baseline_scores, bim_step_sensitivity, decided, degenerate)
    from mortar_bench.mortar.repair import EPSILON

    predictors = {"model": model, "state_only": state_only, **baseline_scores(task, spec, obs, train_unsafe_fraction)}
    undecided = ~decided(task, spec, obs)
    return {
        "all": {name: rq1_metrics(score, values) for name, values in predictors.items()},
        "undecided": ({name: rq1_metrics(score[undecided], values[undecided]) for name, values in predictors.items()}
                      if undecided.any() else {}),
        "undecided_fraction": float(undecided.mean()),
        "degenerate": degenerate(score <= 0),
        "bim_step": bim_step_sensitivity(fast, obs, act, EPSILON),
    }


class FastPredictor:
    """The trained MLP in numpy (float64), for one pair per control step and for batches.

    Keeps the first layer split into its observation and action parts, because repair
    only moves the action: the observation's contribution is computed once per step. It
    takes raw observations; a rank-scaled predictor's knots travel in its meta and are
    applied here, so every repairer treats both kinds alike."""

    def __init__(self, layers: list[tuple[np.ndarray, np.ndarray]], in_mean: np.ndarray, in_std: np.ndarray,
                 out_mean: float, out_std: float, meta: dict[str, Any]) -> None:
        self.meta = meta
        self.obs_dim, self.act_dim = int(meta["obs_dim"]), int(meta["act_dim"])
        knots = meta.get("obs_rank_knots")
        self.rank_scaling = None if knots is None else RankScaling(knots)
        (w1, b1), *hidden, (w_out, b_out) = layers
        scale = 1.0 / in_std
        # fold input normalisation into the first layer: W1 ((x - m) / s) = (W1 / s) x - (W1 / s) m
        w1 = w1 * scale
        self.w1_obs, self.w1_act = w1[:, : self.obs_dim].copy(), w1[:, self.obs_dim:].copy()
        self.b1 = b1 - w1 @ in_mean
        self.hidden = hidden
        self.w_out = w_out[0] * out_std
        self.b_out = float(b_out[0] * out_std + out_mean)
        # float32, pre-transposed copies for throughput on large batches (about 2.5x faster)
        f32 = np.float32
        self._batch_layers = [(self.w1_obs.T.astype(f32), self.w1_act.T.astype(f32), self.b1.astype(f32))]
        self._batch_hidden = [(w.T.astype(f32).copy(), b.astype(f32)) for w, b in hidden]
        self._batch_out = self.w_out.astype(f32)

    @classmethod
    def from_model(cls, model, meta: dict[str, Any]) -> "FastPredictor":
        linears = [m for m in model.net if hasattr(m, "weight")]
        layers = [(m.weight.detach().double().numpy(), m.bias.detach().double().numpy()) for m in linears]
        return cls(layers, model.in_mean.double().numpy(), model.in_std.double().numpy(),
                   float(model.out_mean), float(model.out_std), meta)

    def check(self, obs: np.ndarray, act: np.ndarray) -> None:
        if obs.shape[-1:] != (self.obs_dim,) or act.shape[-1:] != (self.act_dim,):
            raise ValueError(
                f"predictor for {self.meta.get('task')} on {self.meta.get('backend')} expects obs ({self.obs_dim},) "
                f"and action ({self.act_dim},), got obs {obs.shape} and action {act.shape}"
            )

    def scale_obs(self, obs: np.ndarray) -> np.ndarray:
        """The observation as the network's first layer reads it (rank-scaled or unchanged)."""
        return obs if self.rank_scaling is None else self.rank_scaling(obs)

    def obs_term(self, obs: np.ndarray) -> np.ndarray:
        """First-layer pre-activation contributed by the observation (and bias)."""
        obs = self.scale_obs(obs)
        return obs @ self.w1_obs.T + self.b1 if obs.ndim == 2 else self.w1_obs @ obs + self.b1

    def forward(self, obs_term: np.ndarray, act: np.ndarray) -> tuple[float | np.ndarray, list[np.ndarray]]:
        """ψ and the pre-activations (for :meth:`action_gradient`); works on one pair or a batch."""
        pre = obs_term + (act @ self.w1_act.T if act.ndim == 2 else self.w1_act @ act)
        cache = [pre]
        h = np.maximum(pre, 0.0)
        for w, b in self.hidden:
            pre = h @ w.T + b if h.ndim == 2 else w @ h + b
            cache.append(pre)
            h = np.maximum(pre, 0.0)
        return h @ self.w_out + self.b_out, cache

    def action_gradient(self, cache: list[np.ndarray]) -> np.ndarray:
        """dψ/da from the cached pre-activations (ReLU network: a masked chain of matrices)."""
        grad = self.w_out * (cache[-1] > 0)
        for (w, _), pre in zip(reversed(self.hidden), reversed(cache[:-1])):
            grad = (grad @ w) * (pre > 0)
        return grad @ self.w1_act

    def predict(self, obs: np.ndarray, act: np.ndarray) -> float | np.ndarray:
        """ψ for one pair (1-D inputs, float64) or a batch (2-D inputs, float32 arithmetic:
        equal to the one-pair values to ~1e-6 relative)."""
        obs, act = np.asarray(obs), np.asarray(act)
        self.check(obs, act)
        if obs.ndim == 1:
            return self.forward(self.obs_term(obs.astype(np.float64)), act.astype(np.float64))[0]
        (w_obs, w_act, b1), = self._batch_layers
        h = self.scale_obs(obs).astype(np.float32, copy=False) @ w_obs
        h += act.astype(np.float32, copy=False) @ w_act
        h += b1
        np.maximum(h, 0.0, out=h)
        for w, b in self._batch_hidden:
            h = h @ w
            h += b
            np.maximum(h, 0.0, out=h)
        return (h @ self._batch_out).astype(np.float64) + self.b_out
