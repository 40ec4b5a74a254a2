"""The tuning loop: ask the GA, evaluate in the executor, journal each result, tell the GA, checkpoint.

A run directory holds::

    config.yaml       the resolved settings (target options and search space, each gene's bits included)
    journal.jsonl     one line per candidate told to the GA, appended as each finishes
    checkpoint.json   the GA state and its RNG, replaced atomically after every ask and every result
    lags.json         the steady-state lag (the number of workers) from each eval_id on: a resume may change it
    best.yaml         the best parameters so far, as rl-zoo3 hyperparameters for the RL targets
    ga-tune.lock      names the process running the run (see :class:`~ga_tune.journal.RunLock`)

Resume is exact: the checkpoint written right after an ask holds the pending candidates; on resume those already
in the journal are told from it and only the others run, so no finished evaluation is lost or repeated. A
candidate whose setting (decoded values) was evaluated before is served from the journal (a line whose
``cached_from`` names its source) unless the fitness is noisy (``seeds_per_eval`` > 1, or ``reevaluate``).
Nothing is written before every input has been checked: a bad one is a :class:`~ga_tune.errors.ConfigError`.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from tqdm.auto import tqdm

from ga_tune.config import TuneConfig
from ga_tune.engine import Candidate, GeneticAlgorithm, default_mutation_rate
from ga_tune.errors import ConfigError, read_yaml
from ga_tune.executors import EvalResult, EvalTask, Executor, make_executor
from ga_tune.journal import Journal, RunLock, atomic_write_text, live_holder
from ga_tune.space import SearchSpace
from ga_tune.targets import Target, TargetSpec, get_target


class RunDirectory:
    """The files of one run (see the module docstring). Reading them never changes them."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.config = self.path / "config.yaml"
        self.journal = self.path / "journal.jsonl"
        self.checkpoint = self.path / "checkpoint.json"
        self.best = self.path / "best.yaml"
        self.report = self.path / "report"
        self.dropped = self.path / "journal.dropped.jsonl"
        self.damaged_checkpoint = self.path / "checkpoint.damaged.json"
        self.lags = self.path / "lags.json"

    def read_config(self) -> TuneConfig:
        if self.path.exists() and not self.path.is_dir():
            raise ConfigError(f"{str(self.path)!r} is a file, not a ga-tune run directory; give the run's --out folder")
        if not self.config.exists():
            raise ConfigError(
                f"{str(self.path)!r} is not a ga-tune run directory (no config.yaml); give the run's --out folder"
            )
        data = read_yaml(self.config)
        if isinstance(data, dict) and "encoding" not in data:
            # Written before the uniform decoding existed: its genes decoded by clipping.
            data["encoding"] = "clip"
        return TuneConfig.from_dict(data, source=str(self.config))

    def read_checkpoint(self) -> dict[str, Any] | None:
        """The GA state of ``checkpoint.json`` (``None`` before the first ask)."""
        if not self.checkpoint.exists():
            return None
        fix = f"restore it, or rebuild it from the journal with `ga-tune resume {self.path} --repair`"
        try:
            state = json.loads(self.checkpoint.read_text())["ga"]
        except (OSError, ValueError, KeyError, TypeError) as error:
            raise ConfigError(f"{self.checkpoint} is damaged ({type(error).__name__}: {error}); {fix}") from None
        if not isinstance(state, dict) or not CHECKPOINT_KEYS <= set(state):
            raise ConfigError(f"{self.checkpoint} is not a ga-tune checkpoint; {fix}")
        return state

    def read_lags(self, workers: int) -> list[tuple[int, int]]:
        """The lag history ``[(first eval_id, lag), ...]`` of ``lags.json``; a run from before it ran with ``workers``."""
        if not self.lags.exists():
            return [(0, workers)]
        try:
            history = [(int(first), int(lag)) for first, lag in json.loads(self.lags.read_text())]
        except (OSError, ValueError, TypeError) as error:
            raise ConfigError(
                f"{self.lags} is damaged ({type(error).__name__}: {error}); restore it, or write "
                f"[[0, WORKERS]] into it with the --workers the run started with"
            ) from None
        if not history or history[0][0] != 0 or any(lag < 1 for _, lag in history):
            raise ConfigError(f"{self.lags} is not a lag history from eval_id 0; restore it, or write [[0, WORKERS]] into it")
        return history


#: the keys of the GA state in ``checkpoint.json``
CHECKPOINT_KEYS = frozenset({"n_bits", "next_eval_id", "population", "fitness", "pending", "told", "best", "rng"})


@dataclass(frozen=True)
class RunSummary:
    run_dir: Path
    evaluations: int  # candidates told, cached ones included
    failed: int
    best_fitness: float | None
    best_params: dict[str, Any] | None
    first_error: str | None = None  # the first line of the first failed evaluation's error
    startup_seconds: float = 0.0  # the executor's start-up (a Dask cluster), apart from the evaluations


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
        space = space.with_encoding(config.encoding, config.bits)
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


def _lag_at(history: list[tuple[int, int]], eval_id: int) -> int:
    return next(lag for first, lag in reversed(history) if first <= eval_id)


def _ask(ga: GeneticAlgorithm, history: list[tuple[int, int]], free: int | None) -> list[Candidate]:
    """Ask with the lag that candidate ``ga.next_eval_id`` was (or is) asked with, never across a change of lag."""
    ga.lag = _lag_at(history, ga.next_eval_id)
    change = next((first for first, _ in history if first > ga.next_eval_id), None)
    if change is not None:
        free = change - ga.next_eval_id if free is None else min(free, change - ga.next_eval_id)
    return ga.ask(free)


def _replay(
    run: RunDirectory, config: TuneConfig, space: SearchSpace, records: list[dict[str, Any]], history: list[tuple[int, int]]
) -> GeneticAlgorithm:
    """The GA told every journalled result it can be, in memory: the state a resume continues from when the
    checkpoint cannot be used. Candidates whose results are not in the journal stay pending (they run again).

    :raise ConfigError: the GA asks another chromosome than the journal holds (nothing has been changed on disk)
    """
    ga = _ga(config, space)
    by_id = {r["eval_id"]: r for r in records}
    while not ga.finished:
        asked = _ask(ga, history, None)
        if not asked:
            break  # the next candidates need results that are not in the journal: they run again
        for candidate in asked:
            record = by_id.get(candidate.eval_id)
            if record is None:
                continue
            if record["genome"] != candidate.key:
                raise ConfigError(
                    f"cannot rebuild the GA state of {run.path} from {run.journal}: evaluation {candidate.eval_id} is not "
                    f"the chromosome the GA asks again (the journal or {run.config} or {run.lags} was changed); restore "
                    "them, or start a new run with another --out"
                )
            ga.tell(candidate.eval_id, ga_fitness(record))
    return ga


def ga_fitness(record: dict[str, Any]) -> float:
    """The fitness the GA is told for a journal record: failures rank below everything."""
    return record["fitness"] if record["status"] == "ok" else -math.inf


def journal_record(candidate: Candidate, params: dict, generation: int | None, result: EvalResult) -> dict[str, Any]:
    """The journal line of ``candidate``'s evaluation (``generation`` None outside a GA, e.g. random search)."""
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


def _cached(candidate: Candidate, params: dict[str, Any], generation: int, source: dict[str, Any]) -> dict[str, Any]:
    """The record of a candidate whose setting ``source`` already evaluated (its genome may differ)."""
    return {
        **source,
        "eval_id": candidate.eval_id,
        "genome": candidate.key,
        "params": params,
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
    origin = "random first population" if record["origin"] == "random" and record["generation"] == 0 else record["origin"]
    header = (
        f"# ga-tune best of {run.path}: fitness {record['fitness']:.6g} at evaluation {record['eval_id']} "
        f"(generation {record['generation']}, {origin})\n"
        f"# params {json.dumps(record['params'])}\n"
    )
    atomic_write_text(run.best, header + yaml.safe_dump(document, sort_keys=False))


def _write_checkpoint(run: RunDirectory, ga: GeneticAlgorithm) -> None:
    atomic_write_text(run.checkpoint, json.dumps({"saved_at": time.time(), "ga": ga.state_dict()}))


def _say(message: str) -> None:
    print(f"ga-tune: {message}", file=sys.stderr)


def _check_out(path: Path, *, locked: bool = False) -> None:
    """A new run can be created at ``path``: not a file, no run there yet (live or not), and a writable folder above.

    :param locked: this process holds the run folder's lock (so a live run there would be its own)
    """
    try:
        if path.exists() and not path.is_dir():
            raise ConfigError(f"--out {str(path)!r} is a file, not a folder; pick another --out")
        holder = None if locked else live_holder(path)
        if holder is not None:
            raise ConfigError(
                f"{str(path)!r} holds a live run: ga-tune process {holder} is running it; wait for it to end (or stop "
                "it), or pick another --out"
            )
        if (path / "config.yaml").exists():
            raise ConfigError(
                f"{str(path)!r} already holds a run; continue it with `ga-tune resume {path}` or pick another --out"
            )
        existing = next(p for p in [path, *path.absolute().parents] if p.exists())
    except OSError as error:
        # e.g. a folder above --out that this user may not read: Path.exists raises instead of saying False
        raise ConfigError(
            f"--out {str(path)!r}: cannot look into {error.filename}: {error.strerror}; pick another --out"
        ) from None
    if not existing.is_dir():
        raise ConfigError(f"--out {str(path)!r}: {str(existing)!r} is a file, not a folder; pick another --out")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise ConfigError(
            f"--out {str(path)!r}: cannot create a folder in {str(existing)!r} (not writable); pick another --out"
        )


def start(out: str | Path, config: TuneConfig, *, progress: bool = True, executor: Executor | None = None) -> RunSummary:
    """Start a new run in ``out`` (which must not hold one already) and run it to the end.

    Every check (settings, target, search space, ``out``, the executor) comes before anything is written, so a
    :class:`~ga_tune.errors.ConfigError` leaves the disk as it was.

    :param executor: one to use instead of the config's (e.g. ``DaskExecutor(client=my_client)``); left open
    """
    run = RunDirectory(out)
    _check_out(run.path)
    spec, target, space, options = resolve(config)
    own = executor is None
    executor = _executor(config, spec) if own else executor
    resolved = TuneConfig.from_dict(
        {
            **config.to_dict(),
            "target_options": options,
            "space": space.to_dict(resolved=True),
            # the numbers the run uses, so that config.yaml says them and a resume cannot compute others
            "mutation_rate": default_mutation_rate(space.n_bits) if config.mutation_rate is None else config.mutation_rate,
            "workers": executor.slots if config.workers is None else config.workers,
        }
    )
    _warn_workers(resolved, executor)
    try:
        try:
            run.path.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise ConfigError(
                f"cannot create the run folder {str(run.path)!r}: {error.strerror}; pick another --out"
            ) from None
        with RunLock(run.path):
            _check_out(run.path, locked=True)  # another process may have started a run here since the first check
            atomic_write_text(run.config, yaml.safe_dump(resolved.to_dict(), sort_keys=False))
            return _run(run, resolved, spec, target, space, executor, [], None, [], progress=progress)
    finally:
        if own:
            executor.close()
        else:
            executor.cancel()


def resume(
    out: str | Path,
    *,
    progress: bool = True,
    repair: bool = False,
    executor: Executor | str | None = None,
    **overrides: Any,
) -> RunSummary:
    """Continue the run in ``out`` from its checkpoint and journal; ``overrides`` may change how it executes
    (``executor``, ``workers``, ``dask_address``, ``timeout``), not what it searches.

    A damaged run folder (a bad journal line, a damaged checkpoint, a config.yaml that no longer matches the
    journal) is a :class:`~ga_tune.errors.ConfigError` and nothing is changed. With ``repair``, the GA state is
    rebuilt by replaying the GA over the journal (it is deterministic for its seed and lag history), and only once
    that replay matches the journal: bad journal lines are moved to ``journal.dropped.jsonl`` (their evaluations run
    again) and a damaged checkpoint to ``checkpoint.damaged.json``, each after saying so. ``executor`` is as for
    :func:`start`, or the name of the kind to build instead of the run's (``ga-tune resume --executor serial``).
    """
    if isinstance(executor, str):  # a kind, not an executor: an override like the workers
        overrides["executor"], executor = executor, None
    run = RunDirectory(out)
    stored = run.read_config()
    allowed = {"executor", "workers", "dask_address", "timeout"}
    if set(overrides) - allowed:
        raise ConfigError(f"resume can only change {sorted(allowed)}, not {sorted(set(overrides) - allowed)}")
    config = TuneConfig.from_dict({**stored.to_dict(), **{k: v for k, v in overrides.items() if v is not None}})
    try:
        spec, target, space, _ = resolve(config)
    except ConfigError as error:
        raise ConfigError(f"{run.config}: {error}") from None
    with RunLock(run.path) as lock:
        own = executor is None
        try:
            journal = Journal(run.journal)
            records, bad = journal.scan()
            if bad and not repair:
                journal.records()  # raises, naming the first bad line
            state, damaged = _usable_checkpoint(run, config, space, repair)
            _check_records(run, space, records)
            # the lag of the candidates asked so far: a run from before lags.json ran with the workers it started with
            history = run.read_lags(stored.workers or 1)
            if state is None or bad:
                # Also with an intact checkpoint when lines are dropped: it holds their results, which must run again.
                state = _replay(run, config, space, records, history).state_dict()
            executor = _executor(config, spec) if own else executor
        except BaseException:
            lock.discard()  # a rejected resume leaves the folder as it found it
            raise
        try:
            if config.workers is None:
                config = TuneConfig.from_dict({**config.to_dict(), "workers": executor.slots})
            _warn_workers(config, executor)
            if bad:
                for number, _, problem in bad:
                    _say(f"dropping {run.journal} line {number} ({problem}); it is kept in {run.dropped}")
                journal.drop_lines({number for number, _, _ in bad}, run.dropped)
                _say(f"rebuilt the GA state from {run.journal}, so that the dropped evaluations run again")
            if damaged and run.checkpoint.exists():
                os.replace(run.checkpoint, run.damaged_checkpoint)
                _say(
                    f"{run.checkpoint} is damaged: moved to {run.damaged_checkpoint}; rebuilding the GA state from "
                    f"{run.journal}"
                )
            journal.drop_torn_tail()
            return _run(run, config, spec, target, space, executor, records, state, history, progress=progress)
        finally:
            if own:
                executor.close()
            else:
                executor.cancel()


def _usable_checkpoint(
    run: RunDirectory, config: TuneConfig, space: SearchSpace, repair: bool
) -> tuple[dict[str, Any] | None, bool]:
    """The checkpoint's GA state if it can be used (``None`` before the first ask), and whether it is damaged.

    :raise ConfigError: it is damaged and not ``repair``, or it does not fit ``config.yaml``
    """
    try:
        state = run.read_checkpoint()
    except ConfigError:
        if not repair:
            raise
        return None, True
    if state is not None and state["n_bits"] != space.n_bits:
        raise _edited(run, f"{run.checkpoint} holds {state['n_bits']}-bit chromosomes, the space gives {space.n_bits}")
    if state is not None and state["population"] is not None and len(state["population"]) != config.population:
        raise _edited(run, f"{run.checkpoint} holds {len(state['population'])} members, population={config.population}")
    try:
        if state is not None:
            _ga(config, space).load_state_dict(state)  # a trial: a damaged state fails here, before any write
    except (ValueError, KeyError, TypeError, IndexError, AttributeError) as error:
        if not repair:
            raise ConfigError(
                f"{run.checkpoint} is damaged ({type(error).__name__}: {error}); restore it, or rebuild it from the "
                f"journal with `ga-tune resume {run.path} --repair`"
            ) from None
        return None, True
    return state, False


def _edited(run: RunDirectory, detail: str) -> ConfigError:
    return ConfigError(
        f"{run.config} no longer matches the run ({detail}): it was edited after the run started; undo the edit "
        "(a resume cannot change the search space or the GA), or start a new run with another --out"
    )


def _check_records(run: RunDirectory, space: SearchSpace, records: list[dict[str, Any]]) -> None:
    for record in records:
        if len(record["genome"]) != space.n_bits or set(record["params"]) != set(space.names):
            raise _edited(
                run,
                f"evaluation {record['eval_id']} has a {len(record['genome'])}-bit chromosome with genes "
                f"{sorted(record['params'])}, the space gives {space.n_bits} bits with genes {sorted(space.names)}",
            )


def _executor(config: TuneConfig, spec: TargetSpec) -> Executor:
    return make_executor(
        config.executor,
        workers=config.workers or 1,
        timeout=config.timeout,
        address=config.dask_address,
        preload=spec.preload,
    )


def _warn_workers(config: TuneConfig, executor: Executor) -> None:
    """Say when workers idle, or are so many that the steady-state GA hardly evolves (one line each)."""
    workers = config.workers
    if executor.slots > workers:
        _say(
            f"warning: --workers {workers} on an executor with {executor.slots} slots: {executor.slots - workers} "
            f"will idle; give --workers {executor.slots}"
        )
    children = config.generations * 2 * config.pairs
    if config.mode == "steady-state":
        if children and workers > 1 and workers >= min(config.population, children):  # (lag 1 is sequential)
            _say(
                f"warning: --workers {workers} >= the population ({config.population}) or the children ({children}): "
                f"each child is bred before the results of the {workers} children before it are in, so selection "
                "hardly sees any child and the run is close to random search; use fewer workers than both (or a "
                "larger --population and more --generations)"
            )
        return
    step = config.population - config.elitism if config.mode == "generational" else 2 * config.pairs
    if workers > min(step, config.population):
        _say(
            f"warning: --workers {workers}, but a {config.mode} step runs at most {min(step, config.population)} "
            "evaluations at once: the rest idle"
        )


def _run(
    run: RunDirectory,
    config: TuneConfig,
    spec: TargetSpec,
    target: Target,
    space: SearchSpace,
    executor: Executor,
    journalled: list[dict[str, Any]],
    state: dict[str, Any] | None,
    history: list[tuple[int, int]],
    *,
    progress: bool,
) -> RunSummary:
    """Run the GA to the end from ``state`` (``None``: the start) over the ``journalled`` records.

    :param history: the lag history so far (see :meth:`RunDirectory.read_lags`); ``config.workers`` is the lag of
        every candidate asked from now on, and is added to ``lags.json`` before the first of them
    """
    ga = _ga(config, space)
    if state is not None:
        ga.load_state_dict(state)
    journal = Journal(run.journal)
    records = {r["eval_id"]: r for r in journalled}
    first_new = max(ga.next_eval_id, 1 + max(records, default=-1))  # no candidate from here on was asked yet
    history = [(first, lag) for first, lag in history if first < first_new]  # later entries never took effect
    if not history or history[-1][1] != config.workers:
        history.append((first_new, config.workers))
        atomic_write_text(run.lags, json.dumps(history))
    finished_before = ga.finished
    # A setting already evaluated is served from the journal (a line with cached_from), unless the fitness is noisy.
    reuse = not config.reevaluate and config.seeds_per_eval == 1
    cache = {space.setting_key(r["params"]): r for r in records.values() if r["status"] == "ok" and r["cached_from"] is None}
    best_so_far = best_record(list(records.values()))

    def finish(record: dict[str, Any]) -> None:
        journal.append(record)
        records[record["eval_id"]] = record
        ga.tell(record["eval_id"], ga_fitness(record))
        bar.update()
        if ga.best is not None and math.isfinite(ga.best[1]):
            bar.set_postfix(best=f"{ga.best[1]:.4g}", failed=sum(r["status"] != "ok" for r in records.values()))

    running: dict[int, Candidate] = {}  # submitted to the executor
    running_setting: dict[str, int] = {}  # setting key -> the eval_id evaluating it
    waiting: dict[str, list[Candidate]] = defaultdict(list)  # candidates whose setting is being evaluated

    def dispatch(candidate: Candidate) -> None:
        params = space.decode(candidate.genome)
        key = space.setting_key(params)
        if candidate.eval_id in records:  # finished before a crash: already journalled and counted by the bar
            if records[candidate.eval_id]["genome"] != candidate.key:
                raise _edited(run, f"evaluation {candidate.eval_id} in the journal is not the one the GA asks")
            ga.tell(candidate.eval_id, ga_fitness(records[candidate.eval_id]))
        elif reuse and key in cache:
            finish(_cached(candidate, params, ga.generation_of(candidate.eval_id), cache[key]))
        elif reuse and key in running_setting:
            waiting[key].append(candidate)
        else:
            submit(candidate, params, key)

    def submit(candidate: Candidate, params: dict[str, Any], key: str) -> None:
        seeds = tuple(candidate.seed + j for j in range(config.seeds_per_eval))
        executor.submit(EvalTask(candidate.eval_id, target, params, seeds))
        running[candidate.eval_id] = candidate
        if reuse:
            running_setting[key] = candidate.eval_id

    bar = tqdm(
        total=ga.total_evaluations, initial=len(records), unit="eval", desc=f"ga-tune {spec.name}", disable=not progress
    )
    try:
        for candidate in [c for c in ga.pending if c.eval_id not in ga.told]:  # asked before an interruption
            dispatch(candidate)
        while not ga.finished:
            asked = _ask(ga, history, max(0, config.workers - len(running)))  # steady-state: a child per free worker
            if asked:
                _write_checkpoint(run, ga)  # holds the asked candidates before any of them runs
                for candidate in asked:
                    dispatch(candidate)
                continue
            if not running:
                raise RuntimeError(f"the GA asks nothing and nothing runs, at evaluation {ga.next_eval_id}")
            result = executor.next_result()
            candidate = running.pop(result.eval_id)
            params = space.decode(candidate.genome)
            key = space.setting_key(params)
            if running_setting.get(key) == result.eval_id:
                del running_setting[key]
            record = journal_record(candidate, params, ga.generation_of(candidate.eval_id), result)
            if record["status"] == "ok":
                cache[key] = record
            finish(record)
            for duplicate in waiting.pop(key, []):
                if record["status"] == "ok":
                    finish(_cached(duplicate, params, ga.generation_of(duplicate.eval_id), record))
                else:
                    # A failure is not the setting's result (a timeout, a crash, a bad seed): each gets its own run.
                    submit(duplicate, params, key)
            _write_checkpoint(run, ga)
            best = best_record([record, *([] if best_so_far is None else [best_so_far])])
            if best is not best_so_far:
                best_so_far = best
                write_best(run, config, target, best)
        if not finished_before or not run.checkpoint.exists():  # (a finished run's resume changes nothing)
            _write_checkpoint(run, ga)
    finally:
        bar.close()
    best = best_record(list(records.values()))
    return RunSummary(
        run_dir=run.path,
        evaluations=len(records),
        failed=sum(r["status"] != "ok" for r in records.values()),
        best_fitness=None if best is None else best["fitness"],
        best_params=None if best is None else best["params"],
        first_error=next((r["error"].splitlines()[0] for r in records.values() if r.get("error")), None),
        startup_seconds=executor.startup_seconds,
    )
