"""
limo_py and KISS-ICP on the hard synthetic presets (every difficulty knob on) against the clean ones, per kind of
sequence (urban, street, highway). Writes ``<out>/limo_hard.md`` (``runs/limo_hard``), with ``--write-docs`` also
``docs/results/limo_hard.md``.

    python benchmarks/limo_hard.py --data /tmp/limo_hard --calibration nominal true --write-docs    # the documented run
    python benchmarks/limo_hard.py --data /tmp/limo_hard --frames 60 --world-seeds 1    # a quick look

limo_py runs as ``limo-run`` does (``run_sequence`` with the default ``LimoConfig``) and is scored as ``limo-eval``
does (``kitti_errors``, ``ape_rmse``), once per pipeline seed. KISS-ICP runs on the same scans: on the clean presets
without deskewing (their scans are instantaneous), on the hard ones both with deskewing (per-point times from the
azimuth, as KISS-ICP's KITTI-raw loader gives them) and without. Every preset is rendered from each of
``--world-seeds`` (another world: layout, drive, mounting and clock errors) as ``<preset>_s<world seed>``, once into
``--data`` and reused (``benchmarks/ga_limo.py`` names its renders the same way). The page's goal table holds issue
29's section 2 against every hard sequence but the highway: limo_py's mean t_err no worse than KISS-ICP's without
deskewing, on the same sequence in the same run. ``--calibration nominal true`` also runs limo_py on each hard render
with its true camera-lidar mounting and lidar clock offset (``truth.json``; a diagnosis of limo_py's own bias, which
the hidden mounting error can hide; the goal stays with ``calib.txt``'s nominal calibration, the one a user has).
"""

from __future__ import annotations

import argparse
import sys
import time
from itertools import product
from pathlib import Path

import numpy as np
from _cli import UsageError, parse_seeds
from _machine import machine_description
from _odometry import (
    LIMO_TRUE_CALIBRATION,
    add_calibration_argument,
    ensure_sequence,
    fitting_lengths,
    kiss_icp_poses,
    load_average,
    odometry_errors,
    path_length,
    with_true_calibration,
)
from _page import add_page_arguments, write_pages

import limo_py
from limo_py.config import LimoConfig
from limo_py.kitti import KittiSequence
from limo_py.pipeline import TrackingLostError, run_sequence
from limo_py.synth import PRESETS, SensorRig

ROOT = Path(__file__).resolve().parent.parent
#: (clean preset, hard presets of the same kind)
PAIRS = (("00", ("00h", "05h")), ("04", ("04h",)), ("01", ("01h",)))
DEFAULT_WORLD_SEEDS = "1,2"
PIPELINE_SEEDS = (0, 1)
#: the kind on which section 2's goal is only reported (KISS-ICP may degenerate there), not required
REPORTED_ONLY = "highway"
KISS_REFERENCE = "KISS-ICP (no deskew)"


def run_limo(
    sequence: KittiSequence, truth: np.ndarray, lengths: list[float], overrides: dict[str, float] | None = None
) -> tuple[dict[str, float] | None, str]:
    """limo_py over every pipeline seed, with ``overrides`` of its default configuration; :return: the mean errors
    against ``truth`` (None if a seed lost tracking) and a note."""
    runs, seconds = [], []
    for seed in PIPELINE_SEEDS:
        try:
            poses, stats = run_sequence(sequence, LimoConfig().replace(seed=seed, **(overrides or {})), progress=False)
        except TrackingLostError as error:
            return None, f"seed {seed}: tracking lost ({error})"
        runs.append(odometry_errors(truth, poses, lengths))
        seconds.append(stats.seconds_per_frame)
    mean = {key: float(np.mean([run[key] for run in runs])) for key in runs[0]}
    spread = ", ".join(f"{run['t_err']:.3f}" for run in runs)
    return mean, f"t_err per seed {spread}; {np.mean(seconds):.3f} s/frame"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", default=str(ROOT / "data" / "synth_hard"), help="where the sequences are kept")
    parser.add_argument("--frames", type=int, default=300, help="frames per sequence (10 Hz)")
    parser.add_argument("--scale", type=float, default=0.5, help="image scale (1: KITTI's 1241x376)")
    parser.add_argument(
        "--world-seeds",
        default=DEFAULT_WORLD_SEEDS,
        help=f"worlds to render every preset from: a list '1,2', a range '1-3' or one seed (default {DEFAULT_WORLD_SEEDS})",
    )
    add_calibration_argument(parser)
    add_page_arguments(parser, "limo_hard")
    args = parser.parse_args(argv)
    try:
        world_seeds = parse_seeds(args.world_seeds, "--world-seeds")
    except UsageError as error:
        parser.error(str(error))
    if args.frames < 2:
        parser.error(f"--frames {args.frames}: a sequence needs at least 2 frames")
    data = Path(args.data)
    rig = SensorRig(scale=args.scale)
    command = "python benchmarks/limo_hard.py " + " ".join(argv if argv is not None else sys.argv[1:])
    load_before, started = load_average(), time.time()
    rendered: list[str] = []  # the sequences this run rendered (the others were in --data already)
    table = [
        "| kind | sequence | world seed | path (m) | segments (m) | method | t_err (%) | r_err (deg/100 m) | APE RMSE (m) "
        "| path ratio |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    goal = ["| sequence | world seed | kind | limo_py t_err (%) | KISS-ICP t_err (%) | goal |", "|---|---|---|---|---|---|"]
    met, required = 0, 0
    notes: list[str] = []
    # t_err by kind, "clean" or "hard", and method, over the sequences of the kind and the world seeds
    t_errs: dict[str, dict[str, dict[str, list[float]]]] = {}
    for world_seed, (clean, hard) in product(world_seeds, PAIRS):
        for preset in (clean, *hard):
            kind, family = PRESETS[preset].kind, "hard" if preset in hard else "clean"
            name = f"{preset}_s{world_seed}"
            sequence = ensure_sequence(
                data, preset, seed=world_seed, frames=args.frames, rig=rig, name=name, rendered=rendered
            )
            truth = sequence.poses
            assert truth is not None
            lengths = fitting_lengths(truth)
            if not lengths:
                path = path_length(truth)
                parser.error(f"--frames {args.frames}: {name}'s path is {path:.0f} m, shorter than any segment; give more")
            rows: list[tuple[str, dict[str, float] | None]] = []
            if "nominal" in args.calibration or family == "clean":  # a clean render's calib.txt is its truth
                limo, note = run_limo(sequence, truth, lengths)
                notes.append(f"- {name} limo_py: {note}")
                rows.append(("limo_py", limo))
            if "true" in args.calibration and family == "hard":
                corrected, overrides = with_true_calibration(sequence)
                limo_true, note = run_limo(corrected, truth, lengths, overrides)
                notes.append(f"- {name} {LIMO_TRUE_CALIBRATION}: {note}")
                rows.append((LIMO_TRUE_CALIBRATION, limo_true))
            for deskew in (False, True) if family == "hard" else (False,):
                label = f"KISS-ICP ({'deskew' if deskew else 'no deskew'})"
                rows.append((label, odometry_errors(truth, kiss_icp_poses(sequence, deskew=deskew)[0], lengths)))
            segments = ", ".join(f"{x:.0f}" for x in lengths)
            for label, e in rows:
                cells = (
                    "tracking lost | | | "
                    if e is None
                    else f"{e['t_err']:.3f} | {e['r_err']:.3f} | {e['ape']:.3f} | {e['path_ratio']:.4f}"
                )
                table.append(
                    f"| {kind} | {preset} ({family}) | {world_seed} | {path_length(truth):.0f} | {segments} | {label} "
                    f"| {cells} |"
                )
                if e is not None:
                    t_errs.setdefault(kind, {}).setdefault(family, {}).setdefault(label, []).append(e["t_err"])
            if family == "hard" and "nominal" in args.calibration:
                kiss = dict(rows)[KISS_REFERENCE]
                assert kiss is not None  # KISS-ICP always returns poses
                ok = limo is not None and limo["t_err"] <= kiss["t_err"]
                verdict = "reported only" if kind == REPORTED_ONLY else ("met" if ok else "not met")
                if kind != REPORTED_ONLY:
                    required, met = required + 1, met + ok
                limo_cell = "tracking lost" if limo is None else f"{limo['t_err']:.3f}"
                goal.append(f"| {preset} | {world_seed} | {kind} | {limo_cell} | {kiss['t_err']:.3f} | {verdict} |")
            print("\n".join(table[-len(rows) :]), flush=True)
    summary = ["| kind | method | clean t_err (%) | hard t_err (%) | hard / clean |", "|---|---|---|---|---|"]
    for kind, families in t_errs.items():
        for label, hard_values in families.get("hard", {}).items():
            # The clean scans are instantaneous: KISS-ICP ran on them without deskewing; their calib.txt is their truth.
            clean_label = {LIMO_TRUE_CALIBRATION: "limo_py"}.get(
                label, "KISS-ICP (no deskew)" if label.startswith("KISS") else label
            )
            clean_values = families.get("clean", {}).get(clean_label)
            hard_mean = float(np.mean(hard_values))
            if clean_values:
                clean_mean = float(np.mean(clean_values))
                summary.append(f"| {kind} | {label} | {clean_mean:.3f} | {hard_mean:.3f} | {hard_mean / clean_mean:.1f} |")
            else:
                summary.append(f"| {kind} | {label} | tracking lost | {hard_mean:.3f} | |")
    minutes = (time.time() - started) / 60.0
    lines = [
        f"Machine: {machine_description()}; load average at start {load_before}, at the end {load_average()}.",
        f"Command: `{command}` ({minutes:.0f} min, rendering {', '.join(rendered) or 'nothing'} included). Sequences: "
        f"{args.frames} frames, world seeds {', '.join(map(str, world_seeds))}, "
        f"scale {args.scale} ({rig.image_size[0]}x{rig.image_size[1]}, 2x2 supersampled), lidar 64 x "
        f"{rig.azimuth_samples}. limo_py: mean over the pipeline seeds {', '.join(map(str, PIPELINE_SEEDS))}, default "
        f"LimoConfig (limo_py imported from `{Path(limo_py.__file__).parent}`); KISS-ICP is deterministic. Segments: "
        "the devkit lengths (100..800 m) that fit each path.",
        "",
        "## Per kind of sequence (means over the sequences of a kind and the world seeds; never across kinds)",
        "",
        *summary,
        "",
        f"## The goal: limo_py no worse than {KISS_REFERENCE} on each hard sequence ({REPORTED_ONLY}: reported only)",
        "",
        f"Met on {met} of {required}." if required else "Not measured: limo_py ran with the true calibration only.",
        "",
        *goal,
        "",
        "## Per sequence",
        "",
        *table,
        "",
        *notes,
    ]
    write_pages(args, "limo_hard", "limo_py on the hard synthetic presets", "\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
