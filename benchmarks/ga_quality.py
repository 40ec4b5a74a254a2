"""ga_tune search quality: the GA at its default settings against uniform random search over the grid, at equal budget.

    python benchmarks/ga_quality.py --write-docs  # writes docs/results/ga_quality.md (about 15 minutes on 2 cores with TPE)
    python benchmarks/ga_quality.py --no-tpe      # without the Optuna reference (seconds), into runs/ga_quality

A suite of our own mixed-type test functions over one six-gene space like a user's (two float genes with step
0.01, two int genes, a log-scaled gene and a categorical gene), each maximised, its optimum inside the ranges:

* ``rastrigin``: shifted, rotated Rastrigin (multimodal: a grid of local optima on a bowl);
* ``ellipsoid``: shifted, rotated ellipsoid with axis weights 1 to 1000 (unimodal, ill-conditioned);
* ``ackley``: shifted, rotated Ackley (multimodal, flat far from the optimum);
* ``conditional``: the categorical gene chooses the location of the numeric optimum and a penalty, so the best
  choice must be found together with its own optimum (multimodal through the categorical gene).

Every function adds a penalty per categorical choice (0 for the best one). "GA (defaults, 4 workers)" is the
asynchronous steady-state GA as ``ga-tune --workers 4`` runs it (each child bred from the population without the
results of the three children before it, ``lag=4``). A budget counts distinct settings evaluated: the GA serves a
setting it has seen from its cache, as ``ga-tune`` does from the journal, and random search draws each gene
uniformly over its levels (not raw bits) and also counts distinct settings; the page also gives how many candidates
(a ``ga-tune`` budget's unit, repeats included) the GA asked to reach each budget. The figures at 200 evaluations are the
first 200 of the same 500-evaluation runs (none of the methods looks at the budget before it ends). Optuna's TPE
(default ``TPESampler(seed=s)``, one trial per evaluation, repeats included) is a reference row where optuna is
installed; ga_tune itself never imports it.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import machine_description  # noqa: E402
from _page import add_page_arguments, write_pages  # noqa: E402

from ga_tune.config import PRESETS, TuneConfig  # noqa: E402
from ga_tune.engine import GeneticAlgorithm  # noqa: E402
from ga_tune.space import CategoricalGene, FloatGene, IntGene, LogFloatGene, SearchSpace  # noqa: E402

BUDGETS = (200, 500)
CHOICES = ("adam", "sgd", "rmsprop", "adamw", "lion")
#: penalty of each categorical choice (0: the best)
CHOICE_PENALTY = {"adam": 3.0, "sgd": 6.0, "rmsprop": 1.5, "adamw": 0.0, "lion": 4.5}


def suite_space() -> SearchSpace:
    return SearchSpace(
        [
            FloatGene("x", -5.0, 5.0, 0.01),
            FloatGene("y", -5.0, 5.0, 0.01),
            IntGene("n_layers", 1, 12),
            IntGene("batch", 16, 512, step=16),
            LogFloatGene("lr", 1e-5, 1e-1, levels=41),
            CategoricalGene("optimizer", choices=list(CHOICES)),
        ]
    )


def unit_coordinates(params: dict[str, Any]) -> np.ndarray:
    """The five numeric genes mapped onto [-5, 5] each."""
    return np.array(
        [
            params["x"],
            params["y"],
            (params["n_layers"] - 6.5) / 5.5 * 5.0,
            (params["batch"] - 264) / 248 * 5.0,
            (math.log10(params["lr"]) + 3.0) * 2.5,
        ]
    )


def _rotation(seed: int, dimensions: int = 5) -> np.ndarray:
    q, r = np.linalg.qr(np.random.default_rng(seed).standard_normal((dimensions, dimensions)))
    return q * np.sign(np.diag(r))


ROTATION = _rotation(7)
SHIFT = np.array([1.37, -2.21, 1.64, -1.18, 0.73])  # in unit coordinates: n_layers 8.3, batch 205, lr 1.96e-3
#: where the numeric optimum of ``conditional`` lies for each choice, and its penalty there
CONDITIONAL = {
    "adam": (np.array([-2.5, 2.0, 0.5, 1.5, -1.0]), 1.0),
    "sgd": (np.array([2.8, 2.4, -2.0, -2.5, 2.0]), 2.0),
    "rmsprop": (np.array([0.5, -3.0, 2.5, 0.5, -2.5]), 3.0),
    "adamw": (np.array([-1.2, -0.8, -1.5, 2.5, 1.5]), 0.0),
    "lion": (np.array([3.0, -1.0, 0.0, -1.0, 3.0]), 0.5),
}


def rastrigin(params: dict[str, Any]) -> float:
    z = ROTATION @ (unit_coordinates(params) - SHIFT)
    return -float(10 * len(z) + (z**2 - 10 * np.cos(2 * np.pi * z)).sum()) - CHOICE_PENALTY[params["optimizer"]]


def ellipsoid(params: dict[str, Any]) -> float:
    z = ROTATION @ (unit_coordinates(params) - SHIFT)
    weights = 1000.0 ** (np.arange(len(z)) / (len(z) - 1))
    return -float((weights * z**2).sum()) / 100 - CHOICE_PENALTY[params["optimizer"]]


def ackley(params: dict[str, Any]) -> float:
    z = ROTATION @ (unit_coordinates(params) - SHIFT)
    value = -20 * np.exp(-0.2 * np.sqrt((z**2).mean())) - np.exp(np.cos(2 * np.pi * z).mean()) + 20 + np.e
    return -float(value) - CHOICE_PENALTY[params["optimizer"]]


def conditional(params: dict[str, Any]) -> float:
    centre, penalty = CONDITIONAL[params["optimizer"]]
    z = ROTATION @ (unit_coordinates(params) - centre)
    return -float((z**2).sum()) - 3 * penalty


FUNCTIONS: dict[str, tuple[Callable[[dict[str, Any]], float], str]] = {
    "rastrigin": (rastrigin, "multimodal"),
    "ellipsoid": (ellipsoid, "unimodal"),
    "ackley": (ackley, "multimodal"),
    "conditional": (conditional, "multimodal through the categorical gene"),
}


def best_curve(values: list[float], budgets: tuple[int, ...]) -> list[float]:
    """The best of the first ``b`` values, for each budget ``b``."""
    return [max(values[:b]) for b in budgets]


def ga_run(
    space: SearchSpace, fitness: Callable, seed: int, budgets: tuple[int, ...], settings: dict[str, Any]
) -> tuple[list[float], list[int]]:
    """Drive the GA until it has evaluated ``max(budgets)`` distinct settings; repeats come from its cache.

    :return: the best of the first ``b`` distinct settings, and how many candidates (``ga-tune``'s journal lines,
        repeats included) the GA had asked by then, for each budget ``b``
    """
    ga = GeneticAlgorithm(space, generations=10**9, seed=seed, **settings)
    cache: dict[str, float] = {}
    values: list[float] = []
    asked_at: list[int] = []  # candidates asked when the n-th distinct setting was evaluated
    asked = 0
    while len(values) < max(budgets) and asked < 100 * max(budgets):
        for candidate in ga.ask():
            asked += 1
            params = space.decode(candidate.genome)
            key = space.setting_key(params)
            if key not in cache:
                cache[key] = fitness(params)
                values.append(cache[key])
                asked_at.append(asked)
            ga.tell(candidate.eval_id, cache[key])
    return best_curve(values, budgets), [asked_at[b - 1] for b in budgets]


def random_run(space: SearchSpace, fitness: Callable, seed: int, budgets: tuple[int, ...]) -> list[float]:
    """Uniform random search over each gene's levels, distinct settings only."""
    rng = np.random.default_rng(10_000 + seed)
    seen: set[str] = set()
    values: list[float] = []
    while len(values) < max(budgets):
        params = {g.name: g.value(int(rng.integers(g.n_levels))) for g in space.genes}
        key = space.setting_key(params)
        if key not in seen:
            seen.add(key)
            values.append(fitness(params))
    return best_curve(values, budgets)


def tpe_run(space: SearchSpace, fitness: Callable, seed: int, budgets: tuple[int, ...]) -> list[float]:
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)

    def objective(trial: Any) -> float:
        params = {}
        for gene in space.genes:
            if isinstance(gene, FloatGene):
                params[gene.name] = gene.value(gene.index(trial.suggest_float(gene.name, gene.low, gene.high, step=gene.step)))
            elif isinstance(gene, IntGene):
                params[gene.name] = trial.suggest_int(gene.name, gene.low, gene.high, step=gene.step)
            elif isinstance(gene, LogFloatGene):
                params[gene.name] = gene.value(gene.index(trial.suggest_float(gene.name, gene.low, gene.high, log=True)))
            else:
                params[gene.name] = trial.suggest_categorical(gene.name, list(gene.choices))
        return fitness(params)

    study = optuna.create_study(direction="maximize", sampler=optuna.samplers.TPESampler(seed=seed))
    study.optimize(objective, n_trials=max(budgets))
    return best_curve([t.value for t in study.trials], budgets)


def ga_defaults() -> dict[str, Any]:
    """The GA settings of a default ``ga-tune`` run (the budget aside)."""
    config = TuneConfig(target="-")
    keys = ("mode", "population", "pairs", "elitism", "pressure", "swap", "mutation_rate")
    return {k: getattr(config, k) for k in keys}


def paper_settings() -> tuple[dict[str, Any], SearchSpace]:
    preset = PRESETS["paper"]
    keys = ("mode", "population", "pairs", "elitism", "pressure", "swap", "mutation_rate")
    return {k: preset[k] for k in keys}, suite_space().with_encoding(preset["encoding"], preset["bits"])


def compare(runs: dict[str, np.ndarray], baseline: np.ndarray) -> dict[str, tuple[float, int, int]]:
    """``{method: (median best, seeds better than the baseline, seeds tied)}``."""
    return {
        name: (float(np.median(best)), int((best > baseline).sum()), int((best == baseline).sum()))
        for name, best in runs.items()
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=20, help="seeds per method and function (default 20)")
    parser.add_argument("--no-tpe", action="store_true", help="leave out the Optuna TPE reference row")
    add_page_arguments(parser, "ga_quality")
    args = parser.parse_args()
    try:
        import optuna  # noqa: F401

        tpe = not args.no_tpe
    except ImportError:
        tpe = False
    defaults = ga_defaults()
    paper, paper_space = paper_settings()
    space = suite_space()
    began = time.perf_counter()
    load = os.getloadavg()[0]
    results: dict[str, dict[str, np.ndarray]] = {}
    candidates: dict[str, dict[str, list[list[int]]]] = {}  # function -> GA method -> per seed, per budget
    for name, (fitness, _) in FUNCTIONS.items():
        methods: dict[str, list[list[float]]] = {
            "GA (defaults)": [],
            "GA (defaults, 4 workers)": [],
            "GA (preset paper)": [],
            "random search": [],
        }
        if tpe:
            methods["Optuna TPE (reference)"] = []
        for seed in range(args.seeds):
            for method, method_space, settings in [
                ("GA (defaults)", space, defaults),
                ("GA (defaults, 4 workers)", space, {**defaults, "lag": 4}),
                ("GA (preset paper)", paper_space, paper),
            ]:
                curve, asked = ga_run(method_space, fitness, seed, BUDGETS, settings)
                methods[method].append(curve)
                candidates.setdefault(name, {}).setdefault(method, []).append(asked)
            methods["random search"].append(random_run(space, fitness, seed, BUDGETS))
            if tpe:
                methods["Optuna TPE (reference)"].append(tpe_run(space, fitness, seed, BUDGETS))
        results[name] = {method: np.array(runs) for method, runs in methods.items()}  # (seeds, budgets)
        print(f"{name}: done after {time.perf_counter() - began:.0f} s", flush=True)
    elapsed = time.perf_counter() - began

    lines = [
        f"Machine: {machine_description()} (1-minute load average {load:.1f} at the start). "
        f"Command: `python benchmarks/ga_quality.py`{' --no-tpe' if args.no_tpe else ''}; {elapsed:.0f} s. "
        f"{args.seeds} seeds per method and function; seed `s` of the GA and seed `s` of random search are paired.",
        "",
        "Space: `x`, `y` float -5..5 step 0.01; `n_layers` int 1..12; `batch` int 16..512 step 16; `lr` log 1e-5..1e-1, "
        f"41 levels; `optimizer` categorical, {len(CHOICES)} choices ({space.size:.3g} settings). GA defaults: "
        + ", ".join(f"{k} {'2 / bits' if v is None else v}" for k, v in defaults.items())
        + f", uniform decoding ({space.n_bits} bits). Preset paper: "
        + ", ".join(f"{k} {v}" for k, v in paper.items())
        + f", 11-bit clipped genes ({paper_space.n_bits} bits). Fitness is maximised (0 is an upper bound).",
        "",
        "The budget is distinct settings evaluated, for every method. The GA's candidates (its journal lines in "
        "`ga-tune`, repeats served from the journal included) are more: the last column gives their median over the "
        "seeds at each budget (`--generations` of a `ga-tune` run counts candidates).",
        "",
        "| function | budget | method | median best | better than random search on | GA candidates (median) |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    summary = []
    for name, (_, kind) in FUNCTIONS.items():
        runs = results[name]
        for b, budget in enumerate(BUDGETS):
            random_best = runs["random search"][:, b]
            stats = compare({m: r[:, b] for m, r in runs.items()}, random_best)
            for method, (median, wins, ties) in stats.items():
                share = "-" if method == "random search" else f"{wins} / {args.seeds} seeds ({100 * wins / args.seeds:.0f} %)"
                if ties and method != "random search":
                    share += f", {ties} tied"
                asked = candidates[name].get(method)
                count = "-" if asked is None else f"{np.median([a[b] for a in asked]):.0f}"
                lines.append(f"| {name} ({kind}) | {budget} | {method} | {median:.3f} | {share} | {count} |")
            median_ga, wins_ga, _ = stats["GA (defaults)"]
            summary.append((name, budget, median_ga, stats["random search"][0], wins_ga))
    missed = [
        f"{n} at {b} ({w} / {args.seeds} seeds)" for n, b, ga, rs, w in summary if not (ga > rs and w >= 0.6 * args.seeds)
    ]
    lines += [
        "",
        f"The GA at its defaults has the higher median best and is better on at least 60 % of the seeds in "
        f"{len(summary) - len(missed)} of the {len(summary)} function-budget cases"
        + ("." if not missed else "; not in: " + ", ".join(missed) + "."),
    ]
    if tpe:
        ahead = [
            f"{name} at {budget}"
            for name in FUNCTIONS
            for b, budget in enumerate(BUDGETS)
            if np.median(results[name]["Optuna TPE (reference)"][:, b]) > np.median(results[name]["GA (defaults)"][:, b])
        ]
        lines[-1] += (
            f" The Optuna TPE reference has a higher median best than the GA at its defaults in {len(ahead)} of the "
            f"{len(summary)} cases" + (f" ({', '.join(ahead)})." if ahead else ".")
        )
    write_pages(args, "ga_quality", "ga_tune search quality: GA vs random search", "\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
