"""What the reproduction scripts share: their flags, the results journal, the seed runner, the plots and the tables.

A run is one (setting, seed) pair: a :class:`sb3_aacher.experiment.RunSpec` (algorithm, env, epoch schedule,
hyperparameters), which the package's experiment module trains and tests. :func:`run_all` submits every
(setting, seed) pair that is not yet in the results journal to one ga_tune executor at once, so the seeds run in
parallel (2 processes here, a Dask cluster for the full protocol), and appends each finished run to the journal
(ga_tune's :class:`~ga_tune.journal.Journal`: one fsync'ed JSON line per run) as it arrives: a rerun skips the
finished pairs. A run checkpoints itself between epochs (every 5 minutes, under ``<out>/checkpoints/``), so a killed
run resumes after its last saved epoch; the checkpoint is deleted once the run's line is in the journal.

Where things go: everything a run writes (journal, floors, checkpoints, its page and plots) goes to ``--out``
(default ``runs/reproduce``, outside git). Only ``--write-docs`` writes the committed page under ``docs/results/``,
and only from the committed journal (``--out benchmarks/reproduce/runs``): a smoke or trial run never rewrites it.

The scripts run from the repository root as modules (``python -m benchmarks.reproduce.table_4_1``). Workers need
nothing of this folder: a RunSpec is ``sb3_aacher``'s, so a Dask worker needs only the package installed.
"""

from __future__ import annotations

import argparse
import ast
import json
import math
import shutil
import sys
from collections.abc import Iterable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from benchmarks._cli import UsageError, parse_seeds  # noqa: F401 (the scripts import them from here)
from benchmarks._machine import machine_description
from benchmarks._page import write_page  # noqa: F401 (the scripts import it from here)
from ga_tune.errors import ConfigError
from ga_tune.journal import Journal, RecordKeys, atomic_write_text
from sb3_aacher.experiment import RunSpec, zero_action_floor

ROOT = Path(__file__).resolve().parents[2]
ZOO_CONFIGS = ROOT / "zoo_configs"

#: the committed results: the only journal that ``--write-docs`` renders into ``docs/results/``
COMMITTED_OUT = ROOT / "benchmarks" / "reproduce" / "runs"
DOCS_RESULTS = ROOT / "docs" / "results"
#: where a run writes when ``--out`` is not given (``/runs/`` is git-ignored)
DEFAULT_OUT = "runs/reproduce"
SMOKE_OUT = "runs/reproduce-smoke"

#: every env a reproduction script knows (Fetch via gymnasium-robotics, the rest via ``import aubo_envs``)
KNOWN_ENVS = (
    "FetchReach-v4",
    "FetchPush-v4",
    "FetchPickAndPlace-v4",
    "FetchSlide-v4",
    "AuboReach-v0",
    "AuboReachFixed-v0",
    "DoorOpening-v0",
)

#: what the executor's forkserver imports once
PRELOAD = (
    "torch",
    "stable_baselines3",
    "gymnasium",
    "gymnasium_robotics",
    "sb3_aacher.epochs",
    "sb3_aacher.presets",
    "sb3_aacher.experiment",
)

#: the keys every line of a results journal has
RUN_RECORD_KEYS: RecordKeys = {
    "key": (lambda v: isinstance(v, str) and v.count("|") == 3, "a 'setting|env|hash|seed' string"),
    "setting": (lambda v: isinstance(v, str), "a string"),
    "env": (lambda v: isinstance(v, str), "a string"),
    "seed": (lambda v: isinstance(v, int) and not isinstance(v, bool), "an integer"),
    "spec": (lambda v: isinstance(v, dict), "a mapping"),
    "status": (lambda v: v in ("ok", "failed", "timeout", "killed"), "ok, failed, timeout or killed"),
    "wall_time": (lambda v: isinstance(v, int | float) and not isinstance(v, bool), "a number"),
}

# rl-zoo3 keys that describe the schedule or the env, not the model: the RunSpec's schedule replaces them
_SCHEDULE_KEYS = {"n_timesteps", "policy", "n_envs", "train_freq", "gradient_steps", "normalize", "replay_buffer_class"}

#: ``--schedule`` choices: the authors' (one Polyak update per cycle, simultaneous gradients, Xavier-uniform weights,
#: baselines' normaliser: the zoo configs' keys) or SB3's per-gradient-step schedule that the earlier rows ran
SCHEDULES = ("authors", "per-step")

# the zoo-config keys of the authors' schedule, dropped for ``--schedule per-step``
_AUTHORS_KEYS = ("target_update_interval", "simultaneous_gradients")


def parse_zoo_value(value: Any) -> Any:
    """An rl-zoo3 value with its ``"dict(key=literal, ...)"`` strings turned into dicts, without ``eval``.

    ``"dict(net_arch=[256, 256], layer_norm=False)"`` -> ``{"net_arch": [256, 256], "layer_norm": False}``; anything
    else is returned as it is. Only keyword arguments that are Python literals are accepted.
    """
    if not (isinstance(value, str) and value.startswith("dict(")):
        return value
    call = ast.parse(value, mode="eval").body
    if not (isinstance(call, ast.Call) and isinstance(call.func, ast.Name) and call.func.id == "dict" and not call.args):
        raise ValueError(f"not a dict(...) of keywords: {value!r}")
    return {keyword.arg: ast.literal_eval(keyword.value) for keyword in call.keywords}


def zoo_hyperparams(config_file: str, env_id: str) -> dict[str, Any]:
    """The model keywords of ``zoo_configs/<config_file>`` for ``env_id`` (schedule keys dropped, strings parsed)."""
    with open(ZOO_CONFIGS / config_file) as f:
        configs = yaml.safe_load(f)
    if env_id not in configs:
        raise UsageError(f"{config_file} has no entry for {env_id}; it has {', '.join(configs)}")
    return {key: parse_zoo_value(value) for key, value in configs[env_id].items() if key not in _SCHEDULE_KEYS}


def zoo_model_and_normalize(
    config_file: str, env_id: str, schedule: str, n_batches: int
) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """The model keywords of ``zoo_configs/<config_file>`` for ``env_id`` under the ``schedule`` (of
    :data:`SCHEDULES`) with ``n_batches`` gradient steps per cycle, and the ``GoalVecNormalize`` keywords (``None``:
    :data:`sb3_aacher.presets.BASELINES_NORMALIZE`, what the per-step rows ran with).

    ``authors``: the targets are updated once per cycle (``target_update_interval = n_batches``), with the config's
    other authors' options; ``per-step``: those keys are dropped, so the keywords are exactly the earlier rows'.
    """
    if schedule not in SCHEDULES:
        raise UsageError(f"--schedule {schedule!r}: choose from {', '.join(SCHEDULES)}")
    hyperparams = zoo_hyperparams(config_file, env_id)
    if schedule == "per-step":
        for key in _AUTHORS_KEYS:
            hyperparams.pop(key, None)
        hyperparams["policy_kwargs"] = {k: v for k, v in hyperparams.get("policy_kwargs", {}).items() if k != "weight_init"}
        return hyperparams, None
    hyperparams["target_update_interval"] = max(n_batches, 1)
    with open(ZOO_CONFIGS / config_file) as f:
        normalize = parse_zoo_value(yaml.safe_load(f)[env_id]["normalize"])
    return hyperparams, normalize


def schedule_label(record: dict[str, Any]) -> str:
    """``"authors'"`` for a run with the authors' schedule (simultaneous gradients), ``"per-step"`` for SB3's."""
    return "authors'" if record["spec"]["hyperparams"].get("simultaneous_gradients") else "per-step"


def zoo_gradient_steps(config_file: str, env_id: str) -> int:
    """The ``gradient_steps`` (gradient steps per cycle) of ``zoo_configs/<config_file>`` for ``env_id``."""
    with open(ZOO_CONFIGS / config_file) as f:
        return int(yaml.safe_load(f)[env_id]["gradient_steps"])


def results_journal(path: Path) -> Journal:
    """The results journal at ``path`` (JSON lines of :data:`RUN_RECORD_KEYS`)."""
    return Journal(path, record_keys=RUN_RECORD_KEYS, repair=f"an editor (the journal is {path.name}, one run per line)")


def load_records(path: Path) -> list[dict[str, Any]]:
    """The runs of a results journal; a torn last line (a kill mid-write) is skipped, a bad complete one is an error."""
    return results_journal(path).records()


def _finite(value: Any) -> Any:
    """``value`` with every NaN or infinity in it replaced by ``None``, so the record is strict JSON."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    return value


def run_all(
    specs: Sequence[RunSpec],
    seeds: Sequence[int],
    results: Path,
    *,
    executor: str = "process",
    workers: int = 2,
    dask_address: str | None = None,
    timeout: float | None = None,
) -> list[dict[str, Any]]:
    """Run every (spec, seed) not yet in ``results``; return the finished records of these specs and seeds.

    Each finished run is appended to the journal ``results`` as soon as it arrives; a failed run is recorded with its
    error and retried by the next call. Every run checkpoints under ``<results folder>/checkpoints/`` (a spec's own
    ``checkpoint_dir`` wins), so a run killed with this call resumes with the next; a finished run's checkpoint is
    deleted once its line is written.
    """
    from tqdm import tqdm

    from ga_tune.executors import EvalTask, make_executor

    results.parent.mkdir(parents=True, exist_ok=True)
    journal = results_journal(results)
    checkpoints = str(results.parent / "checkpoints")
    specs = [spec if spec.checkpoint_dir else replace(spec, checkpoint_dir=checkpoints) for spec in specs]
    wanted = {spec.key(seed): (spec, seed) for spec in specs for seed in seeds}
    done = {r["key"]: r for r in journal.records() if r["status"] == "ok" and r["key"] in wanted}
    todo = [(key, *pair) for key, pair in wanted.items() if key not in done]
    tasks = [EvalTask(i, spec, {}, (seed,)) for i, (_, spec, seed) in enumerate(todo)]
    if tasks:
        journal.drop_torn_tail()
        pool = make_executor(executor, workers=workers, timeout=timeout, address=dask_address, preload=PRELOAD)
        try:
            with tqdm(total=len(wanted), initial=len(done), desc="runs", unit="run") as bar:
                for result in pool.run(tasks):
                    key, spec, seed = todo[result.eval_id]
                    record = {
                        "key": key,
                        "setting": spec.setting,
                        "env": spec.env_id,
                        "seed": seed,
                        "n_envs": spec.n_envs,
                        "spec": _finite(spec.record()),
                        "status": result.status,
                        "error": result.error,
                        "wall_time": result.wall_time,
                        "worker": result.worker,
                        "metrics": _finite(result.metrics[0]) if result.metrics else None,
                    }
                    journal.append(record)
                    if result.status == "ok":
                        done[key] = record
                        shutil.rmtree(spec.checkpoint_path(seed), ignore_errors=True)
                    else:
                        tqdm.write(f"{spec.setting} on {spec.env_id}, seed {seed}: {result.status}: {result.error}")
                    bar.update()
        finally:
            pool.close()
    return [done[key] for key in wanted if key in done]


def floors(env_ids: Iterable[str], cache: Path, n_episodes: int = 100) -> dict[str, dict[str, float]]:
    """The zero-action floor of each env, measured once and kept in the JSON file ``cache`` (all envs measured so far)."""
    known = json.loads(cache.read_text()) if cache.exists() else {}
    for env_id in env_ids:
        if known.get(env_id, {}).get("episodes", 0) < n_episodes:
            known[env_id] = zero_action_floor(env_id, n_episodes)
    cache.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(cache, json.dumps(known, indent=1))
    return known


def curves(records: Iterable[dict[str, Any]], metric: str = "success") -> tuple[np.ndarray, np.ndarray]:
    """Per-epoch env steps and a (runs x epochs) array of ``metric``; a run that stopped early holds its last value.

    The env-step axis is that of the longest run (every run of one spec has the same schedule).
    """
    runs = [r["metrics"] for r in records]
    longest = max(runs, key=lambda m: len(m[metric]))
    steps = np.asarray(longest["env_steps"], dtype=float)
    values = np.array([m[metric] + [m[metric][-1]] * (len(steps) - len(m[metric])) for m in runs], dtype=float)
    return steps, values


def plot_curves(
    groups: dict[str, list[dict[str, Any]]],
    path: Path,
    *,
    title: str,
    metric: str = "success",
    floor: float | None = None,
    hold_note: bool = False,
) -> None:
    """Mean test ``metric`` (``success`` or ``reward``) against env steps (all workers) per setting, with the band from
    the minimum to the maximum over seeds (said in the title), each setting in its own colour.

    :param groups: setting name -> its finished records on one env
    :param floor: the do-nothing value of ``metric``, drawn as a dashed line
    :param hold_note: say in the title that runs stop at the target and hold their last value
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    drawn = {setting: records for setting, records in groups.items() if records}
    # Ten clearly different hues (tab20's pairs of a dark and a light shade look alike), then the same hues dashed.
    colours = plt.get_cmap("tab10").colors
    styles = ("-", "--", ":", "-.")
    for index, (setting, records) in enumerate(drawn.items()):
        steps, values = curves(records, metric)
        seeds = f"{len(records)} seed{'s' if len(records) > 1 else ''}"
        colour, style = colours[index % len(colours)], styles[index // len(colours) % len(styles)]
        ax.plot(steps, values.mean(axis=0), color=colour, linestyle=style, label=f"{setting} ({seeds})")
        ax.fill_between(steps, values.min(axis=0), values.max(axis=0), color=colour, alpha=0.15)
    if floor is not None:
        ax.axhline(floor, color="grey", linestyle="--", linewidth=1, label="zero-action floor")
    ax.set_xlabel("env steps (all workers)")
    # "400k", not "400000": six-digit tick labels run into each other
    ax.xaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda x, _: f"{x / 1000:g}k" if x else "0"))
    if metric == "success":
        ax.set_ylabel("test success rate")
        ax.set_ylim(-0.02, 1.02)
    else:
        ax.set_ylabel(f"test episode {metric}")
    notes = ["lines: mean over seeds; bands: min to max over seeds"]
    if hold_note:
        notes.append("runs stop at the target and hold their last value")
    ax.set_title(title + "\n(" + "; ".join(notes) + ")", fontsize=9)
    # Below the axes: inside, any corner covers some setting's late curve.
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, frameon=False)
    ax.grid(alpha=0.3)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    """A GitHub markdown table."""
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    lines += ["| " + " | ".join(str(cell) for cell in row) + " |" for row in rows]
    return "\n".join(lines)


def mean_range(values: Sequence[float], digits: int = 0) -> str:
    """``mean [min, max]`` of ``values`` (``-`` when empty)."""
    if not values:
        return "-"
    fmt = f"{{:,.{digits}f}}"
    if len(values) == 1:
        return fmt.format(values[0])
    return f"{fmt.format(float(np.mean(values)))} [{fmt.format(min(values))}, {fmt.format(max(values))}]"


def machine_line() -> str:
    """The machine, from ``benchmarks/_machine.py``, plus the load average at the time of writing."""
    load = ", ".join(f"{x:.2f}" for x in _load_average())
    return f"{machine_description()}; load average when the page was written {load}"


def _load_average() -> tuple[float, ...]:
    try:
        with open("/proc/loadavg") as f:
            return tuple(float(x) for x in f.read().split()[:3])
    except OSError:
        return (math.nan,)


def add_common_arguments(parser: argparse.ArgumentParser, *, default_envs: str, default_epochs: int) -> None:
    """The flags every reproduction script has."""
    committed = COMMITTED_OUT.relative_to(ROOT)
    parser.add_argument("--seeds", default="0-9", help="seeds: a range '0-9', a list '0,3,5' or one seed '4' (default 0-9)")
    parser.add_argument("--epochs", type=int, default=default_epochs, help=f"epochs per run (default {default_epochs})")
    parser.add_argument("--workers", type=int, default=2, help="concurrent runs of the process/dask executor (default 2)")
    parser.add_argument("--executor", default="process", choices=("serial", "process", "dask"), help="(default process)")
    parser.add_argument("--dask-address", default=None, help="Dask scheduler, tcp://host:8786 (default: a local cluster)")
    parser.add_argument("--envs", default=default_envs, help=f"comma-separated env ids (default {default_envs})")
    parser.add_argument(
        "--out",
        default=None,
        help=f"folder for all the run writes: journal, floors, checkpoints, its page and plots (default {DEFAULT_OUT}; "
        f"{SMOKE_OUT} with --smoke); {committed} holds the committed results",
    )
    parser.add_argument("--report-only", action="store_true", help="run nothing; rewrite the page(s) from the journal")
    parser.add_argument(
        "--write-docs",
        action="store_true",
        help=f"also rewrite the committed page under docs/results/, from the committed journal only (--out {committed})",
    )
    parser.add_argument(
        "--smoke",
        action="store_true",
        help="check the whole pipeline in minutes: seed 0, 1 epoch of 1 cycle, few test episodes, into its own --out",
    )
    parser.add_argument("--timeout", type=float, default=None, help="seconds per run before it is killed (default none)")
    parser.add_argument(
        "--floor-episodes",
        type=int,
        default=100,
        help="do-nothing episodes behind each env's floor on the page, measured once into <out>/floors.json (default 100)",
    )
    parser.add_argument(
        "--schedule",
        default="authors",
        choices=SCHEDULES,
        help="authors: one target update per cycle, simultaneous gradients, Xavier init, baselines' normaliser (the zoo "
        "configs); per-step: SB3's target update after every gradient step, as the earlier rows (default authors)",
    )


def resolve_outputs(args: argparse.Namespace, name: str, smoke: dict[str, Any]) -> tuple[Path, list[Path]]:
    """Apply ``--smoke``'s ``smoke`` overrides (flag dest -> value) to ``args``; return the results folder and the
    pages to write: ``<out>/<name>.md``; for the committed journal only ``docs/results/<name>.md``, and only with
    ``--write-docs``."""
    if args.smoke:
        if args.write_docs:
            raise UsageError("--smoke never writes docs/results/: drop --write-docs")
        for dest, value in smoke.items():
            setattr(args, dest, value)
    out = Path(args.out or (SMOKE_OUT if args.smoke else DEFAULT_OUT))
    committed = COMMITTED_OUT.relative_to(ROOT)
    if out.resolve() == COMMITTED_OUT.resolve():  # the committed journal's page is the one in docs/results/
        return out, [DOCS_RESULTS / f"{name}.md"] if args.write_docs else []
    pages = [out / f"{name}.md"]
    if args.write_docs:
        if out.resolve() != COMMITTED_OUT.resolve():
            raise UsageError(
                f"--write-docs renders docs/results/{name}.md from the committed journal only, and --out is {out}: append "
                f"the lines of {out / (name + '.jsonl')} to {committed / (name + '.jsonl')}, then run "
                f"`python -m benchmarks.reproduce.{name} --out {committed} --report-only --write-docs`"
            )
        pages.append(DOCS_RESULTS / f"{name}.md")
    return out, pages


def command_line(name: str, argv: Sequence[str] | None) -> str:
    """The command that made a page, for its header."""
    return f"python -m benchmarks.reproduce.{name} " + " ".join(argv if argv is not None else sys.argv[1:])


def parse_envs(text: str) -> list[str]:
    """Comma-separated env ids, each one of :data:`KNOWN_ENVS`."""
    envs = [env.strip() for env in text.split(",") if env.strip()]
    unknown = [env for env in envs if env not in KNOWN_ENVS]
    if unknown or not envs:
        raise UsageError(f"--envs: unknown env {', '.join(unknown) or text!r}; choose from {', '.join(KNOWN_ENVS)}")
    return envs


def check_positive(**values: int) -> None:
    """A :class:`UsageError` for the first value below 1."""
    for name, value in values.items():
        if value < 1:
            raise UsageError(f"--{name.replace('_', '-')} {value}: must be >= 1")


def main_guard(main: Any, argv: Sequence[str] | None = None) -> int:
    """Run ``main(argv)``; a :class:`UsageError` (or ga_tune's ``ConfigError``, e.g. a damaged journal line) becomes
    one line on stderr and exit status 2."""
    try:
        main(argv)
    except (UsageError, ConfigError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    return 0


def latest_groups(records: Iterable[dict[str, Any]], *fields: str) -> dict[tuple, list[dict[str, Any]]]:
    """Finished records grouped by ``fields`` (e.g. setting, env); a group run under several configurations (another
    ``--epochs``...) keeps only the configuration of its most recent record, so that none is mixed with another."""
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for record in records:
        if record["status"] == "ok":
            groups.setdefault(tuple(record[f] for f in fields), []).append(record)
    latest = {}
    for group, members in groups.items():
        config = members[-1]["key"].rsplit("|", 2)[1]
        by_seed = {r["seed"]: r for r in members if r["key"].rsplit("|", 2)[1] == config}
        latest[group] = [by_seed[seed] for seed in sorted(by_seed)]
    return latest
