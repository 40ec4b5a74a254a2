"""ga_tune benchmark: tuner overhead per evaluation, speed-up with 2 workers, GA vs random search.

    python benchmarks/ga_scaling.py               # writes runs/ga_scaling/ga_scaling.md and img/ga_onemax_progress.png
    python benchmarks/ga_scaling.py --write-docs  # ... and docs/results/ga_scaling.md, docs/results/img/

1. Overhead: the same CPU-bound fitness run N times in-process and N times through the tuner (isolated worker
   processes, journal, checkpoints, 1 worker); the difference per evaluation, against the time of one real
   ``ddpg_her`` evaluation on FetchReach-v4 (baselines epochs until a test success rate of 0.85).
2. Speed-up: the same GA budget on the CPU-bound fitness with 1 and 2 workers (goal: >= 0.9 N).
3. Search quality: best fitness of the GA and of random search at the same budget on OneMax, a deceptive trap and
   a shifted sphere, over 10 seeds.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import machine_description  # noqa: E402
from _page import add_page_arguments, page_paths, write_pages  # noqa: E402

from ga_tune.benchmark_functions import (  # noqa: E402
    bit_space,
    cpu_bound_onemax,
    onemax,
    random_search,
    shifted_sphere,
    sphere_space,
    trap,
)
from ga_tune.config import TuneConfig  # noqa: E402
from ga_tune.engine import PAPER, GeneticAlgorithm  # noqa: E402
from ga_tune.executors import EvalTask, ProcessExecutor  # noqa: E402
from ga_tune.journal import Journal  # noqa: E402
from ga_tune.report import plot_progress, progress_table  # noqa: E402
from ga_tune.targets.python import PythonFunction  # noqa: E402
from ga_tune.tuner import start  # noqa: E402

#: the GA's progress on OneMax, in ``img/`` beside each page
PLOT = "ga_onemax_progress.png"


def tuner_run(workers: int, population: int, generations: int, out: Path) -> float:
    config = TuneConfig(
        target="python",
        target_options={"function": "ga_tune.benchmark_functions:cpu_bound_onemax"},
        space=bit_space(16).to_dict(),
        population=population,
        generations=generations,
        pairs=workers,
        workers=workers,
        reevaluate=True,
        seed=0,
    )
    begin = time.perf_counter()
    start(out, config, progress=False)
    return time.perf_counter() - begin


def overhead(n: int, tmp: Path, repeats: int) -> dict[str, float]:
    """Best of ``repeats`` (the least disturbed by other jobs) for both, measured alternately."""
    params = bit_space(16).decode(np.zeros(16, dtype=np.uint8))
    direct, tuned = [], []
    for repeat in range(repeats):
        begin = time.perf_counter()
        for _ in range(n):
            cpu_bound_onemax(params, 0)
        direct.append((time.perf_counter() - begin) / n)
        # n // 2 + (n // 4) * 2 = n evaluations
        tuned.append(tuner_run(1, population=n // 2, generations=n // 4, out=tmp / f"overhead{repeat}") / n)
    return {"direct": min(direct), "tuned": min(tuned), "overhead": min(tuned) - min(direct)}


def real_evaluation() -> float:
    from ga_tune.targets import get_target
    from sb3_aacher.ga_targets.ddpg_her import DEFAULTS

    spec = get_target("ddpg_her")
    target = spec.make(**{**spec.option_defaults(), "env": "FetchReach-v4"})
    begin = time.perf_counter()
    fitness, metrics = target(DEFAULTS, seed=0)
    elapsed = time.perf_counter() - begin
    print(f"real evaluation: fitness {fitness}, epochs {metrics['epochs_run']}, {elapsed:.1f} s")
    return elapsed


def speedup(tmp: Path, repeats: int) -> tuple[float, float]:
    """Best of ``repeats`` wall times with 1 and with 2 workers, measured alternately."""
    one, two = [], []
    for repeat in range(repeats):
        one.append(tuner_run(1, population=8, generations=4, out=tmp / f"w1-{repeat}"))  # 8 + 4 x 2 = 16 evaluations
        two.append(tuner_run(2, population=8, generations=2, out=tmp / f"w2-{repeat}"))  # 8 + 2 x 4 = 16 evaluations
    return min(one), min(two)


def waiting_speedup() -> tuple[float, float]:
    """1 vs 2 workers on a fitness that sleeps: the executor's concurrency, whatever else the cores are doing."""
    target = PythonFunction(function="ga_tune.benchmark_functions:sleepy_onemax")
    times = []
    for workers in (1, 2):
        executor = ProcessExecutor(workers=workers)
        list(executor.run([EvalTask(-1, target, {"b0": 1}, (0,))]))  # start the forkserver
        begin = time.perf_counter()
        list(executor.run([EvalTask(i, target, {"b0": 1}, (0,)) for i in range(16)]))
        times.append(time.perf_counter() - begin)
    return times[0], times[1]


def executor_speedups(worker_counts: list[int], evaluations: int) -> list[tuple[str, str, int, float, float]]:
    """Wall time of ``evaluations`` tasks per executor, fitness and worker count, after a warm-up task per worker
    (forkservers started): ``(executor, fitness, workers, seconds, start-up seconds)``. Dask is a local cluster of
    worker processes, started once per worker count; its start-up is timed apart."""
    from ga_tune.executors import DaskExecutor

    fitnesses = {"CPU-bound (0.3 s)": "cpu_bound_onemax", "sleeping (0.25 s)": "sleepy_onemax"}
    rows = []
    for kind in ("process", "dask"):
        for workers in worker_counts:
            executor = (
                ProcessExecutor(workers=workers) if kind == "process" else DaskExecutor(address="local", workers=workers)
            )
            try:
                for label, function in fitnesses.items():
                    target = PythonFunction(function=f"ga_tune.benchmark_functions:{function}")
                    list(executor.run([EvalTask(-1 - i, target, {"b0": 1}, (0,)) for i in range(workers)]))  # warm-up
                    begin = time.perf_counter()
                    list(executor.run([EvalTask(i, target, {"b0": 1}, (0,)) for i in range(evaluations)]))
                    rows.append((kind, label, workers, time.perf_counter() - begin, executor.startup_seconds))
            finally:
                executor.close()
    return rows


def search_quality(seeds: int) -> list[tuple[str, float, float, float, float, int]]:
    rows = []
    problems = [
        ("OneMax, 64 bits (max 64)", bit_space(64), onemax),
        ("trap-4, 32 bits (max 32)", bit_space(32), trap),
        ("shifted sphere, 4-d grid (max 0)", sphere_space(4), shifted_sphere),
    ]
    for name, space, fitness in problems:
        ga_best, random_best = [], []
        for seed in range(seeds):
            ga = GeneticAlgorithm(space, generations=50, seed=seed, **PAPER)  # the settings the page states
            while not ga.finished:
                for c in ga.ask():
                    ga.tell(c.eval_id, fitness(space.decode(c.genome), c.seed)[0])
            ga_best.append(ga.best[1])
            random_best.append(random_search(space, fitness, ga.total_evaluations, np.random.default_rng(1000 + seed)))
        ga_best, random_best = np.array(ga_best), np.array(random_best)
        rows.append(
            (name, ga_best.mean(), ga_best.std(), random_best.mean(), random_best.std(), int((ga_best > random_best).sum()))
        )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--evaluations", type=int, default=20, help="evaluations for the overhead measurement")
    parser.add_argument("--seeds", type=int, default=10, help="seeds for GA vs random search")
    parser.add_argument("--repeats", type=int, default=3, help="repeats of each timing; the best is reported")
    parser.add_argument("--workers", default="1,2", help="worker counts of the executor table (1,2,4,8 on a bigger machine)")
    parser.add_argument("--no-real", action="store_true", help="skip the real ddpg_her evaluation (a quick look)")
    add_page_arguments(parser, "ga_scaling")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as directory:
        tmp = Path(directory)
        load = os.getloadavg()[0]
        cost = overhead(args.evaluations, tmp, args.repeats)
        one, two = speedup(tmp, args.repeats)
        records = Journal(tmp / "w2-0" / "journal.jsonl").records()
    wait_one, wait_two = waiting_speedup()
    executors = executor_speedups(sorted({1, *(int(w) for w in args.workers.split(","))}), 16)
    real = math.nan if args.no_real else real_evaluation()
    quality = search_quality(args.seeds)

    onemax_ga = GeneticAlgorithm(bit_space(64), generations=50, seed=0, **PAPER)
    history = []
    while not onemax_ga.finished:
        for c in onemax_ga.ask():
            value = onemax(onemax_ga.space.decode(c.genome), 0)[0]
            onemax_ga.tell(c.eval_id, value)
            history.append(
                {
                    "eval_id": c.eval_id,
                    "status": "ok",
                    "fitness": value,
                    "metrics": [{}],
                    "wall_time": 0.0,
                    "cached_from": None,
                }
            )
    for page in page_paths(args, "ga_scaling"):
        plot_progress(
            progress_table(history),
            page.parent / "img" / PLOT,
            window=30,
            max_epochs=None,
            title="steady-state GA, OneMax-64, population 30",
        )

    workers = sorted({r["worker"] for r in records})
    lines = [
        "# ga_tune scaling benchmark",
        "",
        f"Machine: {machine_description()}. Command: `python benchmarks/ga_scaling.py`. "
        f"Each timing is the best of {args.repeats} alternating repeats. The machine was shared with other jobs "
        f"(1-minute load average {load:.1f} on {os.cpu_count()} cores at the start), so the worker speed-up is a lower "
        "bound: it needs two idle cores.",
        "",
        "## Tuner overhead per evaluation",
        "",
        "| quantity | seconds |",
        "| --- | --- |",
        f"| CPU-bound fitness, in-process (mean of {args.evaluations}) | {cost['direct']:.3f} |",
        f"| the same through the tuner, 1 isolated worker (wall time / evaluations) | {cost['tuned']:.3f} |",
        f"| **overhead per evaluation** (process, pipe, journal fsync, checkpoint) | **{cost['overhead']:.3f}** |",
        f"| one real `ddpg_her` evaluation, FetchReach-v4, baselines epochs to 0.85 | {real:.1f} |",
        f"| **overhead / real evaluation** | **{100 * cost['overhead'] / real:.2f} %** (goal < 1 %) |",
        "",
        "## Speed-up with workers (CPU-bound fitness, 16 evaluations, same budget)",
        "",
        "| workers | wall time (s) | speed-up | efficiency |",
        "| --- | --- | --- | --- |",
        f"| 1 | {one:.2f} | 1.00 | 1.00 |",
        f"| 2 | {two:.2f} | {one / two:.2f} | {one / two / 2:.2f} (goal >= 0.90) |",
        "",
        f"The 2-worker run used {len(workers)} distinct worker processes (one per evaluation). The same executor on a "
        f"fitness that sleeps 0.25 s (16 evaluations, no CPU needed) takes {wait_one:.2f} s with 1 worker and "
        f"{wait_two:.2f} s with 2: a speed-up of {wait_one / wait_two:.2f}, so the executor itself runs the workers "
        "concurrently; on CPU-bound work the speed-up is bounded by the idle cores.",
        "",
        "## Executors: process and Dask, by number of workers (16 evaluations, after a warm-up)",
        "",
        "Dask is a local cluster of worker processes (`--executor dask --dask-address local`), each evaluation isolated "
        "in a child of its worker, started once for all 16 evaluations; its start-up is listed apart.",
        "",
        "| executor | fitness | workers | wall time (s) | speed-up over 1 worker | start-up (s) |",
        "| --- | --- | --- | --- | --- | --- |",
        *[
            f"| {kind} | {label} | {w} | {t:.2f} | "
            f"{next(t1 for k1, l1, w1, t1, _ in executors if (k1, l1, w1) == (kind, label, 1)) / t:.2f} | {up:.1f} |"
            for kind, label, w, t, up in executors
        ],
        "",
        f"## GA vs random search at equal budget ({30 + 50 * 10} evaluations, {args.seeds} seeds)",
        "",
        "Steady-state GA with the paper's operators (`ga_tune.engine.PAPER`): population 30, 50 iterations of 5 pairs, "
        "rank pressure 1.5, uniform crossover, mutation 0.1; uniform decoding. The defaults are measured in "
        "[ga_quality.md](ga_quality.md).",
        "",
        "| problem | GA best (mean +- sd) | random search best (mean +- sd) | GA better on |",
        "| --- | --- | --- | --- |",
        *[f"| {n} | {g:.3f} +- {gs:.3f} | {r:.3f} +- {rs:.3f} | {w} / {args.seeds} seeds |" for n, g, gs, r, rs, w in quality],
        "",
        f"![GA progress on OneMax](img/{PLOT})",
        "",
    ]
    print("\n".join(lines))
    write_pages(args, "ga_scaling", lines[0].removeprefix("# "), "\n".join(lines[2:]))


if __name__ == "__main__":
    main()
