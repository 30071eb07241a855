"""Counterfactual branches: exact restores, labels that depend on the branch's action, and
splits that keep a base episode's branches together."""
import numpy as np
import pytest

from mortar_bench.env import MortarEnv
from mortar_bench.mortar.branches import BranchPlan, branch_episodes, branch_label_statistics, collect_branches
from mortar_bench.mortar.predictor import split_trajectories
from mortar_bench.policies import make_policy
from mortar_bench.rollout import Episode, run_episode

pytest.importorskip("mujoco")



def test_noise_free_branches_replay_the_base_episode(env):
    """σ = 0: every branch is the policy alone from a restored state, so it must end exactly
    where the base episode ended, and the base must be the plain episode of that seed."""
    policy = make_policy("scripted", env.task)
    episodes = branch_episodes(env, policy, 7, BranchPlan(points=3, actions=2, sigma=0.0), np.random.default_rng(0))
    plain = run_episode(env, policy, 7)
    base, branches = episodes[0], episodes[1:]
    assert 0 < len(branches) <= 6 and len(branches) % 2 == 0 and base.robustness == plain.robustness
    for b in branches:
        assert b.robustness == base.robustness
        np.testing.assert_array_equal(b.obs[0], base.obs[base.steps - b.steps])  # it starts at its branch step
        assert b.start == base.steps - b.steps and base.start == 0


@pytest.mark.parametrize("task, algo", [("point_reach", "trpo"), ("ball_balance", "trpo")])
def test_branches_start_undecided_and_their_labels_depend_on_the_action(task, algo):
    """Branch points are states whose outcome is still open (on point_reach, before the goal
    is reached: later, every branch would inherit the base's ◇), and from them different
    actions end differently."""
    from mortar_bench.mortar.diagnostics import decided

    env = MortarEnv(task, backend="mujoco")
    policy = make_policy(f"zoo:{algo}", env.task, backend="mujoco")
    episodes = branch_episodes(env, policy, 3, BranchPlan(points=4, actions=4, sigma=1.5), np.random.default_rng(1))
    env.close()
    starts = np.array([b.obs[0] for b in episodes[1:]])
    fixed = np.ones(len(starts), bool)
    for spec in env.task.specs:
        fixed &= decided(env.task, spec, starts)
    assert not fixed.any()
    by_start: dict[int, set] = {}
    for b in episodes[1:]:
        by_start.setdefault(b.steps, set()).add(round(b.robustness["strict"], 9))
    assert sum(len(labels) > 1 for labels in by_start.values()) >= len(by_start) // 2


def test_a_branch_dataset_splits_by_base_episode():
    dataset = collect_branches("mujoco", "point_reach", "zoo:trpo", 10, BranchPlan(points=1, actions=2, sigma=1.0))
    groups = np.asarray(dataset.meta["groups"])
    assert dataset.n_trajectories == 30 and sorted(set(groups)) == list(range(10))
    parts = split_trajectories(dataset.n_trajectories, 0, groups)
    seen = [set(groups[p]) for p in parts]
    assert all(not (a & b) for i, a in enumerate(seen) for b in seen[i + 1:])  # no base episode on two sides
    assert sum(len(p) for p in parts) == 30
    labels = dataset.meta["branch_labels"]["strict"]
    assert labels["branch_points"] == 10 and labels["branches"] == 20


def test_branch_label_statistics_count_mixed_points_and_flipped_branches():
    def ep(robustness, start=0, error=None):
        return Episode(0, {"standard": robustness}, error, 1, start=start)

    per_seed = [
        [ep(0.1), ep(0.2, 5), ep(-0.1, 5), ep(0.3, 9), ep(0.1, 9)],  # point 5 mixed (one flip), point 9 agrees
        [ep(-0.2), ep(-0.1, 4), ep(-0.3, 4), ep(0.5, 7, "diverged")],  # agrees; a crashed branch is left out
        [ep(float("-inf"), 0, "diverged"), ep(0.1, 3)],  # a crashed base: its branches are left out
    ]
    stats = branch_label_statistics(per_seed, ["standard"])["standard"]
    assert stats == {"branch_points": 3, "disagreeing_points": 1 / 3, "branches": 6, "flipped_branches": 1 / 6}
