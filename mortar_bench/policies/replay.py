"""Does a rerun reproduce recorded episodes? Within a tolerance measured across machines.

On one machine and build both simulators repeat bit for bit. Across CPUs they do not:
replaying all 100 evaluation episodes of the 20 zoo rows on a second x86-64 machine (the
rows were recorded on another), PyBullet matched exactly; on MuJoCo 0–4 episodes of 100
per row differed by more than 1e-6 in robustness (most agree to ~1e-9), by at most 0.021,
and one row's strict success moved by one episode (0.77 → 0.78). So a replay agrees if
almost every episode agrees to :data:`EPISODE_ATOL` and only a few flip their outcome; a
different policy or changed physics moves nearly every episode by far more.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

#: per-episode agreement: cross-CPU differences are ~1e-9 except in the few episodes that diverge
EPISODE_ATOL = 1e-6
#: share of episodes allowed to diverge: the worst row measured 4 of 100, and a 10-episode
#: replay of a row with a 4 % rate exceeds 2 of 10 with probability 0.6 %
MAX_DIVERGED_FRACTION = 0.2
#: share of episodes whose success may flip (at least one): measured at most 1 of 100
MAX_FLIPPED_FRACTION = 0.02


@dataclass(frozen=True)
class ReplayCheck:
    episodes: int
    diverged: int  # episodes differing by more than EPISODE_ATOL
    flipped: int  # episodes whose success (robustness > 0) differs
    max_difference: float
    success_recorded: float
    success_replayed: float

    @property
    def agrees(self) -> bool:
        return (self.diverged <= math.floor(MAX_DIVERGED_FRACTION * self.episodes)
                and self.flipped <= max(1, math.floor(MAX_FLIPPED_FRACTION * self.episodes)))

    def describe(self) -> str:
        return (f"{self.diverged} of {self.episodes} episodes differ by more than {EPISODE_ATOL:g} (at most "
                f"{MAX_DIVERGED_FRACTION:.0%} may), {self.flipped} flip their outcome, largest difference "
                f"{self.max_difference:.3g}; success {self.success_recorded:.2f} recorded, "
                f"{self.success_replayed:.2f} replayed")


def compare_replay(recorded: Sequence[float], replayed: Sequence[float]) -> ReplayCheck:
    """Compare per-episode robustness of a replay with the recorded values, episode by episode."""
    a, b = np.asarray(recorded, float), np.asarray(replayed, float)
    if a.shape != b.shape or a.ndim != 1 or a.size == 0:
        raise ValueError(f"need two equally long, non-empty series, got {a.shape} and {b.shape}")
    with np.errstate(invalid="ignore"):  # -inf - -inf: both ended in a simulation error
        difference = np.where(a == b, 0.0, np.abs(a - b))
    return ReplayCheck(
        episodes=int(a.size), diverged=int(np.sum(difference > EPISODE_ATOL)),
        flipped=int(np.sum((a > 0) != (b > 0))), max_difference=float(difference.max()),
        success_recorded=float(np.mean(a > 0)), success_replayed=float(np.mean(b > 0)),
    )
