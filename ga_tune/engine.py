"""The genetic algorithm as an ask/tell loop.

    ga = GeneticAlgorithm(space, population=20, generations=50, seed=0)
    while not ga.finished:
        for candidate in ga.ask():                          # what can be bred now
            ga.tell(candidate.eval_id, fitness(space.decode(candidate.genome), candidate.seed))

Two modes (the dissertation's sections 1.2 and 3.5):

* ``steady-state`` (the authors' scheme, asynchronous): after the first population, children come one at a time;
  once scored, each replaces the current worst member if it is strictly fitter. ``ask(n)`` breeds up to ``n``
  children from the population as it is, so that an executor can start one whenever a worker frees. To stay
  deterministic while results come back in any order, child ``i`` is bred from the population that holds the
  results of children ``0 .. i - lag`` (applied in asking order) and of no later one: with ``lag`` = the number of
  workers, a freed worker gets a new child at once unless the child ``lag`` places back is still running (then it
  waits for it). The same seed and ``lag`` give the same run whatever the timing; another ``lag`` gives another
  run (``benchmarks/ga_quality.py`` measures lag 4 against lag 1). ``lag`` 1 is the sequential steady-state GA.
  The ``lag`` attribute may change between asks (a resume with other workers): the run is then reproduced by
  asking each candidate with the lag it was asked with. The budget is counted in iterations of
  ``pairs`` pairs (``2 * pairs`` children each), as in the authors' code.
* ``steady-state-sync`` (the authors' code exactly): each iteration breeds ``2 * pairs`` children from one
  population, asked together; once all are scored, each in turn replaces the current worst member if strictly
  fitter. At most ``2 * pairs`` evaluations run at once.
* ``generational``: each step breeds ``population - elitism`` children, asked together; the next population is the
  ``elitism`` best members plus all children (with an odd number of children, the spare second child of the last
  crossover is discarded, not carried into the next generation).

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

MODES = ("steady-state", "steady-state-sync", "generational")
#: the dissertation's GA operators (its sections 1.2 and 3.5); its 11-bit clipped genes are ``space.with_encoding("clip", 11)``
PAPER = {
    "mode": "steady-state",
    "population": 30,
    "pairs": 5,
    "elitism": 1,
    "pressure": 1.5,
    "swap": 0.5,
    "mutation_rate": 0.1,
}


def default_mutation_rate(n_bits: int) -> float:
    """The per-bit flip probability when none is given: two flips per child on average."""
    return min(1.0, 2.0 / n_bits)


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
    :param mode: one of :data:`MODES`
    :param pairs: parent pairs per steady-state iteration (the budget counts iterations of ``2 * pairs`` children;
        ``steady-state-sync`` breeds each iteration from one population)
    :param elitism: members kept unchanged per generational step
    :param pressure: selective pressure of linear rank selection, in [1, 2]
    :param swap: per-bit exchange probability of uniform crossover
    :param mutation_rate: per-bit flip probability; ``None``: ``2 / n_bits`` (two flips per child on average)
    :param lag: steady-state: child ``i`` is bred from the population holding the results of children up to
        ``i - lag`` (see the module docstring); the tuner sets it to its number of workers, before every ask
    :param seed: seed of the one ``numpy.random.Generator`` behind every random choice

    The defaults are those that beat uniform random search in ``benchmarks/ga_quality.py``; the dissertation's
    (population 30, pairs 5, pressure 1.5, mutation 0.1) are :data:`PAPER`.
    """

    def __init__(
        self,
        space: SearchSpace,
        *,
        population: int = 20,
        generations: int = 50,
        mode: str = "steady-state",
        pairs: int = 2,
        elitism: int = 1,
        pressure: float = 2.0,
        swap: float = 0.5,
        mutation_rate: float | None = None,
        lag: int = 1,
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
        if lag < 1:
            raise ValueError(f"{lag=} must be >= 1")
        if mutation_rate is None:
            mutation_rate = default_mutation_rate(space.n_bits)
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

        self.lag = lag

        self.population: np.ndarray | None = None  # (population, n_bits) once the first population is told
        self.fitness: np.ndarray | None = None
        self.applied = 0  # children whose results are in the population (steady-state) or past it (generational)
        self.next_eval_id = 0
        self.pending: list[Candidate] = []  # asked and not yet applied, in asking order
        self.told: dict[int, float] = {}  # fitness of the pending candidates told so far
        self.spare: tuple[Genome, str] | None = None  # the second child of the last crossover, not asked yet
        self.best: tuple[Candidate, float] | None = None

    # ------------------------------------------------------------------ ask / tell

    @property
    def batch_size(self) -> int:
        """Children per step after the first population (a steady-state step is an iteration of ``pairs`` pairs)."""
        return self.population_size - self.elitism if self.mode == "generational" else 2 * self.pairs

    @property
    def total_evaluations(self) -> int:
        return self.population_size + self.generations * self.batch_size

    @property
    def generation(self) -> int:
        """Steps whose children are all in the population."""
        return self.applied // self.batch_size

    def generation_of(self, eval_id: int) -> int:
        """0 for the first population, then the step that candidate ``eval_id`` belongs to (1, 2, ...)."""
        return 0 if eval_id < self.population_size else (eval_id - self.population_size) // self.batch_size + 1

    @property
    def finished(self) -> bool:
        return self.population is not None and self.next_eval_id >= self.total_evaluations and not self.pending

    def ask(self, n: int | None = None) -> list[Candidate]:
        """The candidates that can be bred now: the whole first population (once), then up to ``n`` (``None``: all
        that can be) steady-state children, or a generational step's children once the step before is told.
        Empty when nothing can be bred until more results are told, and when finished."""
        if self.population is None or self.mode != "steady-state":
            if self.pending or self.next_eval_id >= self.total_evaluations:
                return []
            if self.population is None:
                genomes = [(self.space.random_genome(self.rng), "random") for _ in range(self.population_size)]
            else:
                genomes = [self._next_child() for _ in range(self.batch_size)]
                self.spare = None  # an odd batch's spare child belongs to this population, not to the next one
            asked = [self._candidate(genome, origin) for genome, origin in genomes]
        else:
            asked = []
            while (n is None or len(asked) < n) and self.next_eval_id < self.total_evaluations:
                child = self.next_eval_id - self.population_size
                if not self._apply_through(child - self.lag + 1):
                    break  # its population needs a result still running
                asked.append(self._candidate(*self._next_child()))
        self.pending += asked
        return asked

    def _candidate(self, genome: Genome, origin: str) -> Candidate:
        candidate = Candidate(self.next_eval_id, genome, int(self.rng.integers(2**31 - 1)), origin)
        self.next_eval_id += 1
        return candidate

    def tell(self, eval_id: int, fitness: float) -> None:
        """Report the fitness of a pending candidate (``-inf`` if it failed)."""
        candidate = next((c for c in self.pending if c.eval_id == eval_id), None)
        if candidate is None or eval_id in self.told:
            raise KeyError(f"{eval_id=} is not pending (pending: {sorted(c.eval_id for c in self.pending)})")
        if math.isnan(fitness):
            raise ValueError(f"{eval_id=}: fitness is NaN; tell -inf for a failed evaluation")
        self.told[eval_id] = float(fitness)
        if self.best is None or fitness > self.best[1]:
            self.best = (candidate, float(fitness))
        if self.population is None or self.mode != "steady-state":
            if len(self.told) == len(self.pending):
                self._complete_batch()
        elif self.next_eval_id >= self.total_evaluations:
            self._apply_through(self.total_evaluations - self.population_size)  # nothing is bred any more

    # ------------------------------------------------------------------ the GA proper

    def _next_child(self) -> tuple[Genome, str]:
        """One child of two rank-selected parents (crossover makes two: the second is kept for the next call)."""
        if self.spare is not None:
            child, self.spare = self.spare, None
            return child
        i, j = rank_select(self.rng, self.fitness, 2, self.pressure)
        a, b = self.population[i], self.population[j]
        if np.array_equal(a, b):
            first, self.spare = [(self.space.random_genome(self.rng), "random (identical parents)") for _ in range(2)]
            return first
        first, second = (flip_mutation(self.rng, c, self.mutation_rate) for c in uniform_crossover(self.rng, a, b, self.swap))
        self.spare = (second, "child")
        return first, "child"

    def _apply_through(self, count: int) -> bool:
        """Put the results of the first ``count`` children into the population, in asking order (steady-state).

        :return: whether they were all told
        """
        while self.applied < count:
            if not self.pending or self.pending[0].eval_id not in self.told:
                return False
            child = self.pending.pop(0)
            value = self.told.pop(child.eval_id)
            worst = int(np.argmin(self.fitness))
            if value > self.fitness[worst]:
                self.population[worst], self.fitness[worst] = child.genome, value
            self.applied += 1
        return True

    def _complete_batch(self) -> None:
        genomes = as_genomes([c.genome for c in self.pending])
        fitness = np.array([self.told[c.eval_id] for c in self.pending])
        if self.population is None:
            self.population, self.fitness = genomes, fitness
        elif self.mode == "steady-state-sync":
            for genome, value in zip(genomes, fitness):  # in asking order, each against the worst of the moment
                worst = int(np.argmin(self.fitness))
                if value > self.fitness[worst]:
                    self.population[worst], self.fitness[worst] = genome, value
            self.applied += len(genomes)
        else:
            elite = np.argsort(-self.fitness, kind="stable")[: self.elitism]
            self.population = np.concatenate([self.population[elite], genomes])
            self.fitness = np.concatenate([self.fitness[elite], fitness])
            self.applied += len(genomes)
        self.pending, self.told = [], {}

    # ------------------------------------------------------------------ checkpointing

    def state_dict(self) -> dict[str, Any]:
        """Everything that changes while running, JSON-serialisable (``-inf`` fitness is written ``null``)."""
        return {
            "n_bits": self.space.n_bits,
            "applied": self.applied,
            "next_eval_id": self.next_eval_id,
            "population": None if self.population is None else [genome_key(g) for g in self.population],
            "fitness": None if self.fitness is None else [_json_fitness(f) for f in self.fitness],
            "pending": [c.to_dict() for c in self.pending],
            "told": {str(k): _json_fitness(v) for k, v in self.told.items()},
            "spare": None if self.spare is None else {"genome": genome_key(self.spare[0]), "origin": self.spare[1]},
            "best": None if self.best is None else {**self.best[0].to_dict(), "fitness": _json_fitness(self.best[1])},
            "rng": self.rng.bit_generator.state,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` into a GA built with the same settings (``lag`` may differ)."""
        if state["n_bits"] != self.space.n_bits:
            raise ValueError(f"checkpoint chromosomes have {state['n_bits']} bits, this space has {self.space.n_bits}")
        # Checkpoints of the synchronous GA (before "applied") count steps; they are always between steps.
        self.applied = state["applied"] if "applied" in state else state["generation"] * self.batch_size
        self.next_eval_id = state["next_eval_id"]
        if state["population"] is None:
            self.population = self.fitness = None
        else:
            self.population = as_genomes([genome_from_key(k) for k in state["population"]])
            self.fitness = np.array([_from_json_fitness(f) for f in state["fitness"]])
        self.pending = [Candidate.from_dict(c) for c in state["pending"]]
        self.told = {int(k): _from_json_fitness(v) for k, v in state["told"].items()}
        spare = state.get("spare")
        self.spare = None if spare is None else (genome_from_key(spare["genome"]), spare["origin"])
        best = state["best"]
        self.best = None if best is None else (Candidate.from_dict(best), _from_json_fitness(best["fitness"]))
        self.rng.bit_generator.state = state["rng"]
