"""State-action pairs labelled with their trajectory's STL robustness (paper §3.2.1).

Stored as a plain ``.npz`` (loaded with ``allow_pickle=False``, so a dataset file can
never run code) with its metadata as a JSON string inside."""
from __future__ import annotations

import io
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mortar_bench.io import write_atomic_bytes


@dataclass
class Dataset:
    """``obs[i], act[i]`` belong to trajectory ``traj[i]``; ``scores[spec][k]`` is the
    robustness of trajectory ``k`` under ``spec``, and labels every pair of it."""

    obs: np.ndarray  # (pairs, obs_dim) float32
    act: np.ndarray  # (pairs, act_dim) float32
    traj: np.ndarray  # (pairs,) int32
    scores: dict[str, np.ndarray]  # spec -> (trajectories,) float64
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def n_trajectories(self) -> int:
        return int(next(iter(self.scores.values())).shape[0])

    def labels(self, spec: str) -> np.ndarray:
        """Per-pair label: the score of the pair's trajectory."""
        if spec not in self.scores:
            raise KeyError(f"dataset has no {spec!r} scores; it has: {', '.join(self.scores)}")
        return self.scores[spec][self.traj]

    def summary(self) -> dict[str, Any]:
        out: dict[str, Any] = {"trajectories": self.n_trajectories, "pairs": int(self.obs.shape[0])}
        for spec, s in self.scores.items():
            finite = s[np.isfinite(s)]
            out[spec] = {"success_rate": float(np.mean(s > 0)), "score_mean": float(finite.mean()),
                         "score_std": float(finite.std()), "sim_errors": int(np.sum(~np.isfinite(s)))}
        return out

    def save(self, path: str | Path) -> Path:
        buffer = io.BytesIO()
        arrays = {"obs": self.obs, "act": self.act, "traj": self.traj,
                  "meta": np.array(json.dumps({**self.meta, "summary": self.summary()}))}
        arrays.update({f"score_{k}": v for k, v in self.scores.items()})
        np.savez_compressed(buffer, **arrays)
        return write_atomic_bytes(path, buffer.getvalue())

    @classmethod
    def load(cls, path: str | Path) -> "Dataset":
        with np.load(path, allow_pickle=False) as f:
            scores = {k[len("score_"):]: f[k] for k in f.files if k.startswith("score_")}
            return cls(f["obs"], f["act"], f["traj"], scores, json.loads(str(f["meta"])))
