"""The ask/tell GA: budgets, replacement rules, elitism, determinism, checkpoints and search quality."""

import json
import math

import numpy as np
import pytest

from ga_tune.benchmark_functions import bit_space, onemax, random_search, shifted_sphere, sphere_space, trap
from ga_tune.engine import GeneticAlgorithm
from ga_tune.space import genome_key


def drive(ga, fitness):
    while not ga.finished:
        for candidate in ga.ask():
            ga.tell(candidate.eval_id, fitness(ga.space.decode(candidate.genome), candidate.seed)[0])
    return ga


def test_steady_state_budget_is_population_plus_two_children_per_pair():
    ga = drive(GeneticAlgorithm(bit_space(12), population=10, generations=7, pairs=3, seed=0), onemax)
    assert ga.total_evaluations == 10 + 7 * 2 * 3 and ga.next_eval_id == ga.total_evaluations
    assert ga.generation == 7 and ga.ask() == []


def test_generational_budget_and_elitism_keeps_the_best():
    ga = GeneticAlgorithm(bit_space(12), population=8, generations=3, mode="generational", elitism=2, seed=0)
    first = ga.ask()
    for c in first:
        ga.tell(c.eval_id, float(c.eval_id))
    best_two = {genome_key(first[7].genome), genome_key(first[6].genome)}
    children = ga.ask()
    assert len(children) == 6
    for c in children:
        ga.tell(c.eval_id, -1.0)  # all children worse
    assert {genome_key(g) for g in ga.population[:2]} == best_two
    assert list(ga.fitness) == [7.0, 6.0] + [-1.0] * 6
    drive(ga, onemax)
    assert ga.next_eval_id == 8 + 3 * 6


def test_steady_state_child_replaces_the_worst_only_if_fitter():
    ga = GeneticAlgorithm(bit_space(16), population=4, generations=2, pairs=1, lag=2, seed=3)
    for c in ga.ask():
        ga.tell(c.eval_id, [1.0, 5.0, 3.0, 4.0][c.eval_id])
    before = ga.population.copy()
    children = ga.ask()
    assert len(children) == 2  # lag 2: two children from the first population
    ga.tell(children[0].eval_id, 1.0)  # ties with the worst: not fitter
    ga.tell(children[1].eval_id, 0.5)
    children = ga.ask()  # bred after the two results went in
    assert np.array_equal(ga.population, before) and list(ga.fitness) == [1.0, 5.0, 3.0, 4.0]
    ga.tell(children[0].eval_id, 3.5)  # replaces the worst (1.0)
    ga.tell(children[1].eval_id, 4.5)  # then replaces the new worst (3.0)
    assert ga.finished and list(ga.fitness) == [3.5, 5.0, 4.5, 4.0]
    assert np.array_equal(ga.population[0], children[0].genome) and np.array_equal(ga.population[2], children[1].genome)


def test_failed_children_never_enter_and_best_is_tracked():
    ga = GeneticAlgorithm(bit_space(8), population=3, generations=1, pairs=1, seed=0)
    for c in ga.ask():
        ga.tell(c.eval_id, -math.inf if c.eval_id == 0 else 1.0)
    while not ga.finished:
        for c in ga.ask():
            ga.tell(c.eval_id, -math.inf)
    assert list(ga.fitness) == [-math.inf, 1.0, 1.0] and ga.best[1] == 1.0 and ga.best[0].eval_id == 1


def test_identical_parents_give_random_children():
    ga = GeneticAlgorithm(bit_space(40), population=2, generations=1, pairs=2, lag=4, seed=0)
    for c in ga.ask():
        ga.tell(c.eval_id, 1.0)
    ga.population[1] = ga.population[0]  # a converged population
    children = ga.ask()
    assert {c.origin for c in children} == {"random (identical parents)"}
    assert len({genome_key(c.genome) for c in children}) == 4


def test_tell_errors_and_nothing_to_ask_while_the_population_is_out():
    ga = GeneticAlgorithm(bit_space(8), population=2, generations=1, seed=0)
    batch = ga.ask()
    with pytest.raises(KeyError, match="eval_id=99 is not pending"):
        ga.tell(99, 1.0)
    with pytest.raises(ValueError, match="NaN"):
        ga.tell(batch[0].eval_id, math.nan)
    assert ga.ask() == []  # children need the whole first population
    ga.tell(batch[0].eval_id, 1.0)
    with pytest.raises(KeyError, match="eval_id=0 is not pending"):
        ga.tell(batch[0].eval_id, 2.0)  # told twice
    with pytest.raises(ValueError, match="population=1 must be >= 2"):
        GeneticAlgorithm(bit_space(8), population=1)
    with pytest.raises(ValueError, match="lag=0 must be >= 1"):
        GeneticAlgorithm(bit_space(8), lag=0)


def test_a_steady_state_child_waits_only_for_the_result_lag_places_back():
    ga = GeneticAlgorithm(bit_space(20), population=6, generations=5, pairs=2, lag=3, seed=1)
    for c in ga.ask():
        ga.tell(c.eval_id, float(c.eval_id))
    children = ga.ask()
    assert [c.eval_id for c in children] == [6, 7, 8] and ga.ask() == []  # three in flight, the fourth needs child 6
    ga.tell(8, 0.0)
    ga.tell(7, 0.0)
    assert ga.ask() == []  # child 9 is bred from the population with child 6's result, not yet in
    ga.tell(6, 0.0)
    assert [c.eval_id for c in ga.ask()] == [9, 10, 11]  # children 7 and 8 were told: three more can be bred
    assert ga.generation_of(5) == 0 and ga.generation_of(6) == 1 and ga.generation_of(10) == 2


def test_asynchronous_steady_state_is_deterministic_whatever_the_finishing_order():
    def run(order_seed):
        order = np.random.default_rng(order_seed)
        ga = GeneticAlgorithm(bit_space(24), population=8, generations=10, pairs=2, lag=3, seed=4)
        asked, running = [], []
        while not ga.finished:
            new = ga.ask(3 - len(running))
            asked += [(c.eval_id, genome_key(c.genome), c.seed) for c in new]
            running += new
            done = running.pop(int(order.integers(len(running))))  # any running one finishes first
            ga.tell(done.eval_id, onemax(ga.space.decode(done.genome), 0)[0])
        return asked, genome_key(ga.population.ravel())

    assert run(0) == run(1) == run(2)


def test_a_checkpoint_of_the_synchronous_ga_still_loads():
    ga = drive(GeneticAlgorithm(bit_space(8), population=4, generations=2, pairs=1, seed=0), onemax)
    state = ga.state_dict()
    legacy = {k: v for k, v in state.items() if k not in ("applied", "spare")} | {"generation": 2}
    restored = GeneticAlgorithm(bit_space(8), population=4, generations=2, pairs=1, seed=0)
    restored.load_state_dict(legacy)
    assert restored.finished and restored.generation == 2 and restored.state_dict() == state


def test_same_seed_same_run_and_state_dict_resumes_exactly():
    def history(ga, stop_after=None):
        told = []
        while not ga.finished:
            for c in [c for c in ga.pending if c.eval_id not in ga.told] or ga.ask():
                ga.tell(c.eval_id, onemax(ga.space.decode(c.genome), 0)[0])
                told.append((c.eval_id, genome_key(c.genome), c.seed))
                if c.eval_id == stop_after:
                    return told
        return told

    make = lambda: GeneticAlgorithm(bit_space(20), population=6, generations=5, pairs=2, lag=3, seed=11)  # noqa: E731
    full = history(make())
    assert full == history(make())
    assert full != history(GeneticAlgorithm(bit_space(20), population=6, generations=5, pairs=2, lag=3, seed=12))
    first = make()
    part = history(first, stop_after=13)  # two children still pending
    restored = make()
    assert len(first.pending) > 1
    restored.load_state_dict(json.loads(json.dumps(first.state_dict())))
    assert part + history(restored) == full


@pytest.mark.parametrize(
    ("space", "fitness", "margin"),
    [(bit_space(64), onemax, 5.0), (bit_space(32), trap, 1.0), (sphere_space(4), shifted_sphere, 0.5)],
    ids=["onemax", "trap", "sphere"],
)
def test_ga_beats_random_search_at_equal_budget(space, fitness, margin):
    ga_best, random_best = [], []
    for seed in range(8):
        ga = drive(GeneticAlgorithm(space, population=30, generations=50, seed=seed), fitness)
        ga_best.append(ga.best[1])
        random_best.append(random_search(space, fitness, ga.total_evaluations, np.random.default_rng(1000 + seed)))
    ga_best, random_best = np.array(ga_best), np.array(random_best)
    assert ga_best.mean() > random_best.mean() + margin
    assert (ga_best > random_best).sum() >= 6  # wins on most seeds, not on average only


def test_generational_mode_also_beats_random_search_on_onemax():
    ga_best = [
        drive(GeneticAlgorithm(bit_space(64), population=30, generations=17, mode="generational", seed=s), onemax).best[1]
        for s in range(5)
    ]
    random_best = [random_search(bit_space(64), onemax, 30 + 17 * 29, np.random.default_rng(s)) for s in range(5)]
    assert np.mean(ga_best) > np.mean(random_best) + 2.0


def test_steady_state_sync_breeds_each_iteration_from_one_population_then_replaces_the_worst_in_turn():
    ga = GeneticAlgorithm(bit_space(16), population=4, generations=3, mode="steady-state-sync", pairs=2, seed=5)
    for c in ga.ask():
        ga.tell(c.eval_id, float(c.eval_id))  # fitness 0, 1, 2, 3
    parents = ga.population.copy()
    children = ga.ask(1)  # the whole iteration, whatever a caller asks for
    assert [c.eval_id for c in children] == [4, 5, 6, 7] and ga.ask() == []
    for c, value in zip(children[:3], [2.5, 0.5, -1.0]):
        ga.tell(c.eval_id, value)
        assert ga.ask() == [] and np.array_equal(ga.population, parents)  # nothing changes before the last result
    ga.tell(children[3].eval_id, 9.0)
    # in asking order, each against the worst of the moment: 2.5 replaces 0, 0.5 replaces 1, -1 nothing, 9 the 0.5
    assert sorted(ga.fitness) == [2.0, 2.5, 3.0, 9.0]
    assert genome_key(children[1].genome) not in {genome_key(g) for g in ga.population}
    assert ga.generation == 1 and len(ga.ask()) == 4


def test_generational_discards_the_spare_child_of_an_odd_step():
    ga = GeneticAlgorithm(bit_space(24), population=4, generations=2, mode="generational", elitism=1, seed=0)
    for c in ga.ask():
        ga.tell(c.eval_id, float(c.eval_id))
    step = ga.ask()
    assert len(step) == 3 and ga.spare is None  # the second child of the second crossover is not carried over
