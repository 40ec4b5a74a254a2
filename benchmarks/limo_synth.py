"""
limo_py against KISS-ICP on synthetic KITTI-layout sequences, and GA-tuned against default LIMO parameters on
sequences not used in tuning. Writes ``<out>/limo_synth.md`` (``runs/limo_synth``) and its plots ``<out>/img/limo_*.png``;
``--write-docs`` also ``docs/results/limo_synth.md`` and ``docs/results/img/``.

    python benchmarks/limo_synth.py --write-docs         # the documented run (hours on 2 cores, most of it the GA)
    python benchmarks/limo_synth.py --frames 60 --skip-ga  # a quick look, into runs/limo_synth
    python benchmarks/limo_synth.py --speed-only           # the speed table alone: runs/limo_synth/limo_speed.md
    python benchmarks/limo_synth.py --speed-only --write-docs  # ... and docs/results/limo_speed.md

The GA part runs ``ga-tune --target limo`` into ``<out>/limo_synth_ga``, with ``--write-docs`` into
``benchmarks/runs/limo_synth_ga`` (kept in git, so that a GA longer than one sitting resumes where it stopped), or
resumes it there: a finished run is reused, so the GA can run first on its own (``ga-tune resume
benchmarks/runs/limo_synth_ga``, or on a cluster) and the page be written afterwards.

Sequences are rendered once into ``--data`` (``data/synth`` by default, git-ignored) and reused. The page's text outside
its generated block is hand-written and kept.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from _machine import machine_description
from _odometry import ensure_sequence, fitting_lengths, kiss_icp_poses, load_average, odometry_errors
from _page import add_page_arguments, page_paths, write_pages

from limo_py.config import LimoConfig
from limo_py.kitti import KittiSequence
from limo_py.pipeline import STAGES, run_sequence
from limo_py.plots import plot_errors, plot_trajectories
from limo_py.synth import SensorRig

ROOT = Path(__file__).resolve().parent.parent
# Evaluation sequences: (name, preset, seed). Tuning uses seeds 0 and 3 of presets 01 and 04 (as GA-LIMO tuned on
# KITTI 01 and 04); every evaluation sequence is held out from it.
EVALUATION = [("00", "00", 0), ("01", "01", 1), ("04", "04", 1), ("d00", "00", 7), ("d01", "01", 7), ("d04", "04", 7)]
TUNING = [("t01", "01", 0), ("t04", "04", 0), ("t01b", "01", 3), ("t04b", "04", 3)]
#: pipeline (RANSAC) seeds every limo_py figure is averaged over
PIPELINE_SEEDS = (0, 1, 2)
#: the GA run behind the committed page (``--write-docs``)
GA_DIR = ROOT / "benchmarks" / "runs" / "limo_synth_ga"


def limo_on(sequence: KittiSequence, config: LimoConfig) -> tuple[np.ndarray, float]:
    poses, stats = run_sequence(sequence, config, progress=False)
    return poses, stats.seconds_per_frame


def limo_seeds(
    sequence: KittiSequence, config: LimoConfig, lengths: list[float]
) -> tuple[dict[str, float], np.ndarray, float]:
    """limo_py with every pipeline seed: mean errors, the seed-0 poses (for the plots) and the mean s/frame."""
    runs = [limo_on(sequence, config.replace(seed=seed)) for seed in PIPELINE_SEEDS]
    errors = [odometry_errors(sequence.poses, poses, lengths) for poses, _ in runs]
    mean = {key: float(np.mean([e[key] for e in errors])) for key in errors[0]}
    return mean, runs[0][0], float(np.mean([seconds for _, seconds in runs]))


def pin_to_two_cores() -> str:
    """Restrict this process to two cores (the speed goal's budget); :return: the cores used."""
    if hasattr(os, "sched_setaffinity") and len(os.sched_getaffinity(0)) > 2:
        os.sched_setaffinity(0, sorted(os.sched_getaffinity(0))[:2])
    return str(sorted(os.sched_getaffinity(0))) if hasattr(os, "sched_getaffinity") else "all"


def ba_solver_comparison() -> list[tuple[str, float, float, float]]:
    """The Schur LM against scipy's least_squares on one keyframe window with noise and 8 % outliers."""
    sys.path.insert(0, str(ROOT / "tests" / "limo_py"))
    import test_limo_backend as problems

    from limo_py.bundle_adjustment import bundle_adjust
    from limo_py.landmarks import select_landmarks

    rows = []
    for solver, iterations in (("schur", 15), ("scipy", 30), ("scipy", 200)):
        rng = np.random.default_rng(0)
        truth = problems._trajectory(6)
        points = problems._landmarks(rng, 300)
        keyframes = problems._keyframes(truth, points, rng, outlier_fraction=0.08)
        start = problems._perturb(truth, rng)
        config = LimoConfig().replace(**{"ba.solver": solver, "ba.max_iterations": iterations})
        landmarks = select_landmarks(keyframes, start, problems.K, config, {})
        begin = time.perf_counter()
        result = bundle_adjust(start, landmarks, problems.K, config)
        seconds = time.perf_counter() - begin
        translation, rotation = problems._pose_errors(result.poses_cw, truth)
        rows.append((f"{solver} ({iterations} iterations)", seconds, translation, rotation))
    return rows


def run_ga(args: argparse.Namespace, data: Path, out: Path) -> list[dict]:
    """Run the GA into ``out``, or resume it there (a finished run is reused); :return: its finished evaluations."""
    from ga_tune.cli import main as ga_main

    if args.fresh_ga and out.exists():
        shutil.rmtree(out)
    if (out / "checkpoint.json").exists():
        argv = ["resume", str(out), "--workers", str(args.workers), "--no-report"]  # as the fresh run below
    else:
        argv = ["--target", "limo", "--sequences", *[str(data / name) for name, _, _ in TUNING]]
        argv += ["--max-frames", str(args.tune_frames), "--lengths", "50", "100", "--mode", "steady-state"]
        argv += ["--population", str(args.population), "--generations", str(args.generations), "--pairs", str(args.pairs)]
        argv += ["--seeds-per-eval", str(args.seeds_per_eval)]
        argv += ["--executor", "process", "--workers", str(args.workers), "--timeout", "1800"]
        argv += ["--out", str(out), "--no-report", "--seed", "1"]
    if ga_main(argv) != 0:
        raise RuntimeError("ga-tune failed")
    records = [json.loads(line) for line in (out / "journal.jsonl").read_text().splitlines()]
    ok = [r for r in records if r["status"] == "ok"]
    print(f"GA: {len(records)} evaluations, {len(ok)} ok, best fitness {max(r['fitness'] for r in ok):.4f}")
    return ok


def pick_best(ok: list[dict], fitness: Any, top: int) -> tuple[dict[str, float | int], float]:
    """Re-score the ``top`` fittest chromosomes of the journal over every pipeline seed on the tuning sequences
    (one noisy evaluation each picked them) and :return: the best of them and its mean fitness."""
    unique: dict[str, dict] = {}
    for record in sorted(ok, key=lambda r: -r["fitness"]):
        unique.setdefault(record["genome"], record)
    scored = []
    for record in list(unique.values())[:top]:
        mean = float(np.mean([fitness(record["params"], seed=s)[0] for s in PIPELINE_SEEDS]))
        print(f"re-scored {record['params']}: {record['fitness']:.3f} -> {mean:.3f}", flush=True)
        scored.append((mean, dict(record["params"])))
    mean, params = max(scored, key=lambda item: item[0])
    return params, mean


#: The speed sequences at KITTI's resolution, (name, preset, seed): the clean street, the hard street, a hard urban one.
SPEED_SEQUENCES = [("speed04", "04", 2), ("speed04h", "04h", 2), ("speed00h", "00h", 2)]
#: limo_py's variants in the speed table: the parameters each changes from the defaults.
SPEED_VARIANTS: dict[str, dict[str, object]] = {
    "limo_py": {},
    "limo_py, adjustment on the tracking thread": {"ba.threaded": False},
}


def speed_section(data: Path, frames: int, repeats: int, cores: str) -> list[str]:
    """
    limo_py (defaults, and with the bundle adjustment on the tracking thread) and KISS-ICP on the same
    KITTI-resolution sequences, run in turn ``repeats`` times each so that all see the same load; :return: the
    page's lines (median s/frame, the ratios to KISS-ICP, limo_py's stages).
    """
    methods = [*SPEED_VARIANTS, "KISS-ICP"]
    load_before = load_average()
    table = ["| sequence | " + " | ".join(methods) + " | limo_py / KISS-ICP | goal |", "|---" * (len(methods) + 3) + "|"]
    stage_notes = []
    for name, preset, seed in SPEED_SEQUENCES:
        sequence = ensure_sequence(data, preset, seed=seed, frames=frames, rig=SensorRig(scale=1.0), name=name)
        seconds: dict[str, list[float]] = {method: [] for method in methods}
        stages = []
        for _ in range(repeats):
            for label, overrides in SPEED_VARIANTS.items():
                _, stats = run_sequence(sequence, LimoConfig().replace(**overrides), progress=False)
                seconds[label].append(stats.seconds_per_frame)
                if not overrides:
                    stages.append({stage: total / len(stats.seconds) for stage, total in stats.stage_seconds.items()})
            seconds["KISS-ICP"].append(kiss_icp_poses(sequence, deskew=False)[1])
        median = {method: float(np.median(values)) for method, values in seconds.items()}
        table.append(
            f"| {name} (preset {preset}) | "
            + " | ".join(f"{median[m]:.3f} [{min(seconds[m]):.3f}, {max(seconds[m]):.3f}]" for m in methods)
            + f" | {median['limo_py'] / median['KISS-ICP']:.1f} | <= 0.1 |"
        )
        per_stage = {stage: float(np.median([s[stage] for s in stages])) for stage in STAGES}
        stage_notes.append(f"{name} " + ", ".join(f"{stage} {value:.3f}" for stage, value in per_stage.items()))
    return [
        f"## Speed at KITTI resolution (1241x376), on cores {cores}",
        "",
        *table,
        "",
        f"s/frame, the median [min, max] of {repeats} runs each, taken in turn; processing time only (files read "
        f"outside the timer), {frames} frames per sequence. limo_py runs its bundle adjustment on a second thread "
        "(`ba.threaded`), or on the tracking thread in the middle column; KISS-ICP runs on as many threads as it takes. "
        "LIMO in C++ takes about 0.2 s. limo_py's stages (s/frame, the bundle adjustment's is the wait for its thread): "
        + "; ".join(stage_notes)
        + f". Load average before {load_before}, after {load_average()}.",
        "",
    ]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", default=str(ROOT / "data" / "synth"), help="where the synthetic sequences are kept")
    parser.add_argument("--frames", type=int, default=150, help="frames per evaluation sequence")
    parser.add_argument(
        "--scale", type=float, default=1.0, help="image scale of the accuracy and tuning sequences (1: KITTI's 1241x376)"
    )
    parser.add_argument("--speed-frames", type=int, default=40, help="frames of the full-resolution speed sequence")
    parser.add_argument("--speed-repeats", type=int, default=5, help="runs of each method, taken in turn (default 5)")
    parser.add_argument("--speed-only", action="store_true", help="the speed table only, into limo_speed.md")
    parser.add_argument("--tune-frames", type=int, default=80, help="frames of each tuning sequence used by the GA")
    parser.add_argument("--population", type=int, default=16, help="GA population (default 16)")
    parser.add_argument("--generations", type=int, default=5, help="steady-state GA steps (default 5)")
    parser.add_argument("--pairs", type=int, default=4, help="parent pairs per GA step, 2 children each (default 4)")
    parser.add_argument("--workers", type=int, default=1, help="concurrent GA evaluations (default 1)")
    parser.add_argument("--seeds-per-eval", type=int, default=3, help="pipeline seeds averaged per GA evaluation (default 3)")
    parser.add_argument("--rescore", type=int, default=3, help="fittest GA chromosomes re-scored over seeds (default 3)")
    parser.add_argument("--fresh-ga", action="store_true", help="delete the GA run folder instead of resuming it")
    parser.add_argument("--skip-ga", action="store_true")
    add_page_arguments(parser, "limo_synth")
    args = parser.parse_args(argv)
    data = Path(args.data)
    # every page gets its own plots beside it
    image_dirs = [page.parent / "img" for page in page_paths(args, "limo_synth")]
    for images in image_dirs:
        images.mkdir(parents=True, exist_ok=True)
    rig = SensorRig(scale=args.scale)
    cores = pin_to_two_cores()
    if args.speed_only:
        section = speed_section(data, args.speed_frames, args.speed_repeats, cores)
        print("\n".join(section))
        generated = "\n".join([f"Machine: {machine_description()}.", "", *section])
        write_pages(args, "limo_speed", "limo_py's speed against KISS-ICP", generated)
        return 0
    load_before = load_average()
    started = time.time()

    lines = [
        "# limo_py on synthetic KITTI sequences",
        "",
        f"Machine: {machine_description()}; load average at start {load_before}.",
        f"Written by `benchmarks/limo_synth.py` in {{minutes}} min. Accuracy sequences: {args.frames} frames at scale "
        f"{args.scale} ({rig.image_size[0]}x{rig.image_size[1]}, 2x2 supersampled), lidar 64 x 2048. Every limo_py error "
        f"is the mean over the pipeline (RANSAC) seeds {', '.join(map(str, PIPELINE_SEEDS))}; KISS-ICP is deterministic.",
        "",
    ]

    # 1. Accuracy: limo_py (defaults) against KISS-ICP on the same sequences.
    table = [
        "| sequence | lengths (m) | method | t_err (%) | r_err (deg/100 m) | APE RMSE (m) | s/frame |",
        "|---|---|---|---|---|---|---|",
    ]
    results: dict[str, dict] = {}
    for name, preset, seed in EVALUATION:
        sequence = ensure_sequence(data, preset, seed=seed, frames=args.frames, rig=rig, name=name)
        truth = sequence.poses
        lengths = fitting_lengths(truth)
        limo_errors, limo_poses, limo_seconds = limo_seeds(sequence, LimoConfig(), lengths)
        kiss_poses, kiss_seconds = kiss_icp_poses(sequence, deskew=False)
        kiss_errors = odometry_errors(truth, kiss_poses, lengths)
        results[name] = {"truth": truth, "lengths": lengths, "limo": limo_poses}
        results[name].update({"limo_py": limo_errors, "KISS-ICP": kiss_errors})
        for label, e, seconds in (("limo_py", limo_errors, limo_seconds), ("KISS-ICP", kiss_errors, kiss_seconds)):
            table.append(
                f"| {name} (preset {preset}, seed {seed}) | {', '.join(f'{x:.0f}' for x in lengths)} | {label} | "
                f"{e['t_err']:.3f} | {e['r_err']:.3f} | {e['ape']:.3f} | {seconds:.3f} |"
            )
        for images in image_dirs:
            runs = {"limo_py": limo_poses, "KISS-ICP": kiss_poses}
            plot_trajectories(images / f"limo_{name}_trajectory.png", truth, runs, title=name)
            plot_errors(images / f"limo_{name}_errors.png", truth, runs, title=name)
        print("\n".join(table[-2:]), flush=True)
    ratios = [results[n]["limo_py"]["t_err"] / results[n]["KISS-ICP"]["t_err"] for n, _, _ in EVALUATION]
    no_worse = sum(ratio <= 1.0 for ratio in ratios)
    mean_t = {m: np.mean([results[n][m]["t_err"] for n, _, _ in EVALUATION]) for m in ("limo_py", "KISS-ICP")}
    lines += [
        "## Accuracy: limo_py against KISS-ICP",
        "",
        *table,
        "",
        f"Mean t_err over the {len(EVALUATION)} sequences: limo_py {mean_t['limo_py']:.3f} %, KISS-ICP "
        f"{mean_t['KISS-ICP']:.3f} %. limo_py is no worse on {no_worse} of {len(EVALUATION)} sequences; mean t_err ratio "
        f"limo_py / KISS-ICP {np.mean(ratios):.2f}.",
        "",
    ]
    lines += [
        "Plots (seed 0): "
        + ", ".join(
            f"[{n} path](img/limo_{n}_trajectory.png), [{n} errors](img/limo_{n}_errors.png)" for n, _, _ in EVALUATION
        ),
        "",
    ]

    # 2. Speed at KITTI resolution on two cores.
    lines += speed_section(data, args.speed_frames, args.speed_repeats, cores)
    print("\n".join(lines[-12:]), flush=True)

    # 3. Bundle adjustment solvers.
    lines += ["## Bundle adjustment solver: Schur-complement LM against scipy least_squares", ""]
    lines += ["One window (6 keyframes, 300 landmarks, 0.3 px noise, 8 % outliers, start perturbed by 0.3 deg / 5 cm):", ""]
    lines += ["| solver | seconds | max translation error (m) | max rotation error (deg) |", "|---|---|---|---|"]
    for label, seconds, translation, rotation in ba_solver_comparison():
        lines.append(f"| {label} | {seconds:.3f} | {translation:.4f} | {rotation:.4f} |")
    lines.append("")

    # 4. GA-LIMO: tune on the TUNING sequences, compare on the held-out EVALUATION ones.
    if not args.skip_ga:
        for name, preset, seed in TUNING:
            ensure_sequence(data, preset, seed=seed, frames=args.tune_frames, rig=rig, name=name)
        ga_dir = GA_DIR if args.write_docs else Path(args.out) / GA_DIR.name
        evaluations = run_ga(args, data, ga_dir)
        shown_ga_dir = ga_dir.relative_to(ROOT) if ga_dir.is_relative_to(ROOT) else ga_dir
        from limo_py.ga_target import LimoFitness

        tuning_fitness = LimoFitness(
            sequences=[str(data / n) for n, _, _ in TUNING], lengths=(50.0, 100.0), max_frames=args.tune_frames
        )
        default_fitness = np.mean([tuning_fitness(LimoConfig().ga_parameters(), seed=s)[0] for s in PIPELINE_SEEDS])
        best, best_fitness = pick_best(evaluations, tuning_fitness, args.rescore)
        default_rank = 1 + sum(r["fitness"] > default_fitness for r in evaluations)
        tuned = LimoConfig().replace(**{k: (int(v) if k.startswith("max_") else float(v)) for k, v in best.items()})
        ga_table = [
            "| held-out sequence | default t_err (%) | GA t_err (%) | change | default APE (m) | GA APE (m) |",
            "|---|---|---|---|---|---|",
        ]
        changes, tuned_t_err = [], []
        for name, _, _ in EVALUATION:
            r = results[name]
            sequence = KittiSequence(data / "sequences" / name)
            e, tuned_poses, _ = limo_seeds(sequence, tuned, r["lengths"])
            change = (e["t_err"] - r["limo_py"]["t_err"]) / r["limo_py"]["t_err"] * 100.0
            changes.append(change)
            tuned_t_err.append(e["t_err"])
            default = r["limo_py"]
            ga_table.append(
                f"| {name} | {default['t_err']:.3f} | {e['t_err']:.3f} | {change:+.0f} % "
                f"| {default['ape']:.3f} | {e['ape']:.3f} |"
            )
            for images in image_dirs:
                runs = {"LIMO defaults": r["limo"], "GA-LIMO": tuned_poses}
                plot_errors(images / f"limo_{name}_ga_errors.png", r["truth"], runs, title=name)
            print(ga_table[-1], flush=True)
        defaults = LimoConfig().ga_parameters()
        lines += [
            "## GA-LIMO: tuned against default parameters on held-out sequences",
            "",
            f"Tuned with `ga-tune --target limo` on {', '.join(n for n, _, _ in TUNING)} (presets 01 and 04, seeds 0 and 3, "
            f"{args.tune_frames} frames each, fitness 1 / mean devkit t_err over 50 and 100 m segments), steady-state GA, "
            f"population {args.population}, {args.generations} steps of {args.pairs} pairs: {len(evaluations)} evaluations, "
            f"each the mean over {args.seeds_per_eval} pipeline seeds (run folder `{shown_ga_dir}`). The "
            f"{args.rescore} fittest were re-scored over every pipeline seed on the tuning sequences and the best of them "
            "kept. Evaluated on the sequences of the accuracy table, none used in tuning.",
            f"Fitness on the tuning sequences (mean over pipeline seeds): defaults {default_fitness:.3f}, GA best "
            f"{best_fitness:.3f}. The defaults' fitness would rank {default_rank} of {len(evaluations) + 1} in the GA's "
            "journal.",
            "",
            "| parameter | default | GA |",
            "|---|---|---|",
            *[f"| {k} | {defaults[k]} | {best[k]} |" for k in defaults],
            "",
            *ga_table,
            "",
            f"Mean change of t_err per sequence: {np.mean(changes):+.1f} % (goal: at least -10 %); lower on "
            f"{sum(c < 0 for c in changes)} of {len(changes)} sequences. Mean t_err over the held-out sequences (the "
            f"GA's own objective, 1 / fitness): defaults {mean_t['limo_py']:.3f} %, GA {np.mean(tuned_t_err):.3f} % "
            f"({(np.mean(tuned_t_err) / mean_t['limo_py'] - 1) * 100:+.1f} %).",
            "",
        ]
    minutes = (time.time() - started) / 60.0
    lines[3] = lines[3].replace("{minutes}", f"{minutes:.0f}")
    lines.append(f"Load average at the end: {load_average()}.")
    # The title is the page's; the hand-written text after the generated block is kept.
    write_pages(args, "limo_synth", lines[0].removeprefix("# "), "\n".join(lines[2:]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
