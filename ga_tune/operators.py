"""GA operators on binary chromosomes. Every random choice draws from the ``numpy.random.Generator`` passed in.

Linear rank selection (Baker 1985; Goldberg & Deb 1991): sort the n members by fitness, worst rank 0 to best rank
n - 1, and pick rank r with probability

    p(r) = (2 - s + 2 (s - 1) r / (n - 1)) / n,        1 <= s <= 2 the selective pressure,

so the best member is picked s / n of the time, the worst (2 - s) / n, and the magnitude of the fitness does not
matter. Tied members share the mean probability of the ranks they span. (The authors' ``mchgenalg`` used argsort
indices as ranks and did not normalise, so it mostly picked low-index members; this is the textbook scheme.)
"""

from __future__ import annotations

import numpy as np

from ga_tune.space import Genome


def check_pressure(pressure: float) -> float:
    if not 1.0 <= pressure <= 2.0:
        raise ValueError(f"selective {pressure=} must be in [1, 2] (1: uniform, 2: the worst is never picked)")
    return float(pressure)


def linear_rank_probabilities(fitness: np.ndarray, pressure: float = 1.5) -> np.ndarray:
    """Selection probability of each member under linear ranking; ties share their ranks' mean probability.

    :param fitness: one fitness per member (higher is better; ``-inf`` for failed members)
    :param pressure: selective pressure s in [1, 2]
    """
    pressure = check_pressure(pressure)
    fitness = np.asarray(fitness, dtype=float)
    n = len(fitness)
    if n < 2:
        raise ValueError(f"rank selection needs at least 2 members, got {n}")
    if np.isnan(fitness).any():
        raise ValueError("fitness contains NaN; score failed members -inf")
    by_rank = (2.0 - pressure + 2.0 * (pressure - 1.0) * np.arange(n) / (n - 1)) / n
    order = np.argsort(fitness, kind="stable")
    probabilities = np.empty(n)
    probabilities[order] = by_rank
    # ties: average over each group of equal fitness
    _, group, counts = np.unique(fitness, return_inverse=True, return_counts=True)
    probabilities = np.bincount(group, weights=probabilities)[group] / counts[group]
    return probabilities


def rank_select(rng: np.random.Generator, fitness: np.ndarray, n: int, pressure: float = 1.5) -> np.ndarray:
    """Indices of ``n`` members drawn with replacement by linear rank selection."""
    return rng.choice(len(fitness), size=n, p=linear_rank_probabilities(fitness, pressure))


def uniform_crossover(rng: np.random.Generator, a: Genome, b: Genome, swap: float = 0.5) -> tuple[Genome, Genome]:
    """Two complementary children: where the mask is set, child 1 takes ``b``'s bit and child 2 ``a``'s.

    :param swap: probability that a bit position is exchanged
    """
    if a.shape != b.shape:
        raise ValueError(f"parents differ in length: {a.shape} vs {b.shape}")
    mask = rng.random(a.shape) < swap
    return np.where(mask, b, a).astype(np.uint8), np.where(mask, a, b).astype(np.uint8)


def flip_mutation(rng: np.random.Generator, genome: Genome, rate: float = 0.1) -> Genome:
    """Flip each bit independently with probability ``rate``."""
    if not 0.0 <= rate <= 1.0:
        raise ValueError(f"mutation {rate=} must be in [0, 1]")
    return (genome ^ (rng.random(genome.shape) < rate)).astype(np.uint8)
