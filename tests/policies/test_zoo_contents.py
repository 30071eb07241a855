"""Every policy the zoo ships: its files match the manifest, it loads, and a rerun of the
first evaluation episodes reproduces the recorded robustness exactly (both backends are
bit-wise deterministic, see the conformance suite)."""
import pytest

import mortar_bench
from mortar_bench.policies import zoo
from mortar_bench.rollout import run_episodes

ROWS = zoo.manifest()
REPLAYED = 5


@pytest.mark.parametrize("row", ROWS, ids=[zoo.zoo_name(r["backend"], r["task"], r["algo"]) for r in ROWS])
def test_zoo_policy_is_verified_and_reproduces_its_evaluation(row):
    assert (zoo.ZOO / row["file"]).stat().st_size < 5_000_000
    policy = zoo.load_zoo_policy(row["backend"], row["task"], row["algo"])
    env = mortar_bench.make(row["task"], backend=row["backend"])
    episodes = run_episodes(env, policy, REPLAYED, seed=row["eval_seeds"][0])
    for spec, recorded in row["eval_robustness"].items():
        assert [e.robustness[spec] for e in episodes] == recorded[:REPLAYED]
    successes = [v > 0 for v in row["eval_robustness"]["standard"]]
    assert sum(successes) / len(successes) == row["success_standard"]
