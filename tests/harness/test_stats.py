"""The intervals and tests come from scipy and rliable; checked here against textbook
formulas and for rliable's global-generator seeding."""
import math

import numpy as np
import pytest

from mortar_bench.harness.stats import (aggregate, mcnemar, outcome, probability_of_improvement, seed_homogeneity,
                                        wilson)


@pytest.mark.parametrize("k,n", [(0, 10), (7, 10), (82, 100), (100, 100)])
def test_wilson_matches_the_formula(k, n):
    z, p = 1.959963984540054, k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    assert wilson(k, n) == pytest.approx((centre - half, centre + half), abs=1e-12)


def test_exact_mcnemar_counts_discordant_pairs_only():
    base = [True] * 50 + [False] * 10 + [True] * 2 + [False] * 38
    treat = [True] * 50 + [True] * 10 + [False] * 2 + [False] * 38
    out = mcnemar(base, treat)
    assert (out["gained"], out["lost"]) == (10, 2)
    assert out["p_value"] == pytest.approx(2 * sum(math.comb(12, i) for i in range(3)) / 2**12)
    assert mcnemar([True, False], [True, False])["p_value"] == 1.0
    with pytest.raises(ValueError, match="equal lengths"):
        mcnemar([True], [True, False])


def test_outcome_is_the_sign_of_a_significant_difference_only():
    ori = [False] * 10 + [True] * 90
    assert outcome(mcnemar(ori, [True] * 100)) == 1          # +10 −0, p ≈ 0.002
    assert outcome(mcnemar([True] * 100, ori)) == -1         # the reverse
    assert outcome(mcnemar(ori, [True] * 2 + ori[2:])) == 0  # +2 −0, p = 0.5
    assert outcome({"gained": 10, "lost": 0, "p_value": 0.002}, level=0.001) == 0


def test_rliable_aggregates_are_seeded_and_leave_the_global_generator_alone():
    rng = np.random.default_rng(0)
    scores = {"a": rng.uniform(size=(3, 8)), "b": rng.uniform(size=(3, 8)) * 0.5}
    np.random.seed(123)
    expected_next = np.random.random()
    np.random.seed(123)
    first = aggregate(scores, reps=200)
    assert np.random.random() == expected_next  # restored
    assert aggregate(scores, reps=200) == first
    assert first["a"]["low"] <= first["a"]["iqm"] <= first["a"]["high"]
    a, b = rng.uniform(size=(20, 8)), rng.uniform(size=(20, 8)) * 0.5
    poi = probability_of_improvement(a, b, reps=200)
    assert 0.65 < poi["probability"] < 0.85 and poi["low"] < poi["probability"] < poi["high"]  # P = 0.75


def test_seed_homogeneity_flags_seeds_that_disagree_beyond_their_episodes():
    assert seed_homogeneity([3, 89, 50], [100, 100, 100]) < 1e-3
    assert seed_homogeneity([50, 50, 50], [100, 100, 100]) == 1.0
    assert seed_homogeneity([100, 100], [100, 100]) == 1.0  # every episode the same outcome: nothing to test
    assert seed_homogeneity([0, 0, 0], [100, 100, 100]) == 1.0


def test_seed_homogeneity_agrees_with_the_asymptotic_test_where_counts_are_large():
    from scipy.stats import chi2_contingency

    won, n = [500, 540, 470], [1000, 1000, 1000]
    asymptotic = chi2_contingency([[w, k - w] for w, k in zip(won, n)], correction=False).pvalue
    assert 0.001 < asymptotic < 0.2  # a p the Monte Carlo must resolve, neither 0 nor 1
    assert seed_homogeneity(won, n) == pytest.approx(asymptotic, abs=0.01)  # Monte Carlo error ~0.002
    assert seed_homogeneity(won, n) == seed_homogeneity(won, n)  # seeded


def test_seed_homogeneity_needs_two_seeds():
    with pytest.raises(ValueError, match="two or more seeds"):
        seed_homogeneity([5], [10])
    with pytest.raises(ValueError, match="two or more seeds"):
        seed_homogeneity([5, 6], [10])
