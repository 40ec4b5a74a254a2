"""
Which part of a hard render's hidden camera-lidar mounting error moves limo_py's path, and by how much. On the hard
urban and street presets, limo_py runs with ``calib.txt``'s mounting (what a user has), with the true one (its
``truth.json``, and the lidar's true clock offset), and with each part of the true one alone: its rotation, its
translation, and its height (the camera's y axis) only. Each with the default tracker and with the affine refinement
and a 20 px border margin (see ``limo_shortfall.py``), beside KISS-ICP (without deskewing, the goal's reference) on the
same render.

    python benchmarks/limo_mounting.py --data /tmp/limo_mounting --write-docs      # the documented run
    python benchmarks/limo_mounting.py --data /tmp/limo_mounting --frames 40 --presets 04h --seeds 0

Writes ``<out>/limo_mounting.md`` (``runs/limo_mounting``), with ``--write-docs`` also ``docs/results/limo_mounting.md``,
after every sequence. Every finished run is journalled in ``<out>/limo_mounting.jsonl`` and not repeated when the same
command runs again; sequences are rendered once into ``--data`` and reused.
"""

from __future__ import annotations

import argparse
import sys
import time
from functools import partial
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import machine_description  # noqa: E402
from _odometry import (  # noqa: E402
    RunJournal,
    ensure_sequence,
    fitting_lengths,
    kiss_icp_poses,
    load_average,
    odometry_errors,
    true_mounting,
    with_mounting,
)
from _page import add_page_arguments, write_pages  # noqa: E402

from limo_py.config import LimoConfig  # noqa: E402
from limo_py.kitti import KittiSequence  # noqa: E402
from limo_py.pipeline import TrackingLostError, run_sequence  # noqa: E402
from limo_py.synth import PRESETS, SensorRig  # noqa: E402

NAME = "limo_mounting"
#: what a journalled run's key is made of (its result: the run's errors, or null where limo_py lost tracking)
KEY_FIELDS = "sequence|frames|scale|tracker|mounting|seed"
PRESETS_MEASURED = ("00h", "05h", "04h")  # the goal's sequences: the hard ones but the highway
MOUNTINGS = ("calib.txt", "true (and true clock)", "true rotation only", "true translation only", "true height only")
TRACKERS: dict[str, dict[str, object]] = {
    "KLT (default)": {},
    "KLT + affine 6 + border 20 px": {"tracking.klt_affine_iterations": 6, "tracking.border_margin_px": 20.0},
}


def mounting_variants(nominal: np.ndarray, true: np.ndarray, clock_s: float) -> dict[str, tuple[np.ndarray, float]]:
    """
    :param nominal: (4, 4) ``calib.txt``'s lidar-to-camera transform
    :param true: (4, 4) the render's true one
    :param clock_s: the lidar's true clock offset (s)
    :return: per name of :data:`MOUNTINGS`, the lidar-to-camera transform and clock offset limo_py is given: the
        parts not named true are ``calib.txt``'s (clock offset 0)
    """

    def mounting(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
        made = np.eye(4)
        made[:3, :3], made[:3, 3] = rotation[:3, :3], translation
        return made

    height = nominal[:3, 3].copy()
    height[1] = true[1, 3]  # camera y points down: the lidar's height over the camera
    return {
        "calib.txt": (nominal.copy(), 0.0),
        "true (and true clock)": (true.copy(), clock_s),
        "true rotation only": (mounting(true, nominal[:3, 3]), 0.0),
        "true translation only": (mounting(nominal, true[:3, 3]), 0.0),
        "true height only": (mounting(nominal, height), 0.0),
    }


def mounting_error(nominal: np.ndarray, true: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:return: the true mounting against ``calib.txt``'s in camera axes: the rotation ``true @ nominal^-1`` as a
    rotation vector (deg) about x (pitch), y (yaw), z (roll), and the translation difference (m) along x, y, z"""
    rotation = true[:3, :3] @ nominal[:3, :3].T
    return np.degrees(Rotation.from_matrix(rotation).as_rotvec()), true[:3, 3] - nominal[:3, 3]


def measure(sequence: KittiSequence, tracker: str, mounting: str, seed: int) -> dict[str, float] | None:
    """One run: KISS-ICP (``tracker`` ``"KISS-ICP"``) or limo_py with ``tracker``'s options, given ``mounting``, and
    pipeline ``seed``; :return: its errors and path ratio, or ``None`` where limo_py lost tracking."""
    truth = sequence.poses
    if tracker == "KISS-ICP":
        poses, seconds = kiss_icp_poses(sequence, deskew=False)
        return {**odometry_errors(truth, poses, fitting_lengths(truth)), "seconds": seconds}
    velo_to_cam, clock_s = mounting_variants(sequence.calibration.velo_to_cam, *true_mounting(sequence))[mounting]
    given = with_mounting(sequence, velo_to_cam)
    config = LimoConfig().replace(seed=seed, **TRACKERS[tracker], **{"depth.lidar_time_offset_s": clock_s})
    try:
        poses, stats = run_sequence(given, config, progress=False)
    except TrackingLostError:
        return None
    return {**odometry_errors(truth, poses, fitting_lengths(truth)), "seconds": stats.seconds_per_frame}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", default="/tmp/limo_mounting", help="where the sequences are kept")
    parser.add_argument("--frames", type=int, default=150, help="frames per sequence (10 Hz)")
    parser.add_argument("--scale", type=float, default=0.5, help="image scale (1: KITTI's 1241x376)")
    parser.add_argument("--world-seed", type=int, default=1, help="the synthetic world's seed (draws the mounting error)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1], help="limo_py pipeline seeds")
    parser.add_argument("--presets", nargs="+", default=list(PRESETS_MEASURED), choices=PRESETS_MEASURED)
    add_page_arguments(parser, NAME)
    args = parser.parse_args(argv)
    if args.frames < 20:
        parser.error(f"--frames {args.frames}: the devkit's shortest segment needs at least 20 frames")
    data, rig, out = Path(args.data), SensorRig(scale=args.scale), Path(args.out)
    runs_done = RunJournal(out, NAME, key_fields=KEY_FIELDS)
    command = "python benchmarks/limo_mounting.py " + " ".join(argv if argv is not None else sys.argv[1:])
    load_before, started = load_average(), time.time()
    rendered: list[str] = []
    table = [
        "| kind | sequence | tracker | mounting given | t_err (%) | t_err per seed | path ratio | r_err (deg/100 m) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    errors: list[str] = []
    for preset in args.presets:
        name = f"{preset}_s{args.world_seed}"
        sequence = ensure_sequence(
            data, preset, seed=args.world_seed, frames=args.frames, rig=rig, name=name, rendered=rendered
        )
        if not errors:
            true, clock_s = true_mounting(sequence)
            rotation, translation = mounting_error(sequence.calibration.velo_to_cam, true)
            errors = [
                f"rotation {', '.join(f'{a} {v:+.3f}' for a, v in zip(('pitch', 'yaw', 'roll'), rotation))} deg",
                f"translation {', '.join(f'{a} {100 * v:+.2f}' for a, v in zip('xyz', translation))} cm",
                f"lidar clock {1000 * clock_s:+.1f} ms",
            ]
        runs_of = [("KISS-ICP", "calib.txt", [0])]
        runs_of += [(tracker, mounting, args.seeds) for tracker in TRACKERS for mounting in MOUNTINGS]
        for tracker, mounting, seeds in runs_of:
            runs = []
            for seed in seeds:
                key = f"{name}|{args.frames}|{args.scale}|{tracker}|{mounting}|{seed}"
                runs.append(runs_done.result(key, partial(measure, sequence, tracker, mounting, seed)))
            if any(run is None for run in runs):
                cells = "tracking lost | | |"
            else:
                mean = {k: float(np.mean([run[k] for run in runs])) for k in runs[0]}
                per_seed = " / ".join(f"{run['t_err']:.3f}" for run in runs) if tracker != "KISS-ICP" else "deterministic"
                cells = f"{mean['t_err']:.3f} | {per_seed} | {mean['path_ratio']:.4f} | {mean['r_err']:.3f}"
            method = "KISS-ICP (no deskew)" if tracker == "KISS-ICP" else f"limo_py, {tracker}"
            table.append(f"| {PRESETS[preset].kind} | {preset} | {method} | {mounting} | {cells} |")
            print(table[-1], flush=True)
        minutes = (time.time() - started) / 60.0
        lines = [
            f"Machine: {machine_description()}; load average at start {load_before}, now {load_average()}.",
            f"Command: `{command}` ({minutes:.0f} min in this call, rendering {', '.join(rendered) or 'nothing'}; runs "
            f"journalled by earlier calls are not counted). Sequences: {args.frames} frames, world seed {args.world_seed}, "
            f"scale {args.scale} ({rig.image_size[0]}x{rig.image_size[1]}), lidar 64 x {rig.azimuth_samples}.",
            "",
            f"The hidden mounting error of world seed {args.world_seed} (true against calib.txt's, camera axes): "
            f"{'; '.join(errors)}. limo_py: mean over the pipeline seeds {', '.join(map(str, args.seeds))}; the mounting "
            "parts not named true are calib.txt's, and only the 'true (and true clock)' rows have the lidar's true clock "
            "offset. KISS-ICP is lidar only: the mounting moves only its poses into camera 0. Path ratio: the estimated "
            "path's length over the true one's.",
            "",
            *table,
        ]
        write_pages(args, NAME, "Which part of the hidden mounting error moves limo_py's path", "\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
