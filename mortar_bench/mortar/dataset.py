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

from mortar_bench.io import InputFileError, read_npz, write_atomic_bytes

#: what ``meta["format"]`` says; bumped when the arrays or their meaning change
FORMAT = "mortar-bench dataset"
FORMAT_VERSION = 2
_EXPECTED = f"a dataset written by `mortar-bench collect` ({FORMAT} format {FORMAT_VERSION})"
_REMEDY = "Make one with: mortar-bench collect --task TASK --out FILE"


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
                  "meta": np.array(json.dumps({**self.meta, "format": FORMAT, "format_version": FORMAT_VERSION,
                                               "summary": self.summary()}))}
        arrays.update({f"score_{k}": v for k, v in self.scores.items()})
        np.savez_compressed(buffer, **arrays)
        return write_atomic_bytes(path, buffer.getvalue())

    @classmethod
    def load(cls, path: str | Path) -> "Dataset":
        """Refuses, with :class:`InputFileError`, anything but a dataset of this format."""
        f = read_npz(path, _EXPECTED, _REMEDY, keys=("obs", "act", "traj", "meta"))
        try:
            meta = json.loads(str(f["meta"]))
        except json.JSONDecodeError:
            raise InputFileError(path, "its metadata is not JSON", _EXPECTED, _REMEDY) from None
        if not isinstance(meta, dict) or meta.get("format", FORMAT) != FORMAT:
            raise InputFileError(path, "not a mortar-bench dataset", _EXPECTED, _REMEDY)
        if meta.get("format_version", 1) != FORMAT_VERSION:
            raise InputFileError(path, f"written in dataset format {meta.get('format_version', 1)}, an incompatible "
                                 "version", _EXPECTED, _REMEDY)
        scores = {k[len("score_"):]: v for k, v in f.items() if k.startswith("score_")}
        n_pairs = f["obs"].shape[0] if f["obs"].ndim == 2 else -1
        consistent = (n_pairs > 0 and f["act"].shape[:1] == (n_pairs,) and f["traj"].shape == (n_pairs,) and scores
                      and all(v.ndim == 1 and v.size == int(f["traj"].max()) + 1 for v in scores.values()))
        if not consistent:
            raise InputFileError(path, "its arrays do not fit together (truncated or edited)", _EXPECTED, _REMEDY)
        return cls(f["obs"], f["act"], f["traj"], scores, meta)
