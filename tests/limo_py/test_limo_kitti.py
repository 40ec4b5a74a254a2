"""KITTI layout reader/writer: round trips and one clear error naming the file for each kind of bad input."""

from pathlib import Path

import cv2
import numpy as np
import pytest

from limo_py.config import LimoConfig
from limo_py.kitti import (
    Calibration,
    KittiFormatError,
    KittiSequence,
    read_calibration,
    read_poses,
    write_calibration,
    write_poses,
)


def _calibration() -> Calibration:
    k = np.array([[718.856, 0, 607.1928], [0, 718.856, 185.2157], [0, 0, 1]])
    p0 = np.hstack([k, np.zeros((3, 1))])
    p1 = p0.copy()
    p1[0, 3] = -718.856 * 0.54
    velo_to_cam = np.eye(4)
    velo_to_cam[:3, :3] = [[0, -1, 0], [0, 0, -1], [1, 0, 0]]
    velo_to_cam[:3, 3] = [0.0, -0.08, -0.27]
    return Calibration(projections={"P0": p0, "P1": p1}, velo_to_cam=velo_to_cam)


def _write_sequence(root: Path, frames: int = 3) -> Path:
    """A tiny valid sequence: DATASET/sequences/00 and DATASET/poses/00.txt."""
    rng = np.random.default_rng(0)
    seq = root / "sequences" / "00"
    for folder in ("image_0", "velodyne", "labels_0"):
        (seq / folder).mkdir(parents=True)
    for i in range(frames):
        cv2.imwrite(str(seq / "image_0" / f"{i:06d}.png"), rng.integers(0, 255, (40, 60), dtype=np.uint8))
        cv2.imwrite(str(seq / "labels_0" / f"{i:06d}.png"), np.full((40, 60), 7, dtype=np.uint8))
        rng.normal(size=(100, 4)).astype(np.float32).tofile(seq / "velodyne" / f"{i:06d}.bin")
    (seq / "times.txt").write_text("".join(f"{0.1 * i:e}\n" for i in range(frames)))
    write_calibration(seq / "calib.txt", _calibration())
    poses = np.tile(np.eye(4), (frames, 1, 1))
    poses[:, 2, 3] = np.arange(frames)
    write_poses(root / "poses" / "00.txt", poses)
    return seq


def test_round_trip_of_a_valid_sequence(tmp_path):
    seq_dir = _write_sequence(tmp_path)
    seq = KittiSequence(seq_dir)
    assert len(seq) == 3 and seq.image_size == (60, 40) and seq.has_labels
    assert seq.read_image(1).shape == (40, 60)
    assert seq.read_lidar(2).shape == (100, 4)
    assert seq.read_labels(0)[0, 0] == 7
    np.testing.assert_allclose(seq.poses[:, 2, 3], [0, 1, 2])
    np.testing.assert_allclose(seq.calibration.camera_matrix[0, 0], 718.856)
    assert seq.calibration.baseline_m == pytest.approx(0.54)
    calibration = read_calibration(seq_dir / "calib.txt")
    np.testing.assert_allclose(calibration.velo_to_cam, _calibration().velo_to_cam)


def test_poses_file_is_twelve_floats_per_line(tmp_path):
    rng = np.random.default_rng(1)
    poses = np.tile(np.eye(4), (5, 1, 1))
    poses[:, :3, 3] = rng.normal(size=(5, 3))
    write_poses(tmp_path / "p.txt", poses)
    lines = (tmp_path / "p.txt").read_text().splitlines()
    assert len(lines) == 5 and all(len(line.split()) == 12 for line in lines)
    np.testing.assert_allclose(read_poses(tmp_path / "p.txt"), poses, atol=1e-12)
    (tmp_path / "short.txt").write_text("1 0 0 0 0 1 0 0 0 0 1\n")
    with pytest.raises(KittiFormatError, match=r"short\.txt:1: expected 12 numbers per pose \(a 3x4 matrix\), got 11$"):
        read_poses(tmp_path / "short.txt")
    (tmp_path / "nan.txt").write_text("1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 nan 0 1 0 0 0 0 1 0\n")
    with pytest.raises(KittiFormatError, match=r"nan\.txt:2: the pose holds NaN or infinite values; every number must be"):
        read_poses(tmp_path / "nan.txt")


def test_a_bad_optional_poses_file_is_left_out_with_its_reason(tmp_path):
    seq_dir = _write_sequence(tmp_path)
    (tmp_path / "poses" / "00.txt").write_text("1 0 0 0 0 1 0 0 0 0 1 0\n")
    with pytest.raises(KittiFormatError, match=r"00\.txt: 1 poses but 3 frames"):
        KittiSequence(seq_dir)
    sequence = KittiSequence(seq_dir, poses_optional=True)
    assert sequence.poses is None and len(sequence) == 3
    assert sequence.poses_warning is not None and "1 poses but 3 frames" in sequence.poses_warning
    assert KittiSequence(_write_sequence(tmp_path / "good"), poses_optional=True).poses_warning is None


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        (lambda s: (s / "image_0" / "000001.png").unlink(), r"image_0/000001\.png: frame missing"),
        (lambda s: (s / "velodyne" / "000002.bin").unlink(), r"velodyne: 2 frames but times.txt lists 3"),
        (lambda s: (s / "times.txt").write_text("0\n0.1\n"), r"image_0: 3 frames but times.txt lists 2"),
        (lambda s: (s / "labels_0" / "000000.png").unlink(), r"labels_0/000000\.png: frame missing"),
        (lambda s: (s / "calib.txt").unlink(), r"calib\.txt: calibration file not found"),
        (lambda s: (s / "calib.txt").write_text("P0: 1 2 3\nTr: 1 0 0 0 0 1 0 0 0 0 1 0\n"), r"calib\.txt:1: P0 needs 12"),
        (lambda s: (s / "calib.txt").write_text("P0: nan" + " 1" * 11 + "\n"), r"calib\.txt:1: P0 holds NaN or infinite"),
        (lambda s: (s / "calib.txt").write_text("P0: " + " ".join(["1"] * 12) + "\n"), r"calib\.txt: no 'Tr:' line"),
        (lambda s: (s / "calib.txt").write_text("P0: a b\n"), r"calib\.txt:1: P0 holds a value that is not a number"),
        (lambda s: (s / "image_0" / "000000.png").write_bytes(b"not a png"), r"image_0/000000\.png: cannot decode"),
        (
            lambda s: (s.parent.parent / "poses" / "00.txt").write_text("1 0 0 0 0 1 0 0 0 0 1 0\n"),
            r"00\.txt: 1 poses but 3 frames",
        ),
        (lambda s: (s / "times.txt").write_text("0\n0.2\n0.1\n"), r"times\.txt: timestamps must increase"),
    ],
)
def test_bad_input_raises_one_error_naming_the_file(tmp_path, damage, message):
    seq_dir = _write_sequence(tmp_path)
    damage(seq_dir)
    with pytest.raises(KittiFormatError, match=message):
        KittiSequence(seq_dir)


def test_corrupt_scan_and_image_are_reported_when_read(tmp_path):
    seq_dir = _write_sequence(tmp_path)
    (seq_dir / "velodyne" / "000001.bin").write_bytes(b"\x00" * 10)
    cv2.imwrite(str(seq_dir / "image_0" / "000002.png"), np.zeros((20, 30), np.uint8))
    seq = KittiSequence(seq_dir)
    with pytest.raises(KittiFormatError, match=r"velodyne/000001\.bin: 10 bytes"):
        seq.read_lidar(1)
    with pytest.raises(KittiFormatError, match=r"image_0/000002\.png: image size 30x20"):
        seq.read_image(2)
    nan_scan = np.full((4, 4), np.nan, np.float32)
    nan_scan.tofile(seq_dir / "velodyne" / "000000.bin")
    with pytest.raises(KittiFormatError, match=r"000000\.bin: the scan holds NaN"):
        seq.read_lidar(0)


def test_missing_sequence_folder_is_named(tmp_path):
    with pytest.raises(KittiFormatError, match="nothing: sequence folder not found"):
        KittiSequence(tmp_path / "nothing")


def test_config_validation_names_the_value():
    with pytest.raises(ValueError, match=r"outlier_rejection_quantile=1\.5 must be in \[0, 1\]"):
        LimoConfig().replace(outlier_rejection_quantile=1.5)
    with pytest.raises(ValueError, match=r"max_landmarks_far=-1 must be an integer >= 0"):
        LimoConfig().replace(max_landmarks_far=-1)
    with pytest.raises(ValueError, match="unknown LimoConfig parameter"):
        LimoConfig().replace(delta=0.9)
    config = LimoConfig().replace(vegetation_weight=0.5, max_landmarks_near=999)
    assert config.ga_parameters() == {
        "outlier_rejection_quantile": 0.95,
        "max_landmarks_near": 999,
        "max_landmarks_middle": 400,
        "max_landmarks_far": 400,
        "vegetation_weight": 0.5,
    }
    with pytest.raises(TypeError):
        LimoConfig(0.9)  # keyword-only


def test_sequence_paths_accept_the_dataset_shorthand(tmp_path):
    from limo_py.kitti import resolve_sequence_dir

    seq_dir = _write_sequence(tmp_path)
    assert resolve_sequence_dir(seq_dir) == seq_dir
    assert resolve_sequence_dir(tmp_path / "00") == seq_dir
    with pytest.raises(KittiFormatError, match="no KITTI sequence here"):
        resolve_sequence_dir(tmp_path / "07")
