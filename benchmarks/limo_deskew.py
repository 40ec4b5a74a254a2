"""
limo_py with its defaults, without the bundle adjustment's motion prior (``ba.motion_prior_weight=0``: the defaults
before it), and without lidar deskewing (``depth.deskew``) or with another exposure normalisation
(``tracking.normalise_images``), against KISS-ICP on the hard synthetic presets, per sequence and per kind of sequence
(urban, street, highway), never one mean across kinds. Writes ``<out>/limo_deskew.md`` (``runs/limo_deskew``; with
``--write-docs`` also ``docs/results/limo_deskew.md``) after every sequence, so that a cut-short run leaves what it
measured.

    python benchmarks/limo_deskew.py --data /tmp/limo_deskew --write-docs             # the documented run
    python benchmarks/limo_deskew.py --data /tmp/limo_deskew --frames 40 --seeds 0    # a quick look

limo_py runs as ``limo-run`` does (``run_sequence``), each variant once per pipeline seed, and is scored as
``limo-eval`` does (``kitti_errors`` over the devkit's segment lengths that fit the path, ``ape_rmse``). KISS-ICP runs
on the same scans without deskewing and with it (per-point times from the azimuth, as its KITTI-raw loader gives
them). Sequences are rendered once into ``--data`` (world seed 1) and reused.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from _machine import machine_description
from _odometry import ensure_sequence, fitting_lengths, kiss_icp_poses, load_average, odometry_errors, path_length
from _page import add_page_arguments, page_paths, write_page

from limo_py.config import LimoConfig
from limo_py.kitti import KittiSequence
from limo_py.pipeline import TrackingLostError, run_sequence
from limo_py.synth import PRESETS, SensorRig

HARD_PRESETS = ("00h", "05h", "04h", "01h")
WORLD_SEED = 1
#: limo_py's variants: the parameters each changes from the default LimoConfig.
VARIANTS: dict[str, dict[str, object]] = {
    "limo_py, defaults": {},
    "limo_py, no motion prior (before)": {"ba.motion_prior_weight": 0.0},
    "limo_py, no deskew": {"depth.deskew": False},
    "limo_py, raw images": {"tracking.normalise_images": "none"},
    "limo_py, CLAHE": {"tracking.normalise_images": "clahe"},
}


def run_limo(
    sequence: KittiSequence, changes: dict[str, object], seeds: list[int], lengths: list[float]
) -> tuple[dict[str, float] | None, str]:
    """One limo_py variant over every pipeline seed; :return: the mean scores (None if a seed lost tracking) and the
    per-seed t_err with the time per frame."""
    assert sequence.poses is not None
    runs, seconds = [], []
    for seed in seeds:
        try:
            poses, stats = run_sequence(sequence, LimoConfig().replace(seed=seed, **changes), progress=False)
        except TrackingLostError as error:
            return None, f"seed {seed}: tracking lost ({error})"
        runs.append(odometry_errors(sequence.poses, poses, lengths))
        seconds.append(stats.seconds_per_frame)
    mean = {key: float(np.mean([run[key] for run in runs])) for key in runs[0]}
    mean["seconds"] = float(np.mean(seconds))
    return mean, " / ".join(f"{run['t_err']:.3f}" for run in runs)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", default="/tmp/limo_deskew", help="where the sequences are kept")
    parser.add_argument("--frames", type=int, default=200, help="frames per sequence (10 Hz)")
    parser.add_argument("--scale", type=float, default=0.5, help="image scale (1: KITTI's 1241x376)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1], help="limo_py pipeline seeds")
    parser.add_argument("--presets", nargs="+", default=list(HARD_PRESETS), choices=HARD_PRESETS)
    add_page_arguments(parser, "limo_deskew")
    args = parser.parse_args(argv)
    data, rig = Path(args.data), SensorRig(scale=args.scale)
    command = "python benchmarks/limo_deskew.py " + " ".join(argv if argv is not None else sys.argv[1:])
    load_before, started, rendered = load_average(), time.time(), []
    table = [
        "| kind | sequence | path (m) | segments (m) | method | t_err (%) | t_err per seed | r_err (deg/100 m) "
        "| APE RMSE (m) | s/frame |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    by_kind: dict[str, dict[str, list[float]]] = {}
    for preset in args.presets:
        kind = PRESETS[preset].kind
        sequence = ensure_sequence(data, preset, seed=WORLD_SEED, frames=args.frames, rig=rig, rendered=rendered)
        assert sequence.poses is not None
        lengths = fitting_lengths(sequence.poses)
        rows: list[tuple[str, dict[str, float] | None, str]] = []
        for label, changes in VARIANTS.items():
            rows.append((label, *run_limo(sequence, changes, args.seeds, lengths)))
        for deskew in (False, True):
            poses, seconds = kiss_icp_poses(sequence, deskew=deskew)
            kiss = odometry_errors(sequence.poses, poses, lengths) | {"seconds": seconds}
            rows.append((f"KISS-ICP ({'deskew' if deskew else 'no deskew'})", kiss, "deterministic"))
        segments = ", ".join(f"{length:.0f}" for length in lengths)
        for label, result, note in rows:
            cells = (
                f"tracking lost | {note} | | |"
                if result is None
                else f"{result['t_err']:.3f} | {note} | {result['r_err']:.3f} | {result['ape']:.3f} | {result['seconds']:.3f}"
            )
            table.append(f"| {kind} | {preset} | {path_length(sequence.poses):.0f} | {segments} | {label} | {cells} |")
            if result is not None:
                by_kind.setdefault(kind, {}).setdefault(label, []).append(result["t_err"])
        print("\n".join(table[-len(rows) :]), flush=True)
        summary = ["| kind | method | sequences | mean t_err (%) |", "|---|---|---|---|"]
        for kind_name, methods in by_kind.items():
            for label, values in methods.items():
                summary.append(f"| {kind_name} | {label} | {len(values)} | {np.mean(values):.3f} |")
        minutes = (time.time() - started) / 60.0
        lines = [
            f"Machine: {machine_description()}; load average at start {load_before}, now {load_average()}.",
            f"Command: `{command}` ({minutes:.0f} min so far, rendering {', '.join(rendered) or 'nothing'} included). "
            f"Sequences: {args.frames} frames, world seed {WORLD_SEED}, scale {args.scale} ({rig.image_size[0]}x"
            f"{rig.image_size[1]}, 2x2 supersampled), lidar 64 x {rig.azimuth_samples}. limo_py: mean over the pipeline "
            f"seeds {', '.join(map(str, args.seeds))}, default LimoConfig except the option named; KISS-ICP "
            "is deterministic. Segments: the devkit lengths (100..800 m) that fit each path.",
            "",
            "## Per kind of sequence (means over the sequences of one kind; never across kinds)",
            "",
            *summary,
            "",
            "## Per sequence",
            "",
            *table,
        ]
        for page in page_paths(args, "limo_deskew"):
            write_page(page, "limo_py: motion prior, lidar deskewing and exposure normalisation", "\n".join(lines))
    print(f"-> {', '.join(map(str, page_paths(args, 'limo_deskew')))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
