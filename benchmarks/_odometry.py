"""What the limo benchmarks share: rendered sequences, the load line, the devkit's segment lengths that fit a path, the
errors, KISS-ICP."""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import numpy as np

from limo_py.kitti import KittiFormatError, KittiSequence
from limo_py.metrics import KITTI_LENGTHS, ape_rmse, kitti_errors
from limo_py.synth import SensorRig, write_sequence


def ensure_sequence(
    data: Path,
    preset: str,
    *,
    seed: int,
    frames: int,
    rig: SensorRig,
    name: str | None = None,
    rendered: list[str] | None = None,
    knobs: dict[str, object] | None = None,
) -> KittiSequence:
    """
    The sequence ``data/sequences/<name>`` (``name`` defaults to ``preset``): rendered from ``preset`` and world
    ``seed``, with the difficulty ``knobs`` changed from the preset's, unless a complete render of the same length and
    image size, with its poses, is there (a render killed part-way is rendered again; give another ``name`` to other knobs).

    :param rendered: where to note ``"<name> at <s> s/frame"`` for each sequence this call rendered
    """
    name = name or preset
    seq_dir = data / "sequences" / name
    if seq_dir.is_dir():
        try:
            sequence = KittiSequence(seq_dir)
            # a render writes its true poses; a folder without them is not one of ours
            if len(sequence) == frames and sequence.image_size == rig.image_size and sequence.poses is not None:
                return sequence
        except KittiFormatError:
            pass
        shutil.rmtree(seq_dir)
    started = time.perf_counter()
    write_sequence(data, preset=preset, frames=frames, seed=seed, sequence=name, rig=rig, knobs=knobs)
    note = f"{name} at {(time.perf_counter() - started) / frames:.2f} s/frame"
    print(f"rendered {note}", flush=True)
    if rendered is not None:
        rendered.append(note)
    return KittiSequence(seq_dir)


def load_average() -> str:
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return "n/a"


def path_length(poses: np.ndarray) -> float:
    return float(np.sum(np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1)))


def fitting_lengths(ground_truth: np.ndarray) -> list[float]:
    """The devkit's segment lengths (100..800 m) that fit the path (50 m or 25 m for a quick look's short paths)."""
    path = path_length(ground_truth)
    return [length for length in KITTI_LENGTHS if length < path] or [length for length in (50.0, 25.0) if length < path][:1]


def odometry_errors(ground_truth: np.ndarray, poses: np.ndarray, lengths: list[float]) -> dict[str, float]:
    """KITTI t_err (%) and r_err (deg/100 m) over ``lengths``, and the APE RMSE (m)."""
    t_err, r_err = kitti_errors([(ground_truth, poses)], lengths=lengths)
    return {"t_err": t_err, "r_err": r_err, "ape": ape_rmse(ground_truth, poses)}


def azimuth_times(points: np.ndarray) -> np.ndarray:
    """Per-point times in [0, 1] over the sweep from the azimuth, as KISS-ICP's KITTI-raw loader computes them."""
    return 0.5 * (-np.arctan2(points[:, 1], points[:, 0]) / np.pi + 1.0)


def kiss_icp_poses(sequence: KittiSequence, *, deskew: bool) -> tuple[np.ndarray, float]:
    """KISS-ICP (lidar only) over the scans; :return: its poses in camera 0 (through calib.txt's Tr) and s/frame."""
    from kiss_icp.config import load_config
    from kiss_icp.kiss_icp import KissICP

    config = load_config(None)
    config.data.deskew = deskew
    config.data.max_range = 100.0
    config.mapping.voxel_size = config.data.max_range / 100.0
    odometry = KissICP(config)
    poses, seconds = [], 0.0
    for index in range(len(sequence)):
        points = sequence.read_lidar(index)[:, :3].astype(np.float64)
        started = time.perf_counter()
        odometry.register_frame(points, azimuth_times(points) if deskew else np.zeros(0))
        seconds += time.perf_counter() - started
        poses.append(odometry.last_pose.copy())
    velo_to_cam = sequence.calibration.velo_to_cam
    return np.array([velo_to_cam @ pose @ np.linalg.inv(velo_to_cam) for pose in poses]), seconds / len(sequence)
