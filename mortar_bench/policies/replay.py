"""Does a rerun reproduce recorded episodes? Within a tolerance measured across machines.

On one machine and build every simulator repeats bit for bit. Across CPUs they do not, and how
far they drift depends on the backend. The zoo's evaluation episodes were recorded on an Intel
Xeon; replaying all 100 of each row elsewhere (``mortar-bench rollout --policy zoo:ALGO
--episodes 100 --seed 0``) measured:

- PyBullet (a second x86-64 machine): every episode matched exactly.
- MuJoCo (the same machine): most episodes agreed to ~1e-9; 0–4 of 100 per row differed by more
  than 1e-6, by at most 0.021, and one row's strict success moved by one episode (0.77 → 0.78).
- robosuite (an AMD EPYC, 2026-12-17): cube_stack and peg_in_hole agreed to 1e-5, but on the
  other tasks the operational-space controller amplifies rounding (`mortar-bench zoo --replay
  robosuite`): ball_balance PPO, which diverges chaotically, had 26 of 100 episodes beyond 1e-3
  (by up to 0.11), every other row at most 2, and one outcome of 1,600 flipped.

So a replay agrees if most episodes agree to the backend's per-episode tolerance and few flip
their outcome. Another policy for the same task moves nearly every episode by far more: the zoo's
PPO and TRPO rows differ by more than 1e-3 in 74–99 of 100 episodes on robosuite.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np


@dataclass(frozen=True)
class ReplayTolerance:
    episode_atol: float  # an episode agrees if its robustness is this close to the recorded one
    max_diverged_fraction: float  # share of episodes that may disagree
    max_flipped_fraction: float  # share of episodes whose success may flip (at least one may)


#: PyBullet and MuJoCo: cross-CPU differences are ~1e-9 except in the few episodes that diverge.
#: The worst row had 4 % divergent episodes; a 10-episode replay of it exceeds 2 of 10 with
#: probability 0.6 %. Flips: at most 1 of 100 measured.
PHYSICS_TOLERANCE = ReplayTolerance(episode_atol=1e-6, max_diverged_fraction=0.2, max_flipped_fraction=0.02)
#: robosuite: the worst row had 26 % of episodes beyond 1e-3; a 10-episode replay of it exceeds
#: 5 of 10 with probability 2.4 %. Another policy for the task (74–99 % beyond 1e-3) stays within
#: 5 of 10 with probability at most 9 % (at 74 %); measured: 9 or 10 of the first 10 on every task.
ROBOSUITE_TOLERANCE = ReplayTolerance(episode_atol=1e-3, max_diverged_fraction=0.5, max_flipped_fraction=0.02)
_BY_BACKEND = {"robosuite": ROBOSUITE_TOLERANCE}


def tolerance_for(backend: str) -> ReplayTolerance:
    """The measured cross-machine tolerance of a backend; a plug-in backend gets the physics one."""
    return _BY_BACKEND.get(backend, PHYSICS_TOLERANCE)


@dataclass(frozen=True)
class ReplayCheck:
    episodes: int
    diverged: int  # episodes differing by more than the tolerance's episode_atol
    flipped: int  # episodes whose success (robustness > 0) differs
    max_difference: float
    success_recorded: float
    success_replayed: float
    tolerance: ReplayTolerance

    @property
    def agrees(self) -> bool:
        return (self.diverged <= math.floor(self.tolerance.max_diverged_fraction * self.episodes)
                and self.flipped <= max(1, math.floor(self.tolerance.max_flipped_fraction * self.episodes)))

    def describe(self) -> str:
        return (f"{self.diverged} of {self.episodes} episodes differ by more than {self.tolerance.episode_atol:g} "
                f"(at most {self.tolerance.max_diverged_fraction:.0%} may), {self.flipped} flip their outcome, "
                f"largest difference {self.max_difference:.3g}; success {self.success_recorded:.2f} recorded, "
                f"{self.success_replayed:.2f} replayed")


def compare_replay(recorded: Sequence[float], replayed: Sequence[float],
                   tolerance: ReplayTolerance = PHYSICS_TOLERANCE) -> ReplayCheck:
    """Compare per-episode robustness of a replay with the recorded values, episode by episode."""
    a, b = np.asarray(recorded, float), np.asarray(replayed, float)
    if a.shape != b.shape or a.ndim != 1 or a.size == 0:
        raise ValueError(f"need two equally long, non-empty series, got {a.shape} and {b.shape}")
    with np.errstate(invalid="ignore"):  # -inf - -inf: both ended in a simulation error
        difference = np.where(a == b, 0.0, np.abs(a - b))
    return ReplayCheck(
        episodes=int(a.size), diverged=int(np.sum(difference > tolerance.episode_atol)),
        flipped=int(np.sum((a > 0) != (b > 0))), max_difference=float(difference.max()),
        success_recorded=float(np.mean(a > 0)), success_replayed=float(np.mean(b > 0)), tolerance=tolerance,
    )
