"""The genetic algorithm as an ask/tell loop.

    ga = GeneticAlgorithm(space, population=30, generations=30, seed=0)
    while not ga.finished:
        for candidate in ga.ask():                          # a batch: the first population, then the children
            ga.tell(candidate.eval_id, fitness(space.decode(candidate.genome), candidate.seed))

Two modes (SPEC section 3):

* ``steady-state`` (the authors' code): each step breeds ``pairs`` parent pairs into ``2 * pairs`` children; once
  they are scored, each child in turn replaces the current worst member if it is strictly fitter.
* ``generational``: each step breeds ``population - elitism`` children; the next population is the ``elitism``
  best members plus all children.

Breeding: two parents by linear rank selection, uniform crossover into two complementary children, per-bit flip
mutation of each. If both parents carry the same chromosome, the two children are fresh random chromosomes instead
(as in the authors' code: it keeps a converged population exploring). Failed evaluations are told
``float("-inf")``: they rank last and never replace anyone. All randomness comes from one ``numpy.random.Generator``
seeded by ``seed``; :meth:`state_dict` captures it, so a restored GA asks exactly what the original would have.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ga_tune.operators import check_pressure, flip_mutation, rank_select, uniform_crossover
from ga_tune.space import Genome, SearchSpace, as_genomes, genome_from_key, genome_key

MODES = ("steady-state", "generational")


@dataclass(frozen=True)
class Candidate:
    """A chromosome to evaluate. ``eval_id`` numbers candidates in the order they were asked; ``seed`` is its own."""

    eval_id: int
    genome: Genome
    seed: int
    origin: str  # "random" | "child" | "random (identical parents)"

    @property
    def key(self) -> str:
        return genome_key(self.genome)

    def to_dict(self) -> dict[str, Any]:
        return {"eval_id": self.eval_id, "genome": self.key, "seed": self.seed, "origin": self.origin}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Candidate:
        return cls(data["eval_id"], genome_from_key(data["genome"]), int(data["seed"]), data["origin"])


def _json_fitness(value: float) -> float | None:
    return None if value == -math.inf else float(value)


def _from_json_fitness(value: float | None) -> float:
    return -math.inf if value is None else float(value)


class GeneticAlgorithm:
    """Binary GA with linear rank selection, uniform crossover and flip mutation, driven by :meth:`ask`/:meth:`tell`.

    :param space: the search space (its ``n_bits`` is the chromosome length)
    :param population: population size
    :param generations: steps after the first population (steady-state: iterations of ``pairs`` pairs)
    :param mode: ``"steady-state"`` or ``"generational"``
    :param pairs: parent pairs per steady-state step
    :param elitism: members kept unchanged per generational step
    :param pressure: selective pressure of linear rank selection, in [1, 2]
    :param swap: per-bit exchange probability of uniform crossover
    :param mutation_rate: per-bit flip probability
    :param seed: seed of the one ``numpy.random.Generator`` behind every random choice
    """

    def __init__(
        self,
        space: SearchSpace,
        *,
        population: int = 30,
        generations: int = 30,
        mode: str = "steady-state",
        pairs: int = 5,
        elitism: int = 1,
        pressure: float = 1.5,
        swap: float = 0.5,
        mutation_rate: float = 0.1,
        seed: int = 0,
    ) -> None:
        if population < 2:
            raise ValueError(f"{population=} must be >= 2")
        if generations < 0:
            raise ValueError(f"{generations=} must be >= 0")
        if mode not in MODES:
            raise ValueError(f"{mode=} must be one of {MODES}")
        if pairs < 1:
            raise ValueError(f"{pairs=} must be >= 1")
        if not 0 <= elitism < population:
            raise ValueError(f"{elitism=} must be in [0, population) = [0, {population})")
        if not 0.0 <= swap <= 1.0:
            raise ValueError(f"crossover {swap=} must be in [0, 1]")
        if not 0.0 <= mutation_rate <= 1.0:
            raise ValueError(f"{mutation_rate=} must be in [0, 1]")
        self.space = space
        self.population_size = population
        self.generations = generations
        self.mode = mode
        self.pairs = pairs
        self.elitism = elitism
        self.pressure = check_pressure(pressure)
        self.swap = swap
        self.mutation_rate = mutation_rate
        self.rng = np.random.default_rng(seed)

        self.population: np.ndarray | None = None  # (population, n_bits) once the first batch is told
        self.fitness: np.ndarray | None = None
        self.generation = 0  # steps completed after the first population
        self.next_eval_id = 0
        self.pending: list[Candidate] = []  # asked, not all told yet
        self.told: dict[int, float] = {}  # fitness of the pending candidates told so far
        self.best: tuple[Candidate, float] | None = None

    # ------------------------------------------------------------------ ask / tell

    @property
    def batch_size(self) -> int:
        """Candidates per step after the first population."""
        return 2 * self.pairs if self.mode == "steady-state" else self.population_size - self.elitism

    @property
    def total_evaluations(self) -> int:
        return self.population_size + self.generations * self.batch_size

    @property
    def finished(self) -> bool:
        return self.population is not None and self.generation >= self.generations and not self.pending

    def ask(self) -> list[Candidate]:
        """The next batch to evaluate: the random first population, then each step's children. Empty when finished."""
        if self.pending:
            raise RuntimeError(f"tell the {len(self.pending) - len(self.told)} pending results before asking again")
        if self.finished:
            return []
        if self.population is None:
            genomes = [(self.space.random_genome(self.rng), "random") for _ in range(self.population_size)]
        else:
            genomes = self._breed(self.batch_size)
        self.pending = [
            Candidate(self.next_eval_id + i, genome, int(self.rng.integers(2**31 - 1)), origin)
            for i, (genome, origin) in enumerate(genomes)
        ]
        self.next_eval_id += len(self.pending)
        return list(self.pending)

    def tell(self, eval_id: int, fitness: float) -> None:
        """Report the fitness of a pending candidate (``-inf`` if it failed). The step completes with its last result."""
        pending_ids = {c.eval_id for c in self.pending}
        if eval_id not in pending_ids:
            raise KeyError(f"{eval_id=} is not pending (pending: {sorted(pending_ids)})")
        if math.isnan(fitness):
            raise ValueError(f"{eval_id=}: fitness is NaN; tell -inf for a failed evaluation")
        self.told[eval_id] = float(fitness)
        candidate = next(c for c in self.pending if c.eval_id == eval_id)
        if self.best is None or fitness > self.best[1]:
            self.best = (candidate, float(fitness))
        if len(self.told) == len(self.pending):
            self._complete_step()

    # ------------------------------------------------------------------ the GA proper

    def _breed(self, n_children: int) -> list[tuple[Genome, str]]:
        children: list[tuple[Genome, str]] = []
        while len(children) < n_children:
            i, j = rank_select(self.rng, self.fitness, 2, self.pressure)
            a, b = self.population[i], self.population[j]
            if np.array_equal(a, b):
                children += [(self.space.random_genome(self.rng), "random (identical parents)") for _ in range(2)]
                continue
            for child in uniform_crossover(self.rng, a, b, self.swap):
                children.append((flip_mutation(self.rng, child, self.mutation_rate), "child"))
        return children[:n_children]

    def _complete_step(self) -> None:
        genomes = as_genomes([c.genome for c in self.pending])
        fitness = np.array([self.told[c.eval_id] for c in self.pending])
        if self.population is None:
            self.population, self.fitness = genomes, fitness
        elif self.mode == "steady-state":
            for genome, value in zip(genomes, fitness):
                worst = int(np.argmin(self.fitness))
                if value > self.fitness[worst]:
                    self.population[worst], self.fitness[worst] = genome, value
            self.generation += 1
        else:
            elite = np.argsort(-self.fitness, kind="stable")[: self.elitism]
            self.population = np.concatenate([self.population[elite], genomes])
            self.fitness = np.concatenate([self.fitness[elite], fitness])
            self.generation += 1
        self.pending, self.told = [], {}

    # ------------------------------------------------------------------ checkpointing

    def state_dict(self) -> dict[str, Any]:
        """Everything that changes while running, JSON-serialisable (``-inf`` fitness is written ``null``)."""
        return {
            "n_bits": self.space.n_bits,
            "generation": self.generation,
            "next_eval_id": self.next_eval_id,
            "population": None if self.population is None else [genome_key(g) for g in self.population],
            "fitness": None if self.fitness is None else [_json_fitness(f) for f in self.fitness],
            "pending": [c.to_dict() for c in self.pending],
            "told": {str(k): _json_fitness(v) for k, v in self.told.items()},
            "best": None if self.best is None else {**self.best[0].to_dict(), "fitness": _json_fitness(self.best[1])},
            "rng": self.rng.bit_generator.state,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` into a GA built with the same settings."""
        if state["n_bits"] != self.space.n_bits:
            raise ValueError(f"checkpoint chromosomes have {state['n_bits']} bits, this space has {self.space.n_bits}")
        self.generation = state["generation"]
        self.next_eval_id = state["next_eval_id"]
        if state["population"] is None:
            self.population = self.fitness = None
        else:
            self.population = as_genomes([genome_from_key(k) for k in state["population"]])
            self.fitness = np.array([_from_json_fitness(f) for f in state["fitness"]])
        self.pending = [Candidate.from_dict(c) for c in state["pending"]]
        self.told = {int(k): _from_json_fitness(v) for k, v in state["told"].items()}
        best = state["best"]
        self.best = None if best is None else (Candidate.from_dict(best), _from_json_fitness(best["fitness"]))
        self.rng.bit_generator.state = state["rng"]
