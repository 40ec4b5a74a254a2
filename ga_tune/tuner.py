"""The tuning loop: ask the GA, evaluate in the executor, journal each result, tell the GA, checkpoint.

A run directory holds::

    config.yaml       the resolved settings (target options and search space filled in)
    journal.jsonl     one line per candidate told to the GA, appended as each finishes
    checkpoint.json   the GA state and its RNG, replaced atomically after every ask and every completed step
    best.yaml         the best parameters so far, as rl-zoo3 hyperparameters for the RL targets

Resume is exact: the checkpoint written right after an ask holds the pending batch; on resume the candidates of that
batch already in the journal are told from it and only the others run, so no finished evaluation is lost or
repeated. A chromosome seen before is served from the journal (a ``cached`` line that names its source) unless
``reevaluate`` is set.
"""

from __future__ import annotations

import json
import math
import time
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from tqdm.auto import tqdm

from ga_tune.config import TuneConfig
from ga_tune.engine import Candidate, GeneticAlgorithm
from ga_tune.errors import ConfigError
from ga_tune.executors import EvalResult, EvalTask, make_executor
from ga_tune.journal import Journal, atomic_write_text
from ga_tune.space import SearchSpace
from ga_tune.targets import Target, TargetSpec, get_target


class RunDirectory:
    """The files of one run (see the module docstring)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.config = self.path / "config.yaml"
        self.journal = self.path / "journal.jsonl"
        self.checkpoint = self.path / "checkpoint.json"
        self.best = self.path / "best.yaml"
        self.report = self.path / "report"

    def read_config(self) -> TuneConfig:
        if not self.config.exists():
            raise ConfigError(f"{str(self.path)!r} is not a ga-tune run directory (no config.yaml)")
        return TuneConfig.from_yaml(self.config)


@dataclass(frozen=True)
class RunSummary:
    run_dir: Path
    evaluations: int  # candidates told, cached ones included
    failed: int
    best_fitness: float | None
    best_params: dict[str, Any] | None
    first_error: str | None = None  # the first line of the first failed evaluation's error


def resolve(config: TuneConfig) -> tuple[TargetSpec, Target, SearchSpace, dict[str, Any]]:
    """Load the target, build it from its options and find the search space; every problem is a ``ConfigError``."""
    spec = get_target(config.target)
    defaults = spec.option_defaults()
    unknown = sorted(set(config.target_options) - set(defaults))
    if unknown:
        raise ConfigError(f"unknown options {unknown} for target {spec.name!r}; its options: {', '.join(defaults) or 'none'}")
    options = {**defaults, **config.target_options}
    try:
        target = spec.make(**options)
        if config.space is not None:
            space = SearchSpace.from_dict(config.space)
        elif spec.default_space is not None:
            space = spec.default_space(**options)
        else:
            raise ConfigError(f"target {spec.name!r} has no default search space; give one with --space FILE")
        if spec.check_space is not None:
            spec.check_space(space, **options)
        if config.bits is not None:
            space = space.with_bits(config.bits)
    except ConfigError:
        raise
    except (ValueError, TypeError) as error:
        raise ConfigError(f"target {spec.name!r}: {error}") from None
    return spec, target, space, options


def _ga(config: TuneConfig, space: SearchSpace) -> GeneticAlgorithm:
    return GeneticAlgorithm(
        space,
        population=config.population,
        generations=config.generations,
        mode=config.mode,
        pairs=config.pairs,
        elitism=config.elitism,
        pressure=config.pressure,
        swap=config.swap,
        mutation_rate=config.mutation_rate,
        seed=config.seed,
    )


def ga_fitness(record: dict[str, Any]) -> float:
    """The fitness the GA is told for a journal record: failures rank below everything."""
    return record["fitness"] if record["status"] == "ok" else -math.inf


def _record(candidate: Candidate, params: dict, generation: int, result: EvalResult) -> dict[str, Any]:
    return {
        "eval_id": candidate.eval_id,
        "generation": generation,
        "genome": candidate.key,
        "params": params,
        "seed": candidate.seed,
        "origin": candidate.origin,
        "status": result.status,
        "fitness": result.fitness,
        "fitness_per_seed": result.fitness_per_seed,
        "metrics": result.metrics,
        "error": result.error,
        "wall_time": result.wall_time,
        "worker": result.worker,
        "finished_at": time.time(),
        "cached_from": None,
    }


def _cached(candidate: Candidate, generation: int, source: dict[str, Any]) -> dict[str, Any]:
    return {
        **source,
        "eval_id": candidate.eval_id,
        "generation": generation,
        "seed": candidate.seed,
        "origin": candidate.origin,
        "wall_time": 0.0,
        "finished_at": time.time(),
        "cached_from": source["eval_id"] if source["cached_from"] is None else source["cached_from"],
    }


def best_record(records: list[dict[str, Any]]) -> dict[str, Any] | None:
    """The first record with the highest fitness among the successful ones."""
    ok = [r for r in records if r["status"] == "ok"]
    return max(ok, key=lambda r: (r["fitness"], -r["eval_id"])) if ok else None


def write_best(run: RunDirectory, config: TuneConfig, target: Target, record: dict[str, Any]) -> None:
    best_config = getattr(target, "best_config", None)
    document = best_config(record["params"]) if callable(best_config) else {config.target: record["params"]}
    header = (
        f"# ga-tune best of {run.path}: fitness {record['fitness']:.6g} at evaluation {record['eval_id']}\n"
        f"# params {json.dumps(record['params'])}\n"
    )
    atomic_write_text(run.best, header + yaml.safe_dump(document, sort_keys=False))


def _write_checkpoint(run: RunDirectory, ga: GeneticAlgorithm) -> None:
    atomic_write_text(run.checkpoint, json.dumps({"saved_at": time.time(), "ga": ga.state_dict()}))


def start(out: str | Path, config: TuneConfig, *, progress: bool = True) -> RunSummary:
    """Start a new run in ``out`` (which must not hold one already) and run it to the end."""
    run = RunDirectory(out)
    if run.config.exists():
        raise ConfigError(
            f"{str(run.path)!r} already holds a run; continue it with `ga-tune resume {run.path}` or pick another --out"
        )
    _, _, space, options = resolve(config)
    run.path.mkdir(parents=True, exist_ok=True)
    resolved = {**config.to_dict(), "target_options": options, "space": space.to_dict()}
    atomic_write_text(run.config, yaml.safe_dump(resolved, sort_keys=False))
    return _run(run, TuneConfig.from_dict(resolved), progress=progress)


def resume(out: str | Path, *, progress: bool = True, **overrides: Any) -> RunSummary:
    """Continue the run in ``out`` from its checkpoint and journal; ``overrides`` may change how it executes
    (``executor``, ``workers``, ``dask_address``, ``timeout``), not what it searches."""
    run = RunDirectory(out)
    config = run.read_config()
    allowed = {"executor", "workers", "dask_address", "timeout"}
    if set(overrides) - allowed:
        raise ConfigError(f"resume can only change {sorted(allowed)}, not {sorted(set(overrides) - allowed)}")
    config = TuneConfig.from_dict({**config.to_dict(), **{k: v for k, v in overrides.items() if v is not None}})
    return _run(run, config, progress=progress)


def _run(run: RunDirectory, config: TuneConfig, *, progress: bool) -> RunSummary:
    spec, target, space, _ = resolve(config)
    ga = _ga(config, space)
    if run.checkpoint.exists():
        ga.load_state_dict(json.loads(run.checkpoint.read_text())["ga"])
    journal = Journal(run.journal)
    records = {r["eval_id"]: r for r in journal.records()}
    cache = {r["genome"]: r for r in records.values() if r["status"] == "ok" and r["cached_from"] is None}

    def finish(record: dict[str, Any]) -> None:
        journal.append(record)
        records[record["eval_id"]] = record
        ga.tell(record["eval_id"], ga_fitness(record))
        bar.update()
        if ga.best is not None and math.isfinite(ga.best[1]):
            bar.set_postfix(best=f"{ga.best[1]:.4g}", failed=sum(r["status"] != "ok" for r in records.values()))

    executor = make_executor(
        config.executor, workers=config.workers, timeout=config.timeout, address=config.dask_address, preload=spec.preload
    )
    bar = tqdm(
        total=ga.total_evaluations, initial=len(records), unit="eval", desc=f"ga-tune {spec.name}", disable=not progress
    )
    try:
        while not ga.finished:
            batch = ga.pending or ga.ask()
            _write_checkpoint(run, ga)
            generation = ga.generation + (ga.population is not None)
            to_run: list[Candidate] = []
            duplicates: dict[str, list[Candidate]] = defaultdict(list)
            for candidate in [c for c in batch if c.eval_id not in ga.told]:
                if candidate.eval_id in records:  # finished before a crash: already counted by the bar
                    ga.tell(candidate.eval_id, ga_fitness(records[candidate.eval_id]))
                elif not config.reevaluate and candidate.key in cache:
                    finish(_cached(candidate, generation, cache[candidate.key]))
                elif not config.reevaluate and any(c.key == candidate.key for c in to_run):
                    duplicates[candidate.key].append(candidate)
                else:
                    to_run.append(candidate)
            by_id = {c.eval_id: c for c in to_run}
            tasks = [
                EvalTask(c.eval_id, target, space.decode(c.genome), tuple(c.seed + j for j in range(config.seeds_per_eval)))
                for c in to_run
            ]
            for result in executor.run(tasks):
                candidate = by_id[result.eval_id]
                record = _record(candidate, space.decode(candidate.genome), generation, result)
                if record["status"] == "ok":
                    cache[candidate.key] = record
                finish(record)
                for duplicate in duplicates.pop(candidate.key, []):
                    finish(_cached(duplicate, generation, record))
            _write_checkpoint(run, ga)
            best = best_record(list(records.values()))
            if best is not None:
                write_best(run, config, target, best)
    finally:
        bar.close()
        executor.close()
    best = best_record(list(records.values()))
    return RunSummary(
        run_dir=run.path,
        evaluations=len(records),
        failed=sum(r["status"] != "ok" for r in records.values()),
        best_fitness=None if best is None else best["fitness"],
        best_params=None if best is None else best["params"],
        first_error=next((r["error"].splitlines()[0] for r in records.values() if r.get("error")), None),
    )
