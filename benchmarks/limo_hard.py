"""
limo_py and KISS-ICP on the hard synthetic presets (every difficulty knob on) against the clean ones, per kind of
sequence (urban, street, highway). Writes ``<out>/limo_hard.md`` (``runs/limo_hard``), with ``--write-docs`` also
``docs/results/limo_hard.md``.

    python benchmarks/limo_hard.py --data /tmp/limo_hard --write-docs    # the documented run (about 40 min on 2 cores)
    python benchmarks/limo_hard.py --data /tmp/limo_hard --frames 60     # a quick look

limo_py runs as ``limo-run`` does (``run_sequence`` with the default ``LimoConfig``) and is scored as ``limo-eval``
does (``kitti_errors``, ``ape_rmse``), once per pipeline seed. KISS-ICP runs on the same scans: on the clean presets
without deskewing (their scans are instantaneous), on the hard ones both with deskewing (per-point times from the
azimuth, as KISS-ICP's KITTI-raw loader gives them) and without. Sequences are rendered once into ``--data`` and reused.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from _machine import machine_description
from _odometry import ensure_sequence, fitting_lengths, kiss_icp_poses, load_average, odometry_errors, path_length
from _page import add_page_arguments, write_pages

import limo_py
from limo_py.config import LimoConfig
from limo_py.kitti import KittiSequence
from limo_py.pipeline import TrackingLostError, run_sequence
from limo_py.synth import PRESETS, SensorRig

ROOT = Path(__file__).resolve().parent.parent
#: (clean preset, hard presets of the same kind); seed 1 for every sequence.
PAIRS = (("00", ("00h", "05h")), ("04", ("04h",)), ("01", ("01h",)))
SEED = 1
PIPELINE_SEEDS = (0, 1)


def run_limo(sequence: KittiSequence, truth: np.ndarray, lengths: list[float]) -> tuple[dict[str, float] | None, str]:
    """limo_py over every pipeline seed; :return: the mean errors against ``truth`` (None if a seed lost tracking) and a
    note."""
    runs, seconds = [], []
    for seed in PIPELINE_SEEDS:
        try:
            poses, stats = run_sequence(sequence, LimoConfig().replace(seed=seed), progress=False)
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
    add_page_arguments(parser, "limo_hard")
    args = parser.parse_args(argv)
    data = Path(args.data)
    rig = SensorRig(scale=args.scale)
    command = "python benchmarks/limo_hard.py " + " ".join(argv if argv is not None else sys.argv[1:])
    load_before, started = load_average(), time.time()
    rendered: list[str] = []  # the sequences this run rendered (the others were in --data already)
    table = [
        "| kind | sequence | path (m) | segments (m) | method | t_err (%) | r_err (deg/100 m) | APE RMSE (m) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    notes: list[str] = []
    # t_err by kind, "clean" or "hard", and method
    t_errs: dict[str, dict[str, dict[str, list[float]]]] = {}
    for clean, hard in PAIRS:
        for preset in (clean, *hard):
            kind, family = PRESETS[preset].kind, "hard" if preset in hard else "clean"
            sequence = ensure_sequence(data, preset, seed=SEED, frames=args.frames, rig=rig, rendered=rendered)
            truth = sequence.poses
            assert truth is not None
            lengths = fitting_lengths(truth)
            limo, note = run_limo(sequence, truth, lengths)
            notes.append(f"- {preset} limo_py: {note}")
            rows: list[tuple[str, dict[str, float] | None]] = [("limo_py", limo)]
            for deskew in (False, True) if family == "hard" else (False,):
                label = f"KISS-ICP ({'deskew' if deskew else 'no deskew'})"
                rows.append((label, odometry_errors(truth, kiss_icp_poses(sequence, deskew=deskew)[0], lengths)))
            segments = ", ".join(f"{x:.0f}" for x in lengths)
            for label, e in rows:
                cells = "tracking lost | | " if e is None else f"{e['t_err']:.3f} | {e['r_err']:.3f} | {e['ape']:.3f}"
                table.append(f"| {kind} | {preset} ({family}) | {path_length(truth):.0f} | {segments} | {label} | {cells} |")
                if e is not None:
                    t_errs.setdefault(kind, {}).setdefault(family, {}).setdefault(label, []).append(e["t_err"])
            print("\n".join(table[-len(rows) :]), flush=True)
    summary = ["| kind | method | clean t_err (%) | hard t_err (%) | hard / clean |", "|---|---|---|---|---|"]
    for kind, families in t_errs.items():
        for label, hard_values in families.get("hard", {}).items():
            # The clean scans are instantaneous: KISS-ICP ran on them without deskewing.
            clean_values = families.get("clean", {}).get("KISS-ICP (no deskew)" if label.startswith("KISS") else label)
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
        f"{args.frames} frames, seed {SEED}, "
        f"scale {args.scale} ({rig.image_size[0]}x{rig.image_size[1]}, 2x2 supersampled), lidar 64 x "
        f"{rig.azimuth_samples}. limo_py: mean over the pipeline seeds {', '.join(map(str, PIPELINE_SEEDS))}, default "
        f"LimoConfig (limo_py imported from `{Path(limo_py.__file__).parent}`); KISS-ICP is deterministic. Segments: "
        "the devkit lengths (100..800 m) that fit each path.",
        "",
        "## Per kind of sequence (means over the sequences of a kind; never across kinds)",
        "",
        *summary,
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
