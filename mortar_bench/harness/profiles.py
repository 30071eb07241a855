"""How big a cell is. ``smoke`` runs the pipeline end to end in seconds; ``quick`` is the README's main command (one backend × task on 2 cores
in minutes, including collection and fitting); ``standard`` is the committed grid's size;
``paper`` is the paper's data scale (5000 noisy trajectories per task and policy, §4.2)
with 200 evaluation episodes, as the paper does not say how many it ran."""
from __future__ import annotations

from dataclasses import asdict, dataclass

from mortar_bench.tasks import UnknownNameError


@dataclass(frozen=True)
class Profile:
    name: str
    trajectories: int  # noisy trajectories in the dataset
    pilot: int  # trajectories per probe of the noise search
    episodes: int  # evaluation episodes per method
    max_epochs: int  # of the predictor and the safety layer (early stopping decides before)
    validation: int  # episodes per candidate setting of methods tuned on validation seeds (mortar+)
    branch_episodes: int  # base episodes of the counterfactual dataset (mortar-cf), each with its branches

    def as_dict(self) -> dict:
        return asdict(self)


PROFILES: dict[str, Profile] = {p.name: p for p in (
    # checks the whole pipeline in seconds (tests, CI, a new backend); its numbers mean nothing
    Profile("smoke", trajectories=24, pilot=10, episodes=8, max_epochs=5, validation=4, branch_episodes=10),
    Profile("quick", trajectories=200, pilot=30, episodes=100, max_epochs=100, validation=30, branch_episodes=40),
    Profile("standard", trajectories=600, pilot=100, episodes=100, max_epochs=200, validation=50, branch_episodes=150),
    Profile("paper", trajectories=5000, pilot=100, episodes=200, max_epochs=200, validation=100, branch_episodes=300),
)}


def get_profile(name: str) -> Profile:
    if name not in PROFILES:
        raise UnknownNameError(f"unknown profile {name!r}; choose one of: {', '.join(PROFILES)}")
    return PROFILES[name]
