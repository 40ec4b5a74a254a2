"""
How far limo_py's feature tracks are off along their true flow, on a world whose lidar is exact, with the camera's
difficulty knobs off and on. A hard preset's road (world seed 1) is rendered twice with every lidar, calibration
and world knob off (so a lidar point's depth is the truth) and the clean presets' smooth drive: once with the camera
knobs off too, once with the six camera groups of the hard preset on (vignetting, motion blur, exposure changes,
sensor noise, low road contrast, shadows). limo_py's ``FeatureTracker`` runs alone over each (started at zero flow,
since no motion estimate steers it), by default and with the affine refinement; each track's error is measured along
its true flow, which comes from the exact depth at its start (the 4 nearest lidar points within 2 px, on one surface)
and the true poses.

    python benchmarks/limo_tracks.py --data /tmp/limo_tracks --write-docs    # the documented run
    python benchmarks/limo_tracks.py --data /tmp/limo_tracks --frames 20      # a quick look

Writes ``<out>/limo_tracks.md`` (``runs/limo_tracks``), with ``--write-docs`` also ``docs/results/limo_tracks.md``.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import machine_description  # noqa: E402
from _odometry import ensure_sequence, load_average  # noqa: E402
from _page import add_page_arguments, write_pages  # noqa: E402

from limo_py.config import LimoConfig  # noqa: E402
from limo_py.depth import project_lidar  # noqa: E402
from limo_py.features import FeatureTracker  # noqa: E402
from limo_py.kitti import KittiSequence  # noqa: E402
from limo_py.synth import PRESETS, SensorRig  # noqa: E402
from limo_py.synth.difficulty import CLEAN  # noqa: E402

NAME = "limo_tracks"
WORLD_SEED = 1
CAMERA_KNOB_NAMES = (
    "auto_exposure", "exposure_variation", "vignetting", "exposure_time_s", "shot_noise", "road_contrast", "shadows"
)  # fmt: skip
CLEAN_KNOBS = {field.name: getattr(CLEAN, field.name) for field in dataclasses.fields(CLEAN)}


def worlds(preset: str) -> dict[str, dict[str, object]]:
    """The two renders' knobs: every knob off, and every knob off but the camera's (at the preset's values)."""
    camera = {name: getattr(PRESETS[preset].difficulty, name) for name in CAMERA_KNOB_NAMES}
    return {"camera knobs off": CLEAN_KNOBS, "camera knobs on": CLEAN_KNOBS | camera}


TRACKERS: dict[str, dict[str, object]] = {
    "KLT (default)": {},
    "KLT + affine refinement (6 iterations)": {"tracking.klt_affine_iterations": 6},
}
#: tracks whose true flow is shorter than this are left out (their relative error is mostly noise)
MIN_FLOW_PX = 3.0


def along_flow_errors(start: np.ndarray, tracked: np.ndarray, true_end: np.ndarray) -> np.ndarray:
    """
    :param start: (N, 2) track positions in the earlier frame
    :param tracked: (N, 2) where the tracker put them in the later frame
    :param true_end: (N, 2) where they truly are in the later frame
    :return: (N,) each track's error along its true flow, as a fraction of the flow (-0.01: one per cent short)
    """
    flow = true_end - start
    return np.einsum("ij,ij->i", tracked - true_end, flow) / np.einsum("ij,ij->i", flow, flow)


def track_errors(sequence: KittiSequence, frames: int, overrides: dict[str, object]) -> tuple[np.ndarray, np.ndarray]:
    """:return: every measured track's along-flow error and whether it starts below the horizon (the ground)"""
    truth, calibration = sequence.poses, sequence.calibration
    assert truth is not None
    k = calibration.camera_matrix
    tracker = FeatureTracker(LimoConfig().replace(**overrides))
    errors, below = [], []
    previous: tuple[cKDTree, np.ndarray] | None = None
    for index in range(frames):
        features = tracker.track(sequence.read_image(index), sequence.read_labels(index))
        if previous is not None and features.tracked.any():
            tree, depths = previous
            start, tracked = features.previous_points[features.tracked], features.points[features.tracked]
            distance, nearest = tree.query(start, k=4)
            near = depths[nearest]
            one_surface = (distance.max(axis=1) < 2.0) & (np.ptp(near, axis=1) < 0.02 * near.mean(axis=1))
            points = (np.c_[start, np.ones(len(start))] @ np.linalg.inv(k).T) * near.mean(axis=1)[:, None]
            motion = np.linalg.inv(truth[index]) @ truth[index - 1]
            moved = points @ motion[:3, :3].T + motion[:3, 3]
            true_end = (moved @ k.T)[:, :2] / moved[:, 2:3]
            use = one_surface & (np.linalg.norm(true_end - start, axis=1) > MIN_FLOW_PX)
            errors.append(along_flow_errors(start[use], tracked[use], true_end[use]))
            below.append(start[use, 1] > k[1, 2])
        points = project_lidar(sequence.read_lidar(index), calibration.velo_to_cam, k, sequence.image_size, min_depth_m=1.0)
        pixels = (points @ k.T)[:, :2] / points[:, 2:3]
        previous = (cKDTree(pixels), points[:, 2])
    return np.concatenate(errors), np.concatenate(below)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", default="/tmp/limo_tracks", help="where the sequences are kept")
    parser.add_argument("--frames", type=int, default=100, help="frames per sequence (10 Hz)")
    parser.add_argument("--scale", type=float, default=0.5, help="image scale (1: KITTI's 1241x376)")
    parser.add_argument("--preset", default="00h", choices=("00h", "05h", "04h"), help="the road (a hard preset's)")
    add_page_arguments(parser, NAME)
    args = parser.parse_args(argv)
    if args.frames < 2:
        parser.error(f"--frames {args.frames}: a track needs at least 2 frames")
    data, rig = Path(args.data), SensorRig(scale=args.scale)
    command = "python benchmarks/limo_tracks.py " + " ".join(argv if argv is not None else sys.argv[1:])
    load_before, started = load_average(), time.time()
    rendered: list[str] = []
    table = [
        "| world | tracker | tracks | median error, all (%) | below the horizon (%) | above it (%) |",
        "|---|---|---|---|---|---|",
    ]
    for world, knobs in worlds(args.preset).items():
        name = f"{args.preset}_tracks_{'camera' if world.endswith('on') else 'clean'}"
        sequence = ensure_sequence(
            data, args.preset, seed=WORLD_SEED, frames=args.frames, rig=rig, name=name, rendered=rendered, knobs=knobs
        )
        for tracker, overrides in TRACKERS.items():
            errors, below = track_errors(sequence, args.frames, overrides)
            cells = [
                f"{100 * np.median(part):+.2f}" if len(part) else "none" for part in (errors, errors[below], errors[~below])
            ]
            table.append(f"| {world} | {tracker} | {len(errors)} | {' | '.join(cells)} |")
            print(table[-1], flush=True)
    minutes = (time.time() - started) / 60.0
    lines = [
        f"Machine: {machine_description()}; load average at start {load_before}, at the end {load_average()}.",
        f"Command: `{command}` ({minutes:.0f} min, rendering {', '.join(rendered) or 'nothing'} included). Sequences: "
        f"preset {args.preset}'s road, world seed {WORLD_SEED}, {args.frames} frames, scale {args.scale} "
        f"({rig.image_size[0]}x{rig.image_size[1]}), every lidar, calibration and world knob off, the clean presets' "
        "smooth drive. "
        f"A track's error is along its true flow, as a percentage of it (negative: short); tracks with a true flow "
        f"under {MIN_FLOW_PX:.0f} px are left out. Only differences between rows count: the depth lookup (4 nearest "
        "lidar points) has an error of its own.",
        "",
        *table,
    ]
    write_pages(args, NAME, "How far limo_py's tracks are off along their true flow", "\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
