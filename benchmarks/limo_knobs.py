"""
What each difficulty knob of the hard presets costs: limo_py (defaults) and KISS-ICP on the same world with one group of
knobs turned off at a time (set to the clean presets' values), against the same world with every knob on. Per sequence,
t_err and the path-length ratio (estimated over true path), so that a knob whose errors cancel another's shows as a
change of sign. The world, the route and every other knob stay the same: each effect draws from its own random stream.
``--calibration true`` also runs limo_py with each render's true camera-lidar mounting and lidar clock offset (from its
``truth.json``, not its ``calib.txt``): a diagnosis of limo_py's own bias, which the hidden mounting error can hide.

    python benchmarks/limo_knobs.py --data /tmp/limo_knobs --calibration nominal true --write-docs    # the documented run
    python benchmarks/limo_knobs.py --data /tmp/limo_knobs --frames 40 --presets 04h --variants "no vignetting"

Writes ``<out>/limo_knobs.md`` (``runs/limo_knobs``), with ``--write-docs`` also ``docs/results/limo_knobs.md``, after
every sequence. Every finished run is journalled in ``<out>/limo_knobs.jsonl`` and not repeated when the same command
runs again; sequences are rendered once into ``--data`` and reused.
"""

from __future__ import annotations

import argparse
import sys
import time
from functools import partial
from pathlib import Path

import numpy as np
from _machine import machine_description
from _odometry import (
    LIMO_TRUE_CALIBRATION,
    RunJournal,
    add_calibration_argument,
    ensure_sequence,
    fitting_lengths,
    kiss_icp_poses,
    load_average,
    odometry_errors,
    with_true_calibration,
)
from _page import add_page_arguments, write_pages

from limo_py.config import LimoConfig
from limo_py.kitti import KittiSequence
from limo_py.pipeline import TrackingLostError, run_sequence
from limo_py.synth import PRESETS, SensorRig

NAME = "limo_knobs"
#: what a journalled run's key is made of (its result: the run's errors, or null where limo_py lost tracking)
KEY_FIELDS = "sequence|frames|scale|method|seed"
HARD_PRESETS = ("00h", "05h", "04h", "01h")
WORLD_SEED = 1
#: the variants: the knobs each turns off (to the clean presets' values); "all knobs on" is the hard preset itself
VARIANTS: dict[str, dict[str, object]] = {
    "all knobs on": {},
    "no mounting error": {"extrinsic_rotation_deg": 0.0, "extrinsic_translation_m": 0.0},
    "no clock offset": {"lidar_time_offset_s": 0.0},
    "instantaneous lidar": {"lidar_sweep": False},
    "no lidar dropouts or range noise": {"lidar_dropout": 0.0, "glass_dropout": 0.0, "range_noise_per_m": 0.0},
    "no vignetting": {"vignetting": 0.0},
    "no motion blur": {"exposure_time_s": 0.0},
    "no exposure changes": {"auto_exposure": False, "exposure_variation": 0.0},
    "no sensor noise": {"shot_noise": 0.0},
    "full road contrast": {"road_contrast": 1.0},
    "no shadows": {"shadows": False},
    "no label errors": {"label_boundary_px": 0, "mislabel_fraction": 0.0},
}
CAMERA_VARIANTS = (
    "no vignetting", "no motion blur", "no exposure changes", "no sensor noise", "full road contrast", "no shadows"
)  # fmt: skip
#: every knob that neither the camera nor the drive and its terrain has: the lidar's, the calibration's and the world's
NON_CAMERA_KNOBS = {
    **{knob: value for variant, knobs in VARIANTS.items() if variant not in CAMERA_VARIANTS for knob, value in knobs.items()},
    "pedestrian_spacing_m": 0.0,
    "cyclist_spacing_m": 0.0,
    "bicycle_spacing_m": 0.0,
}
VARIANTS |= {
    "no camera knobs": {knob: value for variant in CAMERA_VARIANTS for knob, value in VARIANTS[variant].items()},
    "camera knobs only": NON_CAMERA_KNOBS,  # with the drive and the terrain of the hard preset
}


def sequence_name(preset: str, variant: str) -> str:
    return preset if variant == "all knobs on" else f"{preset}_{variant.replace(' ', '_')}"


def measure(sequence: KittiSequence, method: str, seed: int) -> dict[str, float] | None:
    """One run of ``method`` (``limo_py`` or :data:`LIMO_TRUE_CALIBRATION` with pipeline ``seed``, or ``KISS-ICP``):
    its errors and path ratio, or ``None`` where limo_py lost tracking."""
    truth = sequence.poses
    if method == "KISS-ICP":
        poses, seconds = kiss_icp_poses(sequence, deskew=False)
    else:
        overrides: dict[str, float] = {}
        if method == LIMO_TRUE_CALIBRATION:
            sequence, overrides = with_true_calibration(sequence)
        try:
            poses, stats = run_sequence(sequence, LimoConfig().replace(seed=seed, **overrides), progress=False)
        except TrackingLostError:
            return None
        seconds = stats.seconds_per_frame
    return {**odometry_errors(truth, poses, fitting_lengths(truth)), "seconds": seconds}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", default="/tmp/limo_knobs", help="where the sequences are kept")
    parser.add_argument("--frames", type=int, default=150, help="frames per sequence (10 Hz)")
    parser.add_argument("--scale", type=float, default=0.5, help="image scale (1: KITTI's 1241x376)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1], help="limo_py pipeline seeds")
    parser.add_argument("--presets", nargs="+", default=["00h", "05h"], choices=HARD_PRESETS)
    parser.add_argument(
        "--variants", type=lambda text: [v.strip() for v in text.split(",")], default=list(VARIANTS),
        help=f"comma-separated, of: {', '.join(VARIANTS)} (default all; 'all knobs on' is always run)",
    )  # fmt: skip
    add_calibration_argument(parser)
    add_page_arguments(parser, NAME)
    args = parser.parse_args(argv)
    unknown = [v for v in args.variants if v not in VARIANTS]
    if unknown:
        parser.error(f"unknown variants {unknown}: choose from {list(VARIANTS)}")
    if args.frames < 2:
        parser.error(f"{args.frames=} must be >= 2")
    variants = ["all knobs on", *[v for v in args.variants if v != "all knobs on"]]
    limo_methods = [
        method for option, method in (("nominal", "limo_py"), ("true", LIMO_TRUE_CALIBRATION)) if option in args.calibration
    ]
    data, rig, out = Path(args.data), SensorRig(scale=args.scale), Path(args.out)
    runs_done = RunJournal(out, NAME, key_fields=KEY_FIELDS)
    command = "python benchmarks/limo_knobs.py " + " ".join(argv if argv is not None else sys.argv[1:])
    load_before, started = load_average(), time.time()
    rendered: list[str] = []
    table = [
        "| kind | sequence | knobs | method | t_err (%) | t_err per seed | path ratio | r_err (deg/100 m) | APE RMSE (m) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for preset in args.presets:
        for variant in variants:
            name = sequence_name(preset, variant)
            knobs = VARIANTS[variant]
            sequence = ensure_sequence(
                data, preset, seed=WORLD_SEED, frames=args.frames, rig=rig, name=name, rendered=rendered, knobs=knobs
            )
            if variant == "all knobs on":
                route = sequence.poses
            elif not np.allclose(sequence.poses, route):  # the comparison holds only on the same drive
                raise RuntimeError(f"{name}: the knobs {knobs} changed the drive; the variants must share it")
            for method, seeds in [*((method, args.seeds) for method in limo_methods), ("KISS-ICP", [0])]:
                runs = []
                for seed in seeds:
                    key = f"{name}|{args.frames}|{args.scale}|{method}|{seed}"
                    runs.append(runs_done.result(key, partial(measure, sequence, method, seed)))
                if any(run is None for run in runs):
                    cells = "tracking lost | | | | "
                else:
                    mean = {k: float(np.mean([run[k] for run in runs])) for k in runs[0]}
                    per_seed = " / ".join(f"{run['t_err']:.3f}" for run in runs) if method != "KISS-ICP" else "deterministic"
                    cells = (
                        f"{mean['t_err']:.3f} | {per_seed} | {mean['path_ratio']:.4f} | {mean['r_err']:.3f} | "
                        f"{mean['ape']:.3f}"
                    )
                table.append(f"| {PRESETS[preset].kind} | {preset} | {variant} | {method} | {cells} |")
            print("\n".join(table[-len(limo_methods) - 1 :]), flush=True)
        minutes = (time.time() - started) / 60.0
        lines = [
            f"Machine: {machine_description()}; load average at start {load_before}, now {load_average()}.",
            f"Command: `{command}` ({minutes:.0f} min in this call, rendering {', '.join(rendered) or 'nothing'}; runs "
            f"journalled by earlier calls are not counted). Sequences: {args.frames} frames, world seed {WORLD_SEED}, "
            f"scale {args.scale} ({rig.image_size[0]}x{rig.image_size[1]}), lidar 64 x {rig.azimuth_samples}. limo_py: "
            f"default LimoConfig, mean over the pipeline seeds {', '.join(map(str, args.seeds))}; {LIMO_TRUE_CALIBRATION}: "
            "the same with the render's true camera-lidar mounting and lidar clock offset (its truth.json) instead of "
            "calib.txt's nominal ones. KISS-ICP without deskewing, deterministic. Path ratio: the estimated path's length "
            "over the true one's.",
            "",
            *table,
        ]
        write_pages(args, NAME, "What each difficulty knob costs limo_py and KISS-ICP", "\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
