"""``ga-tune``: run, resume and report a genetic-algorithm hyperparameter search.

    ga-tune --target ddpg_her --env FetchReach-v4 --population 30 --generations 30 --workers 2 --out runs/reach
    ga-tune resume runs/reach
    ga-tune report runs/reach

Settings come from the defaults, then ``--config FILE`` (the format of a run's ``config.yaml``), then the flags
given. A bad flag, key or value prints one message and exits with code 2.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from collections.abc import Sequence
from typing import Any

from ga_tune.config import PRESETS, TuneConfig
from ga_tune.engine import MODES
from ga_tune.errors import ConfigError, read_yaml
from ga_tune.executors import EXECUTORS
from ga_tune.space import ENCODINGS, read_space_file
from ga_tune.targets import TargetSpec, available_targets, get_target

DESCRIPTION = """Genetic-algorithm hyperparameter tuner (GA+DDPG+HER and friends), without Optuna.

commands:
  ga-tune --target NAME [flags] [--out DIR] start a run
  ga-tune resume DIR [--workers N]          continue a run after a crash or kill -9, losing and repeating nothing
  ga-tune report DIR                        print the best evaluations and write DIR/report/ga_progress.png

Target flags (e.g. --env) are listed by `ga-tune --target NAME --help`."""


def _targets_epilog() -> str:
    lines = ["targets:"]
    for name, where in available_targets().items():
        lines.append(f"  {name:<10} {where}")
    lines.append(
        "\nexample:\n  ga-tune --target ddpg_her --env FetchReach-v4 --population 30 --generations 30 --workers 2 \\\n"
        "          --out runs/reach"
    )
    return "\n".join(lines)


def _execution_arguments(group: Any) -> None:
    group.add_argument(
        "--executor",
        choices=EXECUTORS,
        help="where evaluations run: serial (in-process, no isolation), process (one isolated process each; default) or dask",
    )
    group.add_argument(
        "--workers",
        type=int,
        help="evaluations at once, and workers of a local Dask cluster (default 1; with --dask-address: the cluster's "
        "threads)",
    )
    group.add_argument("--dask-address", help="Dask scheduler address tcp://HOST:PORT, or 'local' (needs --executor dask)")
    group.add_argument("--timeout", type=float, help="seconds per evaluation before it is killed and recorded as timeout")
    group.add_argument("--no-progress", action="store_true", help="no progress bar")


def build_parser(spec: TargetSpec | None) -> argparse.ArgumentParser:
    """The run parser; with ``spec``, it also has that target's flags."""
    defaults = TuneConfig(target="-")
    parser = argparse.ArgumentParser(
        prog="ga-tune",
        description=DESCRIPTION,
        epilog=_targets_epilog(),
        parents=[spec.option_parser()] if spec is not None else [],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        allow_abbrev=False,
    )
    run = parser.add_argument_group("run")
    run.add_argument("--target", help="what to tune (see the list below; required unless --config names it)")
    run.add_argument(
        "--out", help="run directory to create: config, journal, checkpoint, best.yaml, report (default: runs/ga-TARGET-TIME)"
    )
    run.add_argument("--config", dest="config_file", help="YAML settings in the format of a run's config.yaml")
    run.add_argument(
        "--space",
        dest="space_file",
        help="YAML search space: gene name -> {type, low, high, step|levels}, or {type: categorical, choices: [...]}",
    )
    run.add_argument("--no-report", action="store_true", help="do not print the report and write the plots at the end")
    ga = parser.add_argument_group("genetic algorithm")
    ga.add_argument(
        "--mode",
        choices=MODES,
        help="steady-state (a child whenever a worker frees), steady-state-sync (the authors': 2 x pairs children per "
        f"iteration from one population) or generational (default {defaults.mode}; --preset paper: steady-state-sync)",
    )
    ga.add_argument("--population", type=int, help=f"population size (default {defaults.population})")
    ga.add_argument("--generations", type=int, help=f"GA steps after the first population (default {defaults.generations})")
    ga.add_argument(
        "--pairs",
        type=int,
        help="steady-state: the budget is --generations iterations of 2 x pairs children (steady-state-sync also breeds "
        f"each iteration's children from one population) (default {defaults.pairs})",
    )
    ga.add_argument("--elitism", type=int, help=f"members kept per generational step (default {defaults.elitism})")
    ga.add_argument(
        "--pressure", type=float, help=f"selective pressure of linear rank selection, 1..2 (default {defaults.pressure})"
    )
    ga.add_argument("--swap", type=float, help=f"uniform crossover: per-bit exchange probability (default {defaults.swap})")
    ga.add_argument(
        "--mutation-rate", type=float, help="per-bit flip probability (default 2 / chromosome bits: two flips per child)"
    )
    ga.add_argument(
        "--preset",
        choices=sorted(PRESETS),
        help="named settings under the ones given; paper: the dissertation's GA (11-bit clipped genes, population 30, "
        "30 iterations of 5 pairs in steady-state-sync, pressure 1.5, mutation 0.1)",
    )
    ga.add_argument(
        "--encoding",
        choices=ENCODINGS,
        help="uniform: every level of a gene an even share of its codes (default); clip: codes past the last level "
        "decode to the top (the dissertation's)",
    )
    ga.add_argument("--bits", type=int, help="bits per gene for every gene (default: the fewest the encoding allows)")
    ga.add_argument("--seed", type=int, help=f"seed of the GA and, through it, of every evaluation (default {defaults.seed})")
    ga.add_argument("--seeds-per-eval", type=int, help="seeds per chromosome; the fitness is their mean (default 1)")
    ga.add_argument(
        "--reevaluate",
        action="store_true",
        help="evaluate settings seen before again (noisy fitness) instead of serving them from the journal; "
        "--seeds-per-eval above 1 does too",
    )
    _execution_arguments(parser.add_argument_group("execution"))
    return parser


def _explicit(parser: argparse.ArgumentParser, argv: Sequence[str]) -> set[str]:
    """The dests of the flags that appear in ``argv`` (so that they, and only they, override the config file)."""
    given = set()
    for action in parser._actions:
        for option in action.option_strings:
            if any(token == option or token.startswith(option + "=") for token in argv):
                given.add(action.dest)
    return given


def _start(argv: list[str]) -> int:
    from ga_tune import report, tuner

    pre = argparse.ArgumentParser(add_help=False, allow_abbrev=False)
    pre.add_argument("--target")
    pre.add_argument("--config", dest="config_file")
    known, _ = pre.parse_known_args(argv)
    file_config = read_yaml(known.config_file, what="--config") if known.config_file else {}
    if not isinstance(file_config, dict):
        raise ConfigError(f"--config {known.config_file!r} must hold a mapping of settings, e.g. `population: 20`")
    target_name = known.target or file_config.get("target")
    spec = get_target(target_name) if target_name else None
    parser = build_parser(spec)
    args = parser.parse_args(argv)
    if spec is None:
        parser.error("--target is required (or a --config file with 'target:')")
    if not args.out:
        # A fresh folder per run, so the command works without --out and never resumes or overwrites by accident.
        args.out = f"runs/ga-{spec.name}-{time.strftime('%Y%m%d-%H%M%S')}"
        print(f"ga-tune: writing the run to {args.out} (choose with --out DIR)")

    explicit = _explicit(parser, argv)
    target_dests = set(spec.option_defaults())
    settings = {**file_config, "target": spec.name}
    settings["target_options"] = dict(file_config.get("target_options") or {})
    for dest in explicit:
        if dest in target_dests:
            settings["target_options"][dest] = getattr(args, dest)
        elif dest in TuneConfig.field_names():
            settings[dest] = getattr(args, dest)
    if args.space_file:
        settings["space"] = read_space_file(args.space_file, what="--space")
    config = TuneConfig.from_dict(settings, source=known.config_file or "the flags")
    summary = tuner.start(args.out, config, progress=not args.no_progress)
    status = _print_summary(summary)
    if not args.no_report and status == 0:
        report.report(args.out)
    return status


def _print_summary(summary: Any) -> int:
    """Print the run's outcome; :return: the exit status, 1 when every candidate failed."""
    if summary.evaluations and summary.failed == summary.evaluations:
        print(
            f"ga-tune: error: all {summary.evaluations} candidates failed, the first with: {summary.first_error}. "
            f"Fix that and run again; every traceback is in {summary.run_dir / 'journal.jsonl'}",
            file=sys.stderr,
        )
        return 1
    startup = f"; executor start-up {summary.startup_seconds:.1f} s" if summary.startup_seconds >= 0.05 else ""
    print(
        f"ga-tune: {summary.evaluations} candidates, {summary.failed} failed{startup}; best fitness "
        f"{summary.best_fitness} with {summary.best_params}; results in {summary.run_dir}"
    )
    return 0


def _resume(argv: list[str]) -> int:
    from ga_tune import report, tuner

    parser = argparse.ArgumentParser(prog="ga-tune resume", description="Continue a run from its checkpoint and journal.")
    parser.add_argument("run_dir", help="the run directory (its --out)")
    _execution_arguments(parser)
    parser.add_argument(
        "--repair",
        action="store_true",
        help="drop bad journal lines (kept in journal.dropped.jsonl) and rebuild a damaged checkpoint from the journal",
    )
    parser.add_argument("--no-report", action="store_true", help="do not print the report at the end")
    args = parser.parse_args(argv)
    summary = tuner.resume(
        args.run_dir,
        progress=not args.no_progress,
        repair=args.repair,
        executor=args.executor,
        workers=args.workers,
        dask_address=args.dask_address,
        timeout=args.timeout,
    )
    status = _print_summary(summary)
    if not args.no_report and status == 0:
        report.report(args.run_dir)
    return status


def _report(argv: list[str]) -> int:
    from ga_tune import report

    parser = argparse.ArgumentParser(
        prog="ga-tune report", description="Print the best evaluations; write the GA progress plots."
    )
    parser.add_argument("run_dir", help="the run directory (its --out)")
    parser.add_argument("--top", type=int, default=10, help="evaluations in the table (default 10)")
    args = parser.parse_args(argv)
    path = report.report(args.run_dir, top=args.top)
    print(f"ga-tune: plots and summary in {path}")
    return 0


def _interrupt_on_sigterm() -> Any:
    """Treat SIGTERM (a job scheduler's stop, ``kill``) like Ctrl-C, so that the running evaluations are killed and
    the checkpoint stays resumable; without it the tuner dies at once and leaves its evaluations running.

    :return: the handler it replaced (``None`` off the main thread, where no handler can be set)
    """

    def handler(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    if threading.current_thread() is not threading.main_thread():
        return None
    return signal.signal(signal.SIGTERM, handler)


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    previous = _interrupt_on_sigterm()
    try:
        if argv[:1] == ["resume"]:
            return _resume(argv[1:])
        if argv[:1] == ["report"]:
            return _report(argv[1:])
        return _start(argv)
    except ConfigError as error:
        print(f"ga-tune: error: {' '.join(str(error).split())}", file=sys.stderr)  # one line, whatever the message
        return 2
    except KeyboardInterrupt:
        print("ga-tune: interrupted; continue with `ga-tune resume DIR`", file=sys.stderr)
        return 130
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
