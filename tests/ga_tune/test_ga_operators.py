"""Linear rank selection, uniform crossover and flip mutation against their definitions."""

import numpy as np
import pytest

from ga_tune.operators import flip_mutation, linear_rank_probabilities, rank_select, uniform_crossover


def formula(n, s):
    return np.array([(2 - s + 2 * (s - 1) * r / (n - 1)) / n for r in range(n)])


@pytest.mark.parametrize("pressure", [1.0, 1.5, 2.0])
def test_selection_probabilities_are_the_linear_ranking_formula(pressure):
    fitness = np.array([3.0, -1.0, 10.0, 0.5, 7.0, 2.0])
    ranks = np.argsort(np.argsort(fitness))  # 0 = worst
    probabilities = linear_rank_probabilities(fitness, pressure)
    np.testing.assert_allclose(probabilities, formula(6, pressure)[ranks], rtol=0, atol=1e-12)
    assert probabilities.sum() == pytest.approx(1.0, abs=1e-12)


def test_default_pressure_is_1_5_and_magnitude_does_not_matter():
    np.testing.assert_allclose(linear_rank_probabilities(np.array([1.0, 2, 3, 4, 5])), [0.1, 0.15, 0.2, 0.25, 0.3])
    np.testing.assert_allclose(linear_rank_probabilities(np.array([1.0, 2, 3, 4, 1e9])), [0.1, 0.15, 0.2, 0.25, 0.3])


def test_ties_share_their_ranks_and_failures_rank_last():
    probabilities = linear_rank_probabilities(np.array([5.0, -np.inf, 5.0, 1.0]), 1.5)
    by_rank = formula(4, 1.5)
    np.testing.assert_allclose(
        probabilities, [(by_rank[2] + by_rank[3]) / 2, by_rank[0], (by_rank[2] + by_rank[3]) / 2, by_rank[1]]
    )


def test_rank_select_frequencies_match_the_probabilities():
    rng = np.random.default_rng(1)
    fitness = np.array([0.2, 0.9, 0.1, 0.5])
    n = 200_000
    counts = np.bincount(rank_select(rng, fitness, n), minlength=4)
    expected = n * linear_rank_probabilities(fitness)
    chi2 = ((counts - expected) ** 2 / expected).sum()
    assert chi2 < 16.3  # chi-square, 3 degrees of freedom, p = 0.001


def test_bad_selection_inputs():
    with pytest.raises(ValueError, match="pressure=2.5 must be in \\[1, 2\\]"):
        linear_rank_probabilities(np.array([1.0, 2.0]), 2.5)
    with pytest.raises(ValueError, match="NaN"):
        linear_rank_probabilities(np.array([1.0, np.nan]))


def test_uniform_crossover_children_are_complementary():
    rng = np.random.default_rng(2)
    a, b = rng.integers(0, 2, 1000, dtype=np.uint8), rng.integers(0, 2, 1000, dtype=np.uint8)
    c1, c2 = uniform_crossover(rng, a, b)
    assert np.array_equal(c1 ^ c2, a ^ b)  # each position: one child has a's bit, the other b's
    assert np.array_equal(np.minimum(c1, c2), np.minimum(a, b)) and np.array_equal(np.maximum(c1, c2), np.maximum(a, b))
    differ = a != b
    from_b = (c1 == b) & differ
    assert abs(from_b.sum() / differ.sum() - 0.5) < 4 * np.sqrt(0.25 / differ.sum())  # swap probability 0.5


def test_flip_mutation_rate_matches():
    rng = np.random.default_rng(3)
    genome = np.zeros(200_000, dtype=np.uint8)
    flipped = flip_mutation(rng, genome).mean()
    assert abs(flipped - 0.1) < 4 * np.sqrt(0.1 * 0.9 / genome.size)  # default rate 0.1, 4 sigma
    assert abs(flip_mutation(rng, np.ones(200_000, dtype=np.uint8), 0.3).mean() - 0.7) < 4 * np.sqrt(0.21 / 200_000)
    assert np.array_equal(flip_mutation(rng, genome, 0.0), genome)
