"""Standard GA test problems as ``python`` targets, and the random-search baseline they are compared with.

* :func:`onemax`: the number of ones (one bit per gene; optimum = the number of genes).
* :func:`trap`: concatenated deceptive 4-bit traps (Deb & Goldberg 1993): a block of ``u`` ones scores 4 if
  ``u == 4`` and ``3 - u`` otherwise, so the gradient of each block leads away from its optimum.
* :func:`shifted_sphere`: ``-sum((x_i - c_i)^2)`` on the float grid, optimum 0 at a shift ``c`` off the centre.

Use them from the CLI, e.g. ``ga-tune --target python --function ga_tune.benchmark_functions:onemax
--space onemax.yaml`` (the spaces are :func:`bit_space` and :func:`sphere_space`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ga_tune.space import FloatGene, Genome, IntGene, SearchSpace
from ga_tune.targets.base import Params

TRAP_SIZE = 4
SPHERE_SHIFT = (1.23, -2.71, 0.58, 3.14, -0.92, 2.05, -1.66, 0.37)


def bit_space(n_bits: int) -> SearchSpace:
    """``n_bits`` genes ``b0, b1, ...`` of one bit each (0 or 1)."""
    return SearchSpace(IntGene(f"b{i}", 0, 1) for i in range(n_bits))


def sphere_space(dimensions: int = 4) -> SearchSpace:
    """``x0 .. x{d-1}`` in [-5, 5] with step 0.01 (10 bits each)."""
    return SearchSpace(FloatGene(f"x{i}", -5.0, 5.0, 0.01) for i in range(dimensions))


def onemax(params: Params, seed: int) -> tuple[float, dict]:
    return float(sum(params.values())), {}


def trap(params: Params, seed: int) -> tuple[float, dict]:
    bits = np.array(list(params.values()))
    if len(bits) % TRAP_SIZE:
        raise ValueError(f"trap needs a multiple of {TRAP_SIZE} bits, got {len(bits)}")
    ones = bits.reshape(-1, TRAP_SIZE).sum(axis=1)
    return float(np.where(ones == TRAP_SIZE, TRAP_SIZE, TRAP_SIZE - 1 - ones).sum()), {}


def shifted_sphere(params: Params, seed: int) -> tuple[float, dict]:
    x = np.array(list(params.values()))
    return -float(((x - np.array(SPHERE_SHIFT[: len(x)])) ** 2).sum()), {}


def random_search(
    space: SearchSpace, fitness: Callable[[Params, int], tuple[float, dict]], budget: int, rng: np.random.Generator
) -> float:
    """The best fitness among ``budget`` uniformly random chromosomes."""
    best = -np.inf
    for _ in range(budget):
        genome: Genome = space.random_genome(rng)
        best = max(best, fitness(space.decode(genome), 0)[0])
    return float(best)


#: loop iterations of :func:`cpu_bound_onemax` (about 0.3 s of an idle core here)
CPU_WORK = 10_000_000


def cpu_bound_onemax(params: Params, seed: int) -> tuple[float, dict]:
    """OneMax after a fixed amount of pure-Python work: a CPU-bound fitness for the scaling benchmark."""
    total = 0
    for i in range(CPU_WORK):
        total += i & 1
    return float(sum(params.values())), {"work": total}


def sleepy_onemax(params: Params, seed: int) -> tuple[float, dict]:
    """OneMax after sleeping 0.25 s: a fitness that waits without using a core (executor concurrency)."""
    import time

    time.sleep(0.25)
    return float(sum(params.values())), {}
