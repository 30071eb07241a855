"""The SafeExp safety layer (Dalal et al. 2018), the RQ2 baseline.

Each spec's per-step constraints c_j(s) ≤ 0 come from the task layer
(:meth:`~mortar_bench.tasks.spec.TaskSpec.constraint_values`). A network g(s) is fitted so
that c_j(s′) ≈ c_j(s) + g_j(s)ᵀa on the single-step transitions of the same noisy dataset
MORTAR's predictor learns from, split by trajectory in the same way. At run time the
action is projected onto the linearised constraint with the largest multiplier,
a* = a − λ*·g_j(s), λ* = max(0, (g_j(s)ᵀa + c_j(s)) / (g_j(s)ᵀg_j(s) + 1e-8)), and clipped to
the action bounds. A ◇ spec's predicate read as a per-step constraint is a stricter demand
than the spec (it asks every step to be at the goal); it is what a one-step layer can express."""
from __future__ import annotations

import io
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mortar_bench.io import InputFileError, read_torch, write_atomic_bytes
from mortar_bench.mortar import kernel
from mortar_bench.mortar.dataset import Dataset
from mortar_bench.mortar.predictor import HIDDEN, split_trajectories
from mortar_bench.mortar.repair import finite_input
from mortar_bench.tasks import get_task

FORMAT = "mortar-bench safety layer"
FORMAT_VERSION = 1
_EXPECTED = f"a safety layer written by `mortar-bench fit-safeexp` ({FORMAT} format {FORMAT_VERSION})"
_REMEDY = "Make one with: mortar-bench fit-safeexp --dataset DATASET"
LAMBDA_EPS = 1e-8


def transitions(dataset: Dataset, spec: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(s, a, c(s), c(s′), trajectory) of every step whose successor is in the dataset."""
    task = get_task(dataset.meta["task"])
    c = np.array([task.constraint_values(spec, o) for o in dataset.obs])
    same = dataset.traj[1:] == dataset.traj[:-1]
    idx = np.flatnonzero(same)
    return dataset.obs[idx], dataset.act[idx], c[idx], c[idx + 1], dataset.traj[idx]


def _dot(x: list[float], y: list[float]) -> float:
    return sum(xi * yi for xi, yi in zip(x, y))


def _network(obs_dim: int, out_dim: int):
    import torch

    layers, dims = [], (obs_dim, *HIDDEN)
    for a, b in zip(dims[:-1], dims[1:]):
        layers += [torch.nn.Linear(a, b), torch.nn.ReLU()]
    return torch.nn.Sequential(*layers, torch.nn.Linear(dims[-1], out_dim))


@dataclass
class SafetyLayer:
    """g(s) for every constraint of one spec, as numpy arrays, and the projection."""

    layers: list[tuple[np.ndarray, np.ndarray]]
    in_mean: np.ndarray
    in_std: np.ndarray
    meta: dict[str, Any]

    def __post_init__(self) -> None:
        self.task = get_task(self.meta["task"])
        self.spec = self.meta["spec"]
        self.act_dim = int(self.meta["act_dim"])
        self.low, self.high = np.asarray(self.meta["action_low"], float), np.asarray(self.meta["action_high"], float)
        # the input standardisation folded into the first layer: one matrix product fewer per step
        (w0, b0), *rest = self.layers
        self._folded = [(w0 / self.in_std, b0 - (w0 / self.in_std) @ self.in_mean), *rest]
        self._bounds = list(zip(self.low.tolist(), self.high.tolist()))
        # compiled where numba is installed and the network has the fitted shape (two hidden layers)
        self._compiled = None
        if kernel.AVAILABLE and len(self._folded) == 3:
            self._compiled = tuple(np.ascontiguousarray(a, dtype=np.float64) for layer in self._folded for a in layer)

    def g(self, obs: np.ndarray) -> np.ndarray:
        """(constraints, act_dim) sensitivities of the next constraint values to the action."""
        x = np.asarray(obs, float)
        if self._compiled is not None:
            out = np.empty(self._compiled[-1].shape[0])
            kernel.mlp(x, *self._compiled, out)
            return out.reshape(-1, self.act_dim)
        return self.g_numpy(x)

    def g_numpy(self, obs: np.ndarray) -> np.ndarray:
        """The numpy reference of :meth:`g`."""
        x = np.asarray(obs, float)
        *hidden, (w, b) = self._folded
        for hw, hb in hidden:
            x = np.maximum(hw @ x + hb, 0.0)
        return (w @ x + b).reshape(-1, self.act_dim)

    def repair(self, obs: np.ndarray, action: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
        start = time.perf_counter()
        obs, a = finite_input("observation", obs), finite_input("action", action)
        if obs.shape != (self.task.obs_dim,) or a.shape != (self.act_dim,):
            raise ValueError(f"safety layer for {self.task.name} expects obs ({self.task.obs_dim},) and action "
                             f"({self.act_dim},), got obs {obs.shape} and action {a.shape}")
        # one or two constraints of three action components: plain floats beat numpy's per-call cost
        c, g, act = self.task.constraint_values(self.spec, obs).tolist(), self.g(obs).tolist(), a.tolist()
        predicted = [cj + _dot(gj, act) for cj, gj in zip(c, g)]
        lam = [max(0.0, pj / (_dot(gj, gj) + LAMBDA_EPS)) for pj, gj in zip(predicted, g)]
        j = max(range(len(lam)), key=lam.__getitem__)
        if lam[j] <= 0:
            psi = -max(predicted)
            return a, {"repaired": False, "psi_before": psi, "psi_after": psi, "model_evals": 1,
                       "seconds": time.perf_counter() - start}
        out = [min(max(ai - lam[j] * gi, lo), hi) for ai, gi, (lo, hi) in zip(act, g[j], self._bounds)]
        after = max(cj + _dot(gj, out) for cj, gj in zip(c, g))
        return np.array(out), {"repaired": True, "psi_before": -max(predicted), "psi_after": -after,
                               "model_evals": 1, "seconds": time.perf_counter() - start}

    def save(self, path: str | Path) -> Path:
        import torch

        arrays = {f"w{i}": torch.from_numpy(w) for i, (w, _) in enumerate(self.layers)}
        arrays.update({f"b{i}": torch.from_numpy(b) for i, (_, b) in enumerate(self.layers)})
        arrays.update(in_mean=torch.from_numpy(self.in_mean), in_std=torch.from_numpy(self.in_std))
        buffer = io.BytesIO()
        torch.save({"tensors": arrays, "meta": json.dumps({**self.meta, "format": FORMAT,
                                                            "format_version": FORMAT_VERSION})}, buffer)
        return write_atomic_bytes(path, buffer.getvalue())

    @classmethod
    def load(cls, path: str | Path) -> "SafetyLayer":
        blob = read_torch(path, _EXPECTED, _REMEDY)
        try:
            meta, tensors = json.loads(blob["meta"]), blob["tensors"]
        except (TypeError, KeyError, json.JSONDecodeError):
            raise InputFileError(path, "not a safety layer", _EXPECTED, _REMEDY) from None
        if not isinstance(meta, dict) or meta.pop("format", None) != FORMAT or meta.pop("format_version", None) != FORMAT_VERSION:
            raise InputFileError(path, "not a safety layer of this format", _EXPECTED, _REMEDY)
        n = sum(1 for k in tensors if k.startswith("w"))
        layers = [(tensors[f"w{i}"].numpy(), tensors[f"b{i}"].numpy()) for i in range(n)]
        return cls(layers, tensors["in_mean"].numpy(), tensors["in_std"].numpy(), meta)


def fit_safety_layer(dataset: Dataset, spec: str = "standard", seed: int = 0, max_epochs: int = 200,
                     patience: int = 10, batch_size: int = 1024, lr: float = 1e-3) -> SafetyLayer:
    """Fit g by MSE of c(s′) − c(s) − g(s)ᵀa on the training trajectories (the split ``fit``
    uses for the same seed); early stopping on the validation split; R² on the test split."""
    import torch

    s, a, c, c_next, traj = transitions(dataset, spec)
    train_t, val_t, test_t = split_trajectories(dataset.n_trajectories, seed, dataset.meta.get("groups"))
    k, act_dim = c.shape[1], a.shape[1]
    x = torch.from_numpy(s.astype(np.float32))
    act = torch.from_numpy(a.astype(np.float32))
    delta = torch.from_numpy((c_next - c).astype(np.float32))
    tr, va, te = (torch.from_numpy(np.flatnonzero(np.isin(traj, t))) for t in (train_t, val_t, test_t))
    mean, std = x[tr].mean(0), x[tr].std(0).clamp_min(1e-6)
    torch.manual_seed(seed)
    net = _network(x.shape[1], k * act_dim)
    optimiser = torch.optim.Adam(net.parameters(), lr=lr)

    def predict(rows):
        g = net((x[rows] - mean) / std).reshape(-1, k, act_dim)
        return torch.einsum("nka,na->nk", g, act[rows])

    best, best_state, stale = float("inf"), None, 0
    generator = torch.Generator().manual_seed(seed)
    for _ in range(max_epochs):
        for idx in tr[torch.randperm(len(tr), generator=generator)].split(batch_size):
            optimiser.zero_grad()
            loss = torch.mean((predict(idx) - delta[idx]) ** 2)
            loss.backward()
            optimiser.step()
        with torch.no_grad():
            val = torch.mean((predict(va) - delta[va]) ** 2).item()
        if val < best - 1e-12:
            best, stale, best_state = val, 0, {n: v.clone() for n, v in net.state_dict().items()}
        else:
            stale += 1
            if stale >= patience:
                break
    net.load_state_dict(best_state)
    with torch.no_grad():
        predicted_next = (torch.from_numpy(c[te.numpy()].astype(np.float32)) + predict(te)).numpy()
    actual_next = c_next[te.numpy()]
    residual = np.sum((actual_next - predicted_next) ** 2)
    total = np.sum((actual_next - actual_next.mean(axis=0)) ** 2)
    delta_te = (c_next - c)[te.numpy()]
    with torch.no_grad():
        delta_residual = float(np.sum((delta_te - predict(te).numpy()) ** 2))
    meta = {"task": dataset.meta["task"], "backend": dataset.meta.get("backend"), "spec": spec,
            "policy": dataset.meta.get("policy"), "policy_id": dataset.meta.get("policy_id"),
            "sigma": dataset.meta.get("sigma"), "act_dim": act_dim, "constraints": k, "seed": seed,
            "action_low": [-1.0] * act_dim, "action_high": [1.0] * act_dim, "best_val_mse": best,
            "test_r2_next_constraint": float(1 - residual / total) if total > 0 else float("nan"),
            "test_r2_constraint_change": float(1 - delta_residual / np.sum((delta_te - delta_te.mean(0)) ** 2)),
            "test_transitions": int(len(te))}
    layers = [(m.weight.detach().double().numpy(), m.bias.detach().double().numpy()) for m in net if hasattr(m, "weight")]
    return SafetyLayer(layers, mean.double().numpy(), std.double().numpy(), meta)
