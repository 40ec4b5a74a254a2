"""GA-LIMO, shown: the GA tunes limo_py's five GA-LIMO parameters on hard synthetic sequences, uniform random search
gets the same number of evaluations on the same sequences beside it, and both picks are scored against the defaults
on held-out sequences of other world seeds and other presets.

    python benchmarks/ga_limo.py                                    # the documented run, into runs/ga_limo
    python benchmarks/ga_limo.py --out runs/ga_limo --write-docs    # the same (resumed), also docs/results/ga_limo.md
    python benchmarks/ga_limo.py --evaluations 24 --frames 150 --search-seeds 0 --out runs/ga_limo_small

What runs, in order; every step is journalled, so a killed run started again with the same flags loses no finished
evaluation and repeats none:

1. ``limo-synth``'s renderer (``limo_py.synth.write_sequence``) writes every tuning and held-out sequence into
   ``<out>/data`` (KITTI layout, ``sequences/<preset>_s<world seed>``), once: a complete render is kept.
2. Per search seed ``s``, the GA: ``ga-tune --target limo --sequences <tuning> --max-frames F --lengths ... --seed s
   --population P --generations G --workers W`` (through ``ga_tune.tuner``, the target from ga_tune's registry, every
   other GA setting at its default) into ``<out>/ga_seed<s>``; ``--evaluations`` is its budget ``P + 4 G`` candidates.
3. Per search seed, uniform random search into ``<out>/random_seed<s>/journal.jsonl``: each gene drawn uniformly over
   the levels of the same search space (the ``limo`` target's default), scored by the same ``LimoFitness`` on the same
   tuning sequences, as many distinct settings as the GA evaluated (a setting the GA had seen already is served from
   its journal and is no evaluation).
4. The defaults (``LimoConfig()``), each GA pick and each random-search pick (the best tuning fitness of a run) on
   every held-out sequence and, for reference, every tuning sequence, once per pipeline seed (``LimoConfig.seed``),
   journalled in ``<out>/checks.jsonl``.
5. The page ``<out>/ga_limo.md`` with its learning-curve plot in ``<out>/img/``; ``--write-docs`` also writes
   ``docs/results/ga_limo.md`` and ``docs/results/img/``. Only the block between the generated-by-the-script markers
   is rewritten; the text around it stays.

The fitness is ``limo``'s: 1 / mean KITTI t_err (%) over the tuning sequences, one pipeline seed per evaluation (drawn
by each method's generator). t_err is reported per sequence and per kind of sequence (urban, street, highway), never
as one mean across kinds.

The defaults: tune on ``00h:1`` (urban) and ``04h:1`` (street), hold out ``00h:2`` and ``05h:2`` (urban), ``04h:2``
(street) and ``01h:2`` (highway), 300 frames at half KITTI resolution; 40 evaluations per method and search seed
(the population of 20 and 5 iterations of 4 children), search seeds 0 and 1, pipeline seeds 0 and 1. On the 2-core
development machine beside other jobs (load average 5), the journals' wall times add up to 2.1 worker-hours for the
160 tuning evaluations and 0.4 for the 60 check runs; the six renders took about half an hour.
"""

from __future__ import annotations

import argparse
import fcntl
import json
import math
import os
import shutil
import signal
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _cli import UsageError, parse_seeds  # noqa: E402
from _machine import machine_description  # noqa: E402
from _odometry import load_average  # noqa: E402
from _page import DOCS_RESULTS, write_page  # noqa: E402

from ga_tune.config import DEFAULTS as GA_DEFAULTS  # noqa: E402
from ga_tune.config import TuneConfig  # noqa: E402
from ga_tune.engine import Candidate  # noqa: E402
from ga_tune.errors import ConfigError  # noqa: E402
from ga_tune.executors import EvalTask, make_executor  # noqa: E402
from ga_tune.journal import Journal, RecordKeys, atomic_write_text  # noqa: E402
from ga_tune.report import describe_origin  # noqa: E402
from ga_tune.space import SearchSpace  # noqa: E402
from ga_tune.targets import get_target  # noqa: E402
from ga_tune.tuner import RunDirectory, best_record, journal_record  # noqa: E402
from limo_py.metrics import KITTI_LENGTHS  # noqa: E402

NAME = "ga_limo"
PLOT = f"img/{NAME}_learning_curve.png"
DEFAULT_TUNING = "00h:1,04h:1"
DEFAULT_HELD_OUT = "00h:2,05h:2,04h:2,01h:2"
#: children per steady-state iteration of a default ga-tune run (2 x pairs): the unit of its budget after the population
STEP = 2 * GA_DEFAULTS["pairs"]
KINDS = ("urban", "street", "highway")

#: the keys every line of ``checks.jsonl`` has
CHECK_KEYS: RecordKeys = {
    "key": (lambda v: isinstance(v, str) and v.count("|") == 2, "a 'setting|sequence|seed' string"),
    "params": (lambda v: isinstance(v, dict), "a mapping"),
    "sequence": (lambda v: isinstance(v, str), "a sequence name"),
    "pipeline_seed": (lambda v: isinstance(v, int) and not isinstance(v, bool), "an integer"),
    "status": (lambda v: v in ("ok", "failed", "timeout", "killed"), "ok, failed, timeout or killed"),
}


class SearchFailed(Exception):
    """Every evaluation of a search failed (a mistake, not bad luck): one line on stderr and exit status 1."""


@dataclass(frozen=True)
class SequenceSpec:
    """A synthetic sequence: a ``limo-synth`` preset rendered from one world seed."""

    preset: str
    seed: int

    @property
    def name(self) -> str:
        return f"{self.preset}_s{self.seed}"

    @property
    def kind(self) -> str:
        from limo_py.synth import PRESETS

        return PRESETS[self.preset].kind

    def __str__(self) -> str:
        return f"{self.preset}:{self.seed}"


def parse_sequences(text: str, flag: str) -> list[SequenceSpec]:
    """
    :param text: comma-separated ``PRESET:WORLD_SEED`` items, e.g. ``00h:1,04h:1``
    :param flag: the flag's name, for the error
    :return: the sequences, in the order given
    :raises UsageError: an item that is not a known preset and a seed >= 0, or one given twice
    """
    from limo_py.synth import PRESETS

    specs = []
    for item in (part.strip() for part in text.split(",")):
        preset, _, seed = item.partition(":")
        if preset not in PRESETS or not seed.isdigit():
            raise UsageError(
                f"{flag} {text!r}: {item!r} is not PRESET:WORLD_SEED (presets {', '.join(sorted(PRESETS))}; seed an "
                "integer >= 0), e.g. 00h:1,04h:1"
            )
        specs.append(SequenceSpec(preset, int(seed)))
    if len(set(specs)) != len(specs):
        raise UsageError(f"{flag} {text!r}: a sequence is given twice")
    return specs


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ga_limo.py", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--evaluations",
        type=int,
        default=40,
        help=f"the GA's budget in candidates, the population plus a multiple of {STEP} (a default ga-tune iteration's "
        "children); random search gets as many evaluations as the GA's distinct settings (default 40)",
    )
    parser.add_argument(
        "--population",
        type=int,
        default=GA_DEFAULTS["population"],
        help=f"the GA's population (default {GA_DEFAULTS['population']}, ga-tune's; smaller only for a smoke test)",
    )
    parser.add_argument("--search-seeds", default="0,1", help="seeds of the GA and of random search, paired (default 0,1)")
    parser.add_argument("--pipeline-seeds", default="0,1", help="LimoConfig seeds of every check run (default 0,1)")
    parser.add_argument(
        "--tuning", default=DEFAULT_TUNING, help=f"tuning sequences PRESET:WORLD_SEED (default {DEFAULT_TUNING})"
    )
    parser.add_argument(
        "--held-out", default=DEFAULT_HELD_OUT, help=f"held-out sequences PRESET:WORLD_SEED (default {DEFAULT_HELD_OUT})"
    )
    parser.add_argument("--frames", type=int, default=300, help="frames per sequence, 10 Hz (default 300)")
    parser.add_argument("--scale", type=float, default=0.5, help="image scale, 1 is KITTI's 1241x376 (default 0.5)")
    parser.add_argument("--supersampling", type=int, default=2, help="rays per pixel side when rendering (default 2)")
    parser.add_argument("--azimuth-samples", type=int, default=2048, help="lidar samples per revolution (default 2048)")
    parser.add_argument(
        "--lengths",
        type=float,
        nargs="+",
        default=list(KITTI_LENGTHS),
        help="devkit segment lengths in m (default 100 .. 800; each sequence uses those shorter than its path)",
    )
    parser.add_argument("--workers", type=int, default=2, help="evaluations at once, and the GA's lag (default 2)")
    parser.add_argument(
        "--executor", choices=("process", "serial"), default="process", help="process (isolated, default) or serial"
    )
    parser.add_argument("--out", default="runs/ga_limo", help="folder for everything the run writes (default runs/ga_limo)")
    parser.add_argument(
        "--write-docs", action="store_true", help="also write docs/results/ga_limo.md and its plot in docs/results/img/"
    )
    return parser


@dataclass
class Settings:
    """The checked command line."""

    evaluations: int
    population: int
    generations: int
    search_seeds: list[int]
    pipeline_seeds: list[int]
    tuning: list[SequenceSpec]
    held_out: list[SequenceSpec]
    frames: int
    scale: float
    supersampling: int
    azimuth_samples: int
    lengths: list[float]
    workers: int
    executor: str
    out: Path
    write_docs: bool

    @property
    def data(self) -> Path:
        return self.out / "data"

    def sequence_dir(self, spec: SequenceSpec) -> Path:
        return (self.data / "sequences" / spec.name).absolute()

    def search_key(self) -> dict[str, Any]:
        """What the searches' results depend on: a rerun into the same ``--out`` must not change it."""
        return {
            "tuning": [str(s) for s in self.tuning],
            "frames": self.frames,
            "scale": self.scale,
            "supersampling": self.supersampling,
            "azimuth_samples": self.azimuth_samples,
            "lengths": self.lengths,
            "evaluations": self.evaluations,
            "population": self.population,
        }


def parse_settings(argv: Sequence[str] | None) -> Settings:
    """:raises UsageError: for any flag out of range; argparse itself exits 2 for malformed ones"""
    args = build_parser().parse_args(argv)
    for flag, value, low in (
        ("--frames", args.frames, 2),
        ("--workers", args.workers, 1),
        ("--population", args.population, 2),
    ):
        if value < low:
            raise UsageError(f"{flag} {value}: must be >= {low}")
    if not 0.05 <= args.scale <= 2.0:
        raise UsageError(f"--scale {args.scale}: must be in [0.05, 2]")
    if not 1 <= args.supersampling <= 4:
        raise UsageError(f"--supersampling {args.supersampling}: must be in 1..4")
    if args.azimuth_samples < 16:
        raise UsageError(f"--azimuth-samples {args.azimuth_samples}: must be >= 16")
    if min(args.lengths) <= 0:
        raise UsageError(f"--lengths {' '.join(map(str, args.lengths))}: every length must be > 0 m")
    extra = args.evaluations - args.population
    if extra < 0 or extra % STEP:
        below = args.population + max(0, extra // STEP) * STEP
        raise UsageError(
            f"--evaluations {args.evaluations}: the GA's budget is --population ({args.population}) plus a multiple of "
            f"{STEP} children; give {below} or {below + STEP}"
        )
    tuning, held_out = parse_sequences(args.tuning, "--tuning"), parse_sequences(args.held_out, "--held-out")
    shared = sorted(str(s) for s in set(tuning) & set(held_out))
    if shared:
        raise UsageError(f"--held-out shares {', '.join(shared)} with --tuning; held-out sequences must not be tuned on")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {args.out} is a file; give a folder")
    return Settings(
        evaluations=args.evaluations,
        population=args.population,
        generations=extra // STEP,
        search_seeds=parse_seeds(args.search_seeds, "--search-seeds"),
        pipeline_seeds=parse_seeds(args.pipeline_seeds, "--pipeline-seeds"),
        tuning=tuning,
        held_out=held_out,
        frames=args.frames,
        scale=args.scale,
        supersampling=args.supersampling,
        azimuth_samples=args.azimuth_samples,
        lengths=sorted(args.lengths),
        workers=args.workers,
        executor=args.executor,
        out=out,
        write_docs=args.write_docs,
    )


def check_out_folder(settings: Settings) -> None:
    """Keep ``<out>/settings.json``; a rerun with other search settings would mix two experiments in one folder.

    :raises UsageError: ``--out`` holds a run with other tuning sequences, frames, resolution, lengths or budget
    """
    path = settings.out / "settings.json"
    wanted = settings.search_key()
    if path.exists():
        stored = json.loads(path.read_text())
        changed = sorted(k for k in wanted if stored.get(k) != wanted[k])
        if changed:
            was = ", ".join(f"{k} {stored.get(k)!r}" for k in changed)
            raise UsageError(
                f"--out {settings.out} holds a run with other {', '.join(changed)} ({was}); give the same flags to resume "
                "it, or another --out"
            )
        return
    atomic_write_text(path, json.dumps(wanted, indent=1))


# ---------------------------------------------------------------------------------------------------- sequences


def ensure_sequences(settings: Settings) -> list[str]:
    """Render every sequence not yet complete in ``<out>/data``; :return: one note per sequence rendered now."""
    from limo_py.synth import SensorRig, write_sequence

    rig = SensorRig(scale=settings.scale, supersampling=settings.supersampling, azimuth_samples=settings.azimuth_samples)
    manifest_path = settings.data / "rendered.json"
    manifest = json.loads(manifest_path.read_text()) if manifest_path.exists() else {}
    notes = []
    for spec in [*settings.tuning, *settings.held_out]:
        wanted = {
            "preset": spec.preset,
            "seed": spec.seed,
            "frames": settings.frames,
            "image_size": list(rig.image_size),
            "supersampling": settings.supersampling,
            "azimuth_samples": settings.azimuth_samples,
        }
        # The manifest entry is written after the render ends: without it a folder is a killed render.
        if manifest.get(spec.name) == wanted and settings.sequence_dir(spec).is_dir():
            continue
        shutil.rmtree(settings.sequence_dir(spec), ignore_errors=True)
        started = time.perf_counter()
        write_sequence(
            settings.data, preset=spec.preset, frames=settings.frames, seed=spec.seed, sequence=spec.name, rig=rig,
            progress=sys.stderr.isatty(),
        )  # fmt: skip
        seconds = (time.perf_counter() - started) / settings.frames
        print(f"{spec.name}: rendered at {seconds:.2f} s/frame", flush=True)
        notes.append(f"{spec.name} at {seconds:.2f} s/frame")
        manifest[spec.name] = wanted
        atomic_write_text(manifest_path, json.dumps(manifest, indent=1))
    return notes


def limo_space() -> SearchSpace:
    """The ``limo`` target's search space: the five GA-LIMO genes, as ``ga-tune --target limo`` searches them."""
    default_space = get_target("limo").default_space
    assert default_space is not None  # the limo target declares its space
    return default_space()


def limo_fitness(settings: Settings, specs: Sequence[SequenceSpec]) -> Any:
    """The ``limo`` target's fitness over ``specs``, built as ``ga-tune --target limo`` builds it.

    :raises UsageError: a sequence it cannot score (e.g. a path shorter than every segment length)
    """
    spec = get_target("limo")
    try:
        return spec.make(**{**spec.option_defaults(), **limo_options(settings, specs)})
    except ValueError as error:
        raise UsageError(str(error)) from None


def limo_options(settings: Settings, specs: Sequence[SequenceSpec]) -> dict[str, Any]:
    """The ``limo`` target's options (its flags' dest names) for ``specs``."""
    return {
        "sequences": [str(settings.sequence_dir(s)) for s in specs],
        "max_frames": settings.frames,
        "lengths": list(settings.lengths),
    }


# ---------------------------------------------------------------------------------------------------- the searches


def run_ga(settings: Settings, seed: int) -> list[dict[str, Any]]:
    """The GA of search seed ``seed`` to its end, started or resumed from its run folder ``<out>/ga_seed<seed>``.

    :param settings: the command line
    :param seed: the GA's ``--seed``
    :return: its journal
    :raises SearchFailed: every evaluation failed
    """
    from ga_tune import tuner

    path = settings.out / f"ga_seed{seed}"
    progress = sys.stderr.isatty()
    if (path / "config.yaml").exists():
        summary = tuner.resume(path, progress=progress, executor=settings.executor, workers=settings.workers)
    else:
        config = TuneConfig(
            target="limo",
            target_options=limo_options(settings, settings.tuning),
            population=settings.population,
            generations=settings.generations,
            seed=seed,
            executor=settings.executor,
            workers=settings.workers,
        )
        summary = tuner.start(path, config, progress=progress)
    if summary.evaluations and summary.failed == summary.evaluations:
        raise SearchFailed(f"every GA evaluation of {path} failed, the first with: {summary.first_error}")
    return Journal(RunDirectory(path).journal).records()


def random_candidates(space: SearchSpace, seed: int, count: int) -> list[tuple[dict[str, Any], int]]:
    """``count`` distinct settings, each gene uniform over its levels, with a pipeline seed each (as the GA draws them).

    :param space: the search space
    :param seed: the search seed; the draws depend on it alone, so a resumed run asks the same candidates
    :param count: how many
    """
    rng = np.random.default_rng([seed, 1])  # apart from the GA's default_rng(seed)
    seen: set[str] = set()
    candidates: list[tuple[dict[str, Any], int]] = []
    while len(candidates) < count:
        params = {gene.name: gene.value(int(rng.integers(gene.n_levels))) for gene in space.genes}
        pipeline_seed = int(rng.integers(2**31 - 1))
        key = space.setting_key(params)
        if key not in seen:
            seen.add(key)
            candidates.append((params, pipeline_seed))
    return candidates


def run_random(settings: Settings, seed: int, count: int) -> list[dict[str, Any]]:
    """Random search: evaluations through the ``limo`` target, each journalled as it finishes (the fields of a ga-tune
    journal line) in ``<out>/random_seed<seed>/journal.jsonl``, so a rerun evaluates only those missing.

    :param settings: the command line
    :param seed: the search seed
    :param count: evaluations (the GA's distinct settings)
    :return: its journal, in drawing order
    """
    space = limo_space()
    folder = settings.out / f"random_seed{seed}"
    folder.mkdir(parents=True, exist_ok=True)
    journal = Journal(folder / "journal.jsonl", repair="an editor (one evaluation per line; a dropped one runs again)")
    candidates = random_candidates(space, seed, count)
    done = {r["eval_id"]: r for r in journal.records()}
    for eval_id, record in done.items():
        if eval_id >= count or record["params"] != candidates[eval_id][0]:
            raise UsageError(f"{journal.path}: evaluation {eval_id} is not the candidate this run draws; give another --out")
    todo = [i for i in range(count) if i not in done]
    if todo:
        fitness = limo_fitness(settings, settings.tuning)
        tasks = [EvalTask(i, fitness, candidates[i][0], (candidates[i][1],)) for i in todo]
        journal.drop_torn_tail()
        pool = make_executor(settings.executor, workers=settings.workers, preload=get_target("limo").preload)
        try:
            for result in pool.run(tasks):
                params, pipeline_seed = candidates[result.eval_id]
                candidate = Candidate(result.eval_id, space.encode(params), pipeline_seed, "random search")
                record = journal_record(candidate, params, None, result)
                journal.append(record)
                done[result.eval_id] = record
                print(f"random search seed {seed}: {len(done)} / {count}, fitness {result.fitness}", flush=True)
        finally:
            pool.close()
    return sorted(done.values(), key=lambda r: r["eval_id"])


def picks_of(runs: dict[int, dict[str, list[dict[str, Any]]]]) -> dict[str, dict[str, Any]]:
    """``"GA, search seed 0"`` (and so on) -> the parameters of that run's best tuning fitness (runs without a success
    have none)."""
    picks = {}
    for seed, methods in runs.items():
        for method, records in methods.items():
            best = best_record(records)
            if best is not None:
                picks[f"{method}, search seed {seed}"] = best["params"]
    return picks


def evaluated(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The real evaluations of a journal, in asking order: a line served from the journal (``cached_from``) is none."""
    return sorted((r for r in records if r["cached_from"] is None), key=lambda r: r["eval_id"])


# ---------------------------------------------------------------------------------------------------- the checks


def defaults_params() -> dict[str, Any]:
    """The five genes at their ``LimoConfig()`` values: with them the ``limo`` target runs the default configuration."""
    from limo_py.config import LimoConfig

    config = LimoConfig()
    return {name: config.get(name) for name in limo_space().names}


def check_key(params: dict[str, Any], sequence: str, pipeline_seed: int) -> str:
    """The identity of a check run: the same parameters on the same sequence with the same pipeline seed run once."""
    return f"{json.dumps(params, sort_keys=True)}|{sequence}|{pipeline_seed}"


def run_checks(settings: Settings, picks: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Every pick on every tuning and held-out sequence, once per pipeline seed, journalled in ``<out>/checks.jsonl``
    (a rerun runs only what is missing; the same parameters are run once whichever picks share them).

    :param picks: label -> the five parameters
    :return: key (:func:`check_key`) -> record
    """
    journal = Journal(settings.out / "checks.jsonl", record_keys=CHECK_KEYS, repair="an editor (one run per line)")
    done = {r["key"]: r for r in journal.records()}
    wanted: dict[str, tuple[dict[str, Any], SequenceSpec, int]] = {}
    for params in picks.values():
        for spec in [*settings.tuning, *settings.held_out]:
            for pipeline_seed in settings.pipeline_seeds:
                wanted.setdefault(check_key(params, spec.name, pipeline_seed), (params, spec, pipeline_seed))
    todo = [key for key in wanted if key not in done]
    if todo:
        fitness = {spec: limo_fitness(settings, [spec]) for spec in [*settings.tuning, *settings.held_out]}
        tasks = [EvalTask(i, fitness[wanted[key][1]], wanted[key][0], (wanted[key][2],)) for i, key in enumerate(todo)]
        journal.drop_torn_tail()
        pool = make_executor(settings.executor, workers=settings.workers, preload=get_target("limo").preload)
        try:
            for result in pool.run(tasks):
                key = todo[result.eval_id]
                params, spec, pipeline_seed = wanted[key]
                scores = result.metrics[0][spec.name] if result.status == "ok" else {}
                record = {
                    "key": key,
                    "params": params,
                    "sequence": spec.name,
                    "kind": spec.kind,
                    "pipeline_seed": pipeline_seed,
                    "status": result.status,
                    "t_err": scores.get("t_err_percent"),
                    "r_err": scores.get("r_err_deg_per_100m"),
                    "ape": scores.get("ape_rmse_m"),
                    "seconds_per_frame": scores.get("seconds_per_frame"),
                    "error": result.error,
                    "wall_time": result.wall_time,
                }
                journal.append(record)
                done[key] = record
                t_err = "failed" if record["t_err"] is None else f"t_err {record['t_err']:.3f} %"
                print(f"check {len(done)}: {spec.name}, pipeline seed {pipeline_seed}: {t_err}", flush=True)
        finally:
            pool.close()
    return done


# ---------------------------------------------------------------------------------------------------- the page


def plural(count: int, noun: str) -> str:
    """``1 worker``, ``2 workers``."""
    return f"{count} {noun}{'' if count == 1 else 's'}"


def ga_command(settings: Settings) -> str:
    """The ``ga-tune`` command line of a GA run (search seed ``S``), with the paths relative to ``--out`` (``OUT``)."""
    sequences = " ".join(f"OUT/data/sequences/{s.name}" for s in settings.tuning)
    return (
        f"ga-tune --target limo --sequences {sequences} --max-frames {settings.frames} --lengths "
        f"{' '.join(f'{x:g}' for x in settings.lengths)} --population {settings.population} --generations "
        f"{settings.generations} --workers {settings.workers}"
        + ("" if settings.executor == "process" else f" --executor {settings.executor}")
        + " --seed S --out OUT/ga_seedS"
    )


def fmt(value: float | None, digits: int = 3) -> str:
    """``value`` with ``digits`` decimals, ``-`` for none."""
    return "-" if value is None else f"{value:.{digits}f}"


def change(value: float | None, reference: float | None) -> str:
    """The relative change of ``value`` against ``reference`` in %."""
    if value is None or reference is None:
        return "-"
    return f"{100.0 * (value - reference) / reference:+.1f} %"


def cell_errors(
    checks: dict[str, dict[str, Any]], params: dict[str, Any], sequences: Sequence[str], pipeline_seeds: Sequence[int]
) -> tuple[list[float], int]:
    """The t_err of every (sequence, pipeline seed) run of ``params``; :return: them and how many runs failed."""
    values, failed = [], 0
    for sequence in sequences:
        for pipeline_seed in pipeline_seeds:
            record = checks.get(check_key(params, sequence, pipeline_seed))
            if record is None or record["status"] != "ok" or record["t_err"] is None:
                failed += 1
            else:
                values.append(float(record["t_err"]))
    return values, failed


def mean_t_err(
    checks: dict[str, dict[str, Any]], params: dict[str, Any], sequences: Sequence[str], pipeline_seeds: Sequence[int]
) -> float | None:
    """The mean t_err over ``sequences`` and ``pipeline_seeds``; ``None`` when any of those runs failed."""
    values, failed = cell_errors(checks, params, sequences, pipeline_seeds)
    return None if failed or not values else float(np.mean(values))


def origin_of(record: dict[str, Any]) -> str:
    """Where a best came from: ga_tune's words for the GA, the draw for random search."""
    if record["origin"] == "random search":
        return f"random-search draw {record['eval_id'] + 1}"
    return f"evaluation {record['eval_id']}: {describe_origin(record)}"


def plot_learning_curves(
    curves: dict[str, list[tuple[int, list[dict[str, Any]]]]], defaults_fitness: float | None, population: int, path: Path
) -> None:
    """Best tuning fitness so far against evaluations, GA and random search, one line per search seed.

    :param curves: method -> [(search seed, its real evaluations in asking order)]
    :param defaults_fitness: 1 / the defaults' mean tuning t_err (a dashed line), if every run of it succeeded
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {"GA": "tab:blue", "random search": "tab:orange"}
    styles = ("-", "--", ":", "-.")
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for method, runs in curves.items():
        for index, (seed, records) in enumerate(runs):
            fitness = [r["fitness"] if r["status"] == "ok" else -math.inf for r in records]
            best = np.maximum.accumulate(fitness)
            x = np.arange(1, len(best) + 1)
            shown = np.isfinite(best)  # before the first success there is no best
            style: dict[str, Any] = {
                "color": colours[method],
                "linestyle": styles[index % len(styles)],
                "marker": ".",
                "markersize": 4,
            }
            ax.step(x[shown], best[shown], where="post", label=f"{method}, search seed {seed}", **style)
    if defaults_fitness is not None:
        ax.axhline(
            defaults_fitness, color="grey", linestyle="--", linewidth=1, label="defaults (1 / their mean t_err in the checks)"
        )
    ax.axvline(population, color="black", linestyle=":", linewidth=0.8, label="end of the GA's random first population")
    ax.set_xlabel("evaluations (distinct settings)")
    ax.set_ylabel("best tuning fitness so far (1 / mean t_err %)")
    ax.set_title("GA-LIMO: GA against uniform random search on the tuning sequences", fontsize=9)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, frameon=False)
    ax.grid(alpha=0.3)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def gene_values(params: dict[str, Any]) -> str:
    """The genes' values in chromosome order, for a table cell."""
    return ", ".join(f"{v:g}" if isinstance(v, float) else str(v) for v in params.values())


def build_page(
    settings: Settings,
    command: str,
    runs: dict[int, dict[str, list[dict[str, Any]]]],
    checks: dict[str, dict[str, Any]],
    header: str,
) -> tuple[str, list[str]]:
    """
    :param settings: the command line
    :param command: the command line as typed
    :param runs: search seed -> method -> its journal
    :param checks: the check runs (:func:`run_checks`)
    :param header: the machine line
    :return: the generated block of the page, and the goal's verdict lines (also printed)
    """
    space = limo_space()
    defaults = defaults_params()
    tuning = [s.name for s in settings.tuning]
    seeds = settings.pipeline_seeds
    defaults_tuning = mean_t_err(checks, defaults, tuning, seeds)
    lines = [
        header,
        "",
        f"Command: `{command}`.",
        "",
        f"Tuning sequences: {', '.join(f'`{s.name}` ({s.kind})' for s in settings.tuning)}; held-out: "
        f"{', '.join(f'`{s.name}` ({s.kind})' for s in settings.held_out)} (`<preset>_s<world seed>`); {settings.frames} "
        f"frames each at scale {settings.scale} ({settings.supersampling}x{settings.supersampling} supersampled, lidar 64 x "
        f"{settings.azimuth_samples}); "
        f"segments {', '.join(f'{x:g}' for x in settings.lengths)} m where they fit the path. GA: `ga-tune --target limo` "
        f"at its defaults (steady-state, pressure {GA_DEFAULTS['pressure']}, swap {GA_DEFAULTS['swap']}, mutation 2 / "
        f"{space.n_bits} bits), population {settings.population}, {plural(settings.generations, 'iteration')} of {STEP} "
        f"children ({settings.evaluations} candidates), {plural(settings.workers, 'worker')} (lag {settings.workers}): for "
        f"search seed `S`, `{ga_command(settings)}`. Random search: each "
        "gene uniform over its levels, as many distinct settings as the GA evaluated. Both score with the `limo` "
        "target's fitness (1 / mean t_err over the tuning sequences, one pipeline seed per evaluation). Checks: "
        f"pipeline seeds {', '.join(map(str, seeds))}.",
        "",
        "## The searches",
        "",
        "| method | search seed | evaluations | candidates | failed | best tuning fitness | its mean tuning t_err (%) | "
        "where the best came from | best delta, near, middle, far, mu |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    picks = picks_of(runs)
    provenance = []
    for seed, methods in runs.items():
        for method, records in methods.items():
            real = evaluated(records)
            best = best_record(records)
            failed = sum(r["status"] != "ok" for r in real)
            if best is None:
                lines.append(f"| {method} | {seed} | {len(real)} | {len(records)} | {failed} | - | - | no success | - |")
                continue
            lines.append(
                f"| {method} | {seed} | {len(real)} | {len(records)} | {failed} | {best['fitness']:.4f} | "
                f"{1.0 / best['fitness']:.3f} | {origin_of(best)} | {gene_values(best['params'])} |"
            )
            if method == "GA":
                first = best_record([r for r in records if r["origin"] == "random" and r["generation"] == 0])
                children = best_record([r for r in records if r["origin"] == "child"])
                # A pick from the random first population means the GA's children never beat random chromosomes.
                so_far = " (the pick is from the first population: this run was random search so far)"
                provenance.append(
                    f"GA, search seed {seed}: best of the random first population "
                    f"{fmt(None if first is None else first['fitness'], 4)}, best child "
                    f"{fmt(None if children is None else children['fitness'], 4)}{so_far if best['generation'] == 0 else ''}."
                )
    lines += [
        "",
        f"Defaults (`LimoConfig()`: {gene_values(defaults)}) on the tuning sequences, mean over the check runs: t_err "
        f"{fmt(defaults_tuning)} %, fitness {fmt(defaults_tuning and 1.0 / defaults_tuning, 4)}. A best's tuning fitness "
        "is the best of many noisy single-seed evaluations, so it is biased upwards; the check runs below are not.",
        "",
        *[f"- {line}" for line in provenance],
        "",
        f"![learning curves]({PLOT})",
        "",
    ]
    verdicts: list[tuple[bool, str]] = []
    for split, specs in (("held-out", settings.held_out), ("tuning", settings.tuning)):
        lines += [
            f"## {split.capitalize()} sequences: t_err per kind (mean over its sequences and the pipeline seeds)",
            "",
            "| kind | configuration | t_err (%) | vs defaults | runs (failed) |",
            "| --- | --- | --- | --- | --- |",
        ]
        for kind in KINDS:
            names = [s.name for s in specs if s.kind == kind]
            if not names:
                continue
            reference = mean_t_err(checks, defaults, names, seeds)
            for label, params in {"defaults": defaults, **picks}.items():
                values, failed = cell_errors(checks, params, names, seeds)
                value = mean_t_err(checks, params, names, seeds)
                shown = "-" if label == "defaults" else change(value, reference)
                lines.append(f"| {kind} | {label} | {fmt(value)} | {shown} | {len(values) + failed} ({failed}) |")
            if split == "held-out":
                verdicts += goal_verdicts(kind, reference, picks, runs, lambda p, n=names: mean_t_err(checks, p, n, seeds))
        lines += [
            "",
            f"## {split.capitalize()} sequences: t_err per sequence",
            "",
            "| sequence | kind | configuration | t_err per pipeline seed (%) | mean t_err (%) | vs defaults |",
            "| --- | --- | --- | --- | --- | --- |",
        ]
        for spec in specs:
            reference = mean_t_err(checks, defaults, [spec.name], seeds)
            for label, params in {"defaults": defaults, **picks}.items():
                per_seed = []
                for pipeline_seed in seeds:
                    record = checks.get(check_key(params, spec.name, pipeline_seed))
                    per_seed.append("failed" if record is None or record["t_err"] is None else f"{record['t_err']:.3f}")
                value = mean_t_err(checks, params, [spec.name], seeds)
                shown = "-" if label == "defaults" else change(value, reference)
                lines.append(f"| {spec.name} | {spec.kind} | {label} | {', '.join(per_seed)} | {fmt(value)} | {shown} |")
        lines.append("")
    failures = [r for r in checks.values() if r["status"] != "ok"]
    lines += [
        "## The goal",
        "",
        "The GA's pick lowers held-out t_err by at least 10 % against the defaults and beats random search's pick, "
        f"per kind and search seed: met in {sum(met for met, _ in verdicts)} of the {len(verdicts)} cases.",
        "",
        *[f"- {line}" for _, line in verdicts],
    ]
    if failures:
        lines += ["", f"{len(failures)} check runs failed; the first: {failures[0]['error'].splitlines()[0]}"]
    return "\n".join(lines), [line for _, line in verdicts]


def goal_verdicts(
    kind: str,
    reference: float | None,
    picks: dict[str, dict[str, Any]],
    runs: dict[int, dict[str, list[dict[str, Any]]]],
    mean_of: Any,
) -> list[tuple[bool, str]]:
    """Per search seed: whether the GA's pick met the goal on the held-out sequences of ``kind``, and a line saying why.

    :param reference: the defaults' held-out t_err on the kind
    :param mean_of: params -> the held-out t_err on the kind (``None`` if a run failed)
    """
    verdicts = []
    for seed in runs:
        ga, rs = picks.get(f"GA, search seed {seed}"), picks.get(f"random search, search seed {seed}")
        ga_value = None if ga is None else mean_of(ga)
        rs_value = None if rs is None else mean_of(rs)
        if ga_value is None or reference is None:
            verdicts.append((False, f"{kind}, search seed {seed}: not decided (a run failed or the GA found nothing)"))
            continue
        relative = 100.0 * (ga_value - reference) / reference
        beats = rs_value is None or ga_value < rs_value
        met = relative <= -10.0 and beats
        line = (
            f"{kind}, search seed {seed}: {'met' if met else 'NOT met'}: GA {ga_value:.3f} % ({relative:+.1f} % against "
            f"the defaults' {reference:.3f} %), random search {fmt(rs_value)} % "
            f"({'the GA is lower' if beats else 'the GA is not lower'})"
        )
        verdicts.append((met, line))
    return verdicts


# ---------------------------------------------------------------------------------------------------- main


def lock_out_folder(out: Path) -> int:
    """Create ``out`` and hold an exclusive ``flock`` on it: two runs appending to the same journals would repeat each
    other's evaluations. The kernel drops the lock when this process dies, kill -9 included.

    :return: the descriptor whose closing releases the lock
    :raises UsageError: ``out`` cannot be created, or another process holds its lock
    """
    try:
        out.mkdir(parents=True, exist_ok=True)
        descriptor = os.open(out, os.O_RDONLY | os.O_DIRECTORY)
    except OSError as error:
        raise UsageError(f"--out {out}: {error.strerror}; give another --out") from None
    try:
        fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(descriptor)
        raise UsageError(
            f"--out {out} is in use by another ga_limo.py run; wait for it to end, or give another --out"
        ) from None
    return descriptor


def main(argv: Sequence[str] | None = None) -> int:
    settings = parse_settings(argv)
    command = "python benchmarks/ga_limo.py " + " ".join(argv if argv is not None else sys.argv[1:])
    lock = lock_out_folder(settings.out)
    try:
        check_out_folder(settings)
        return run_benchmark(settings, command)
    finally:
        os.close(lock)


def run_benchmark(settings: Settings, command: str) -> int:
    """Everything after the checks of the command line (see the module docstring); :return: the exit status"""
    load_before, started = load_average(), time.time()
    rendered = ensure_sequences(settings)
    limo_fitness(settings, [*settings.tuning, *settings.held_out])  # every sequence fits the segments, before any search
    runs: dict[int, dict[str, list[dict[str, Any]]]] = {}
    for seed in settings.search_seeds:
        ga = run_ga(settings, seed)
        best = best_record(ga)
        print(
            f"GA seed {seed}: {len(ga)} candidates, {len(evaluated(ga))} evaluations, best fitness "
            f"{None if best is None else best['fitness']}",
            flush=True,
        )
        runs[seed] = {"GA": ga, "random search": run_random(settings, seed, len(evaluated(ga)))}
    checks = run_checks(settings, {"defaults": defaults_params(), **picks_of(runs)})
    minutes = (time.time() - started) / 60.0
    header = (
        f"Machine: {machine_description()}; load average at the start {load_before}, at the end {load_average()}. "
        f"This call took {minutes:.1f} min (rendering {', '.join(rendered) or 'nothing'}; work journalled by earlier "
        "calls into the same --out is not counted)."
    )
    block, verdicts = build_page(settings, command, runs, checks, header)
    pages = [settings.out / f"{NAME}.md"] + ([DOCS_RESULTS / f"{NAME}.md"] if settings.write_docs else [])
    defaults_tuning = mean_t_err(checks, defaults_params(), [s.name for s in settings.tuning], settings.pipeline_seeds)
    curves = {
        "GA": [(seed, evaluated(m["GA"])) for seed, m in runs.items()],
        "random search": [(seed, evaluated(m["random search"])) for seed, m in runs.items()],
    }
    for page in pages:
        plot_learning_curves(curves, defaults_tuning and 1.0 / defaults_tuning, settings.population, page.parent / PLOT)
        write_page(page, "GA-LIMO: the GA against random search on hard synthetic sequences", block)
    print("\n".join(verdicts))
    print(f"-> {', '.join(map(str, pages))}")
    return 0


def guarded_main(argv: Sequence[str] | None = None) -> int:
    """:func:`main`; bad input (ours or ga_tune's) is one line on stderr and exit status 2, a failed search 1, an
    interrupt 130."""
    try:
        return main(argv)
    except (UsageError, ConfigError) as error:
        print(f"ga_limo.py: error: {' '.join(str(error).split())}", file=sys.stderr)
        return 2
    except SearchFailed as error:
        print(f"ga_limo.py: error: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("ga_limo.py: interrupted; run the same command again to continue", file=sys.stderr)
        return 130


if __name__ == "__main__":
    # SIGTERM (kill, a job scheduler) stops the run as Ctrl-C does: the running evaluations are killed, journals stay whole.
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    sys.exit(guarded_main())
