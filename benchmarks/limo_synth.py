"""
limo_py against KISS-ICP on synthetic KITTI-layout sequences, and GA-tuned against default LIMO parameters on
sequences not used in tuning. Writes ``docs/results/limo_synth.md`` and plots ``docs/img/limo_*.png``.

    python benchmarks/limo_synth.py                      # the documented run (about 20 minutes on 2 cores)
    python benchmarks/limo_synth.py --frames 60 --skip-ga  # a quick look

Sequences are rendered once into ``--data`` (``data/synth`` by default, git-ignored) and reused.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from limo_py.config import LimoConfig
from limo_py.kitti import KittiSequence
from limo_py.metrics import KITTI_LENGTHS, ape_rmse, kitti_errors
from limo_py.pipeline import run_sequence
from limo_py.plots import plot_errors, plot_trajectories
from limo_py.synth import SensorRig, write_sequence

ROOT = Path(__file__).resolve().parent.parent
# Evaluation sequences: (name, preset, seed). Tuning uses seed 0 of 01 and 04; 00 and the seed-1 sequences are
# held out from it.
EVALUATION = [("00", "00", 0), ("01", "01", 1), ("04", "04", 1)]
TUNING = [("t01", "01", 0), ("t04", "04", 0)]


def machine() -> str:
    """:return: CPU model and core count"""
    model = platform.processor() or "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{model}, {os.cpu_count()} cores"


def load_average() -> str:
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return "n/a"


def ensure_sequence(data: Path, name: str, preset: str, seed: int, frames: int, rig: SensorRig) -> KittiSequence:
    seq_dir = data / "sequences" / name
    if seq_dir.is_dir():
        sequence = KittiSequence(seq_dir)
        if len(sequence) == frames and sequence.image_size == rig.image_size:
            return sequence
        shutil.rmtree(seq_dir)
    write_sequence(data, preset=preset, frames=frames, seed=seed, sequence=name, rig=rig)
    return KittiSequence(seq_dir)


def fitting_lengths(ground_truth: np.ndarray) -> list[float]:
    """The KITTI segment lengths that fit the path (at least one; 50 m and 25 m for short paths)."""
    path = float(np.sum(np.linalg.norm(np.diff(ground_truth[:, :3, 3], axis=0), axis=1)))
    lengths = [length for length in KITTI_LENGTHS if length < path]
    return lengths or [length for length in (50.0, 25.0) if length < path][:1]


def run_kiss_icp(sequence: KittiSequence) -> tuple[np.ndarray, float]:
    """KISS-ICP (lidar only) over the scans; poses converted to camera 0 like KITTI's ground truth."""
    from kiss_icp.config import load_config
    from kiss_icp.kiss_icp import KissICP

    config = load_config(None)
    config.data.deskew = False  # the synthetic scans are captured instantaneously
    config.data.max_range = 100.0
    config.mapping.voxel_size = config.data.max_range / 100.0
    odometry = KissICP(config)
    poses, seconds = [], []
    for index in range(len(sequence)):
        points = sequence.read_lidar(index)[:, :3].astype(np.float64)
        start = time.perf_counter()
        odometry.register_frame(points, np.zeros(len(points)))
        seconds.append(time.perf_counter() - start)
        poses.append(odometry.last_pose.copy())
    velo_to_cam = sequence.calibration.velo_to_cam
    camera = np.array([velo_to_cam @ pose @ np.linalg.inv(velo_to_cam) for pose in poses])
    return camera, float(np.mean(seconds))


def evaluate(ground_truth: np.ndarray, poses: np.ndarray, lengths: list[float]) -> dict[str, float]:
    t_err, r_err = kitti_errors([(ground_truth, poses)], lengths=lengths)
    return {"t_err": t_err, "r_err": r_err, "ape": ape_rmse(ground_truth, poses)}


def limo_on(sequence: KittiSequence, config: LimoConfig) -> tuple[np.ndarray, float]:
    poses, stats = run_sequence(sequence, config, progress=False)
    return poses, stats.seconds_per_frame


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
        config = LimoConfig(ba_solver=solver, ba_max_iterations=iterations)
        landmarks = select_landmarks(keyframes, start, problems.K, config, {})
        begin = time.perf_counter()
        result = bundle_adjust(start, landmarks, problems.K, config)
        seconds = time.perf_counter() - begin
        translation, rotation = problems._pose_errors(result.poses_cw, truth)
        rows.append((f"{solver} ({iterations} iterations)", seconds, translation, rotation))
    return rows


def run_ga(data: Path, frames: int, population: int, generations: int, out: Path) -> dict[str, float | int]:
    from ga_tune.cli import main as ga_main

    if out.exists():
        shutil.rmtree(out)
    argv = ["--target", "limo", "--sequences", *[str(data / name) for name, _, _ in TUNING], "--max-frames", str(frames)]
    argv += ["--lengths", "50", "100", "--mode", "generational", "--population", str(population)]
    argv += ["--generations", str(generations), "--executor", "process", "--out", str(out), "--no-report", "--seed", "1"]
    if ga_main(argv) != 0:
        raise RuntimeError("ga-tune failed")
    records = [json.loads(line) for line in (out / "journal.jsonl").read_text().splitlines()]
    ok = [r for r in records if r["status"] == "ok"]
    best = max(ok, key=lambda r: r["fitness"])
    print(f"GA: {len(records)} evaluations, {len(ok)} ok, best fitness {best['fitness']:.4f}")
    return dict(best["params"])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", default=str(ROOT / "data" / "synth"), help="where the synthetic sequences are kept")
    parser.add_argument("--frames", type=int, default=150, help="frames per evaluation sequence")
    parser.add_argument("--scale", type=float, default=0.5, help="image scale of the accuracy sequences")
    parser.add_argument("--speed-frames", type=int, default=40, help="frames of the full-resolution speed sequence")
    parser.add_argument("--tune-frames", type=int, default=80, help="frames of each tuning sequence used by the GA")
    parser.add_argument("--population", type=int, default=6)
    parser.add_argument("--generations", type=int, default=2)
    parser.add_argument("--skip-ga", action="store_true")
    parser.add_argument("--results", default=str(ROOT / "docs" / "results" / "limo_synth.md"))
    parser.add_argument("--images", default=str(ROOT / "docs" / "img"))
    args = parser.parse_args(argv)
    data, images = Path(args.data), Path(args.images)
    images.mkdir(parents=True, exist_ok=True)
    rig = SensorRig(scale=args.scale)
    cores = pin_to_two_cores()
    load_before = load_average()
    started = time.time()

    lines = [
        "# limo_py on synthetic KITTI sequences",
        "",
        f"Machine: {machine()}; load average at start {load_before} (the machine was shared: timings are noisy).",
        f"Written by `benchmarks/limo_synth.py` in {{minutes}} min. Accuracy sequences: {args.frames} frames at scale "
        f"{args.scale} ({rig.image_size[0]}x{rig.image_size[1]}, 2x2 supersampled), lidar 64 x 2048.",
        "",
    ]

    # 1. Accuracy: limo_py (defaults) against KISS-ICP on the same sequences.
    table = [
        "| sequence | lengths (m) | method | t_err (%) | r_err (deg/100 m) | APE RMSE (m) | s/frame |",
        "|---|---|---|---|---|---|---|",
    ]
    results: dict[str, dict] = {}
    for name, preset, seed in EVALUATION:
        sequence = ensure_sequence(data, name, preset, seed, args.frames, rig)
        truth = sequence.poses
        lengths = fitting_lengths(truth)
        limo_poses, limo_seconds = limo_on(sequence, LimoConfig())
        kiss_poses, kiss_seconds = run_kiss_icp(sequence)
        results[name] = {"truth": truth, "lengths": lengths, "limo": limo_poses, "kiss": kiss_poses}
        for label, poses, seconds in (("limo_py", limo_poses, limo_seconds), ("KISS-ICP", kiss_poses, kiss_seconds)):
            e = evaluate(truth, poses, lengths)
            results[name][label] = e
            table.append(
                f"| {name} (preset {preset}, seed {seed}) | {', '.join(f'{x:.0f}' for x in lengths)} | {label} | "
                f"{e['t_err']:.2f} | {e['r_err']:.3f} | {e['ape']:.3f} | {seconds:.3f} |"
            )
        plot_trajectories(
            images / f"limo_{name}_trajectory.png", truth, {"limo_py": limo_poses, "KISS-ICP": kiss_poses}, title=name
        )
        plot_errors(images / f"limo_{name}_errors.png", truth, {"limo_py": limo_poses, "KISS-ICP": kiss_poses}, title=name)
        print("\n".join(table[-2:]))
    ratio = np.mean([results[n]["limo_py"]["t_err"] / results[n]["KISS-ICP"]["t_err"] for n, _, _ in EVALUATION])
    lines += [
        "## Accuracy: limo_py against KISS-ICP",
        "",
        *table,
        "",
        f"Mean t_err ratio limo_py / KISS-ICP: {ratio:.2f}.",
        "",
    ]
    lines += [
        "Plots: " + ", ".join(f"`docs/img/limo_{n}_trajectory.png`, `docs/img/limo_{n}_errors.png`" for n, _, _ in EVALUATION),
        "",
    ]

    # 2. Speed at KITTI resolution on two cores.
    speed_rig = SensorRig(scale=1.0)
    speed_seq = ensure_sequence(data, "speed04", "04", 2, args.speed_frames, speed_rig)
    _, limo_speed = limo_on(speed_seq, LimoConfig())
    _, kiss_speed = run_kiss_icp(speed_seq)
    speed = {"limo": limo_speed, "kiss": kiss_speed}
    lines += [
        f"## Speed at KITTI resolution (1241x376), on cores {cores}",
        "",
        "| method | s/frame | goal |",
        "|---|---|---|",
        f"| limo_py | {speed['limo']:.3f} | <= 0.2 (LIMO in C++) |",
        f"| KISS-ICP | {speed['kiss']:.3f} | |",
        "",
        f"limo_py / KISS-ICP time ratio: {speed['limo'] / speed['kiss']:.1f}. Processing time only (files read outside "
        f"the timer), {args.speed_frames} frames of preset 04.",
        "",
    ]
    print(lines[-5:-3])

    # 3. Bundle adjustment solvers.
    lines += ["## Bundle adjustment solver: Schur-complement LM against scipy least_squares", ""]
    lines += ["One window (6 keyframes, 300 landmarks, 0.3 px noise, 8 % outliers, start perturbed by 0.3 deg / 5 cm):", ""]
    lines += ["| solver | seconds | max translation error (m) | max rotation error (deg) |", "|---|---|---|---|"]
    for label, seconds, translation, rotation in ba_solver_comparison():
        lines.append(f"| {label} | {seconds:.3f} | {translation:.4f} | {rotation:.4f} |")
    lines.append("")

    # 4. GA-LIMO: tune on the seed-0 01 and 04 sequences, compare on the held-out ones.
    if not args.skip_ga:
        for name, preset, seed in TUNING:
            ensure_sequence(data, name, preset, seed, args.tune_frames, rig)
        ga_dir = ROOT / "runs" / "limo_synth_ga"
        best = run_ga(data, args.tune_frames, args.population, args.generations, ga_dir)
        from limo_py.ga_target import LimoFitness

        tuning_fitness = LimoFitness(
            sequences=[str(data / n) for n, _, _ in TUNING], lengths=(50.0, 100.0), max_frames=args.tune_frames
        )
        default_fitness, _ = tuning_fitness(LimoConfig().ga_parameters(), seed=0)
        best_fitness, _ = tuning_fitness(best, seed=0)
        tuned = LimoConfig().replace(**{k: (int(v) if k.startswith("max_") else float(v)) for k, v in best.items()})
        ga_table = [
            "| held-out sequence | default t_err (%) | GA t_err (%) | change | default APE (m) | GA APE (m) |",
            "|---|---|---|---|---|---|",
        ]
        changes = []
        for name, _, _ in EVALUATION:
            r = results[name]
            sequence = KittiSequence(data / "sequences" / name)
            tuned_poses, _ = limo_on(sequence, tuned)
            e = evaluate(r["truth"], tuned_poses, r["lengths"])
            change = (e["t_err"] - r["limo_py"]["t_err"]) / r["limo_py"]["t_err"] * 100.0
            changes.append(change)
            default = r["limo_py"]
            ga_table.append(
                f"| {name} | {default['t_err']:.2f} | {e['t_err']:.2f} | {change:+.0f} % "
                f"| {default['ape']:.3f} | {e['ape']:.3f} |"
            )
            plot_errors(
                images / f"limo_{name}_ga_errors.png",
                r["truth"],
                {"LIMO defaults": r["limo"], "GA-LIMO": tuned_poses},
                title=name,
            )
        defaults = LimoConfig().ga_parameters()
        lines += [
            "## GA-LIMO: tuned against default parameters on held-out sequences",
            "",
            f"Tuned with `ga-tune --target limo` on {', '.join(n for n, _, _ in TUNING)} (presets 01 and 04, seed 0, "
            f"{args.tune_frames} frames each, fitness 1 / mean devkit t_err over 50 and 100 m segments), generational GA, "
            f"population {args.population}, {args.generations} generations; evaluated on sequences not used in tuning.",
            f"Fitness on the tuning sequences (seed 0): defaults {default_fitness:.3f}, GA best {best_fitness:.3f}.",
            "",
            "| parameter | default | GA |",
            "|---|---|---|",
            *[f"| {k} | {defaults[k]} | {best[k]} |" for k in defaults],
            "",
            *ga_table,
            "",
            f"Mean change of t_err: {np.mean(changes):+.1f} % (goal: at least -10 %).",
            "",
        ]
    minutes = (time.time() - started) / 60.0
    lines[3] = lines[3].replace("{minutes}", f"{minutes:.0f}")
    lines.append(f"Load average at the end: {load_average()}.")
    Path(args.results).parent.mkdir(parents=True, exist_ok=True)
    Path(args.results).write_text("\n".join(lines) + "\n")
    print(f"-> {args.results}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
