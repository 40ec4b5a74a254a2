"""What the limo benchmarks share: rendered sequences, their true calibration, the load line, the devkit's segment lengths
that fit a path, the errors, KISS-ICP."""

from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ga_tune.journal import Journal, RecordKeys
from limo_py.kitti import KittiFormatError, KittiSequence
from limo_py.metrics import KITTI_LENGTHS, ape_rmse, kitti_errors
from limo_py.synth import SensorRig, write_sequence
from limo_py.synth.writer import TRUTH_FILE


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


class RunJournal:
    """
    A benchmark's finished runs, one line per run in ``<out>/<name>.jsonl`` (the project's journal: a line torn by a
    kill is skipped and cut before the next append), so that the same command run again repeats none of them.

    :param key_fields: what a run's key is made of, e.g. ``"sequence|frames|seed"``: a line whose key has another
        number of fields is refused as corrupt
    """

    def __init__(self, out: Path, name: str, *, key_fields: str) -> None:
        bars = key_fields.count("|")
        record_keys: RecordKeys = {
            "key": (lambda v: isinstance(v, str) and v.count("|") == bars, f"a '{key_fields}' string"),
            "result": (lambda v: v is None or isinstance(v, dict), "a mapping or null (tracking lost)"),
        }
        out.mkdir(parents=True, exist_ok=True)
        self._journal = Journal(
            out / f"{name}.jsonl", record_keys=record_keys, repair=f"an editor (the journal is {name}.jsonl)"
        )
        self._done = {record["key"]: record["result"] for record in self._journal.records()}
        self._journal.drop_torn_tail()

    def result(self, key: str, run: Callable[[], dict[str, Any] | None]) -> dict[str, Any] | None:
        """:return: the journalled result of ``key``, or ``run()``'s, journalled first"""
        if key not in self._done:
            self._done[key] = run()
            self._journal.append({"key": key, "result": self._done[key]})
        return self._done[key]


#: the label of limo_py given the true calibration (:func:`with_true_calibration`)
LIMO_TRUE_CALIBRATION = "limo_py (true calibration)"


def add_calibration_argument(parser: argparse.ArgumentParser) -> None:
    """``--calibration``: which limo_py runs a benchmark makes, with ``calib.txt``'s mounting and/or the true one."""
    parser.add_argument(
        "--calibration", nargs="+", choices=("nominal", "true"), default=["nominal"],
        help=f"what limo_py is given: calib.txt's mounting (nominal, what a user has) and/or, as '{LIMO_TRUE_CALIBRATION}', "
        "the true mounting and lidar clock offset of each hard render's truth.json (true)",
    )  # fmt: skip


def true_mounting(sequence: KittiSequence) -> tuple[np.ndarray, float]:
    """
    :return: a hard render's true lidar-to-camera transform and lidar clock offset (s), from its ``truth.json``
    :raises FileNotFoundError: for a sequence without ``truth.json`` (a clean render: its ``calib.txt`` is the truth)
    """
    path = sequence.sequence_dir / TRUTH_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no true calibration (only renders with difficulty knobs on have one)")
    truth = json.loads(path.read_text())
    return np.array(truth["velo_to_cam"]), float(truth["lidar_time_offset_s"])


def with_mounting(sequence: KittiSequence, velo_to_cam: np.ndarray) -> KittiSequence:
    """:return: the sequence with ``velo_to_cam`` in place of ``calib.txt``'s mounting (the sequence is left alone)"""
    mounted = copy.copy(sequence)
    mounted.calibration = dataclasses.replace(sequence.calibration, velo_to_cam=velo_to_cam)
    return mounted


def with_true_calibration(sequence: KittiSequence) -> tuple[KittiSequence, dict[str, float]]:
    """
    A diagnosis, not what a user has: the sequence with the camera-lidar mounting of its ``truth.json`` in place of
    ``calib.txt``'s, and the ``LimoConfig`` override that gives limo_py the lidar's true clock offset.

    :raises FileNotFoundError: for a sequence without ``truth.json`` (a clean render: its ``calib.txt`` is the truth)
    """
    velo_to_cam, clock_s = true_mounting(sequence)
    return with_mounting(sequence, velo_to_cam), {"depth.lidar_time_offset_s": clock_s}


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
    """KITTI t_err (%) and r_err (deg/100 m) over ``lengths``, the APE RMSE (m), and the path ratio (the estimated path's
    length over the true one's, which shows a scale bias that t_err does not sign)."""
    t_err, r_err = kitti_errors([(ground_truth, poses)], lengths=lengths)
    ratio = path_length(poses) / path_length(ground_truth)
    return {"t_err": t_err, "r_err": r_err, "ape": ape_rmse(ground_truth, poses), "path_ratio": ratio}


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
