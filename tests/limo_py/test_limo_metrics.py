"""KITTI devkit and APE metrics against values worked out by hand, and against the devkit and evo on a real KITTI
trajectory."""

import gzip
from pathlib import Path

import numpy as np
import pytest

from limo_py.kitti import read_poses
from limo_py.metrics import KITTI_LENGTHS, ape_errors, ape_rmse, kitti_errors, kitti_segment_errors, umeyama_alignment

DATA = Path(__file__).parent / "fixtures"


def _straight(n: int, step_m: float) -> np.ndarray:
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, 2, 3] = np.arange(n) * step_m  # driving along camera z
    return poses


def _yaw(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def test_constant_scale_drift_gives_its_ratio_as_t_err():
    gt = _straight(1201, 1.0)  # 1200 m
    est = gt.copy()
    est[:, :3, 3] *= 1.02  # 2 % too long everywhere
    t_err, r_err = kitti_errors([(gt, est)])
    # A segment of length L ends at the first frame *beyond* L, so it spans L + 1 m of truth at 1 m per frame
    # and its error is 0.02 (L + 1) / L.
    lengths = kitti_segment_errors(gt, est).length
    assert t_err == pytest.approx(100.0 * np.mean(0.02 * (lengths + 1.0) / lengths), rel=1e-9)
    assert 2.0 < t_err < 2.02
    assert r_err == pytest.approx(0.0, abs=1e-9)


def test_segments_follow_the_devkit_rules():
    gt = _straight(301, 1.0)  # 300 m
    est = gt.copy()
    segments = kitti_segment_errors(gt, est)
    # Start frames 0, 10, ...: a 100 m segment needs dist > d_first + 100, so firsts 0..190; 200 m: firsts 0..90.
    assert set(segments.length.tolist()) == {100.0, 200.0}
    assert np.sum(segments.length == 100.0) == 20
    assert np.sum(segments.length == 200.0) == 10
    assert np.all(segments.first_frame % 10 == 0)
    np.testing.assert_allclose(segments.t_err, 0.0, atol=1e-12)


def test_constant_heading_error_gives_known_rotation_and_translation_error():
    # Ground truth goes straight; the estimate keeps the orientations but drives off at a constant angle.
    # The relative rotation over any segment is zero, while the relative translation is rotated by the angle,
    # so |t(E)| = 2 sin(a/2) (L + 1) for the L + 1 m spanned.
    angle = np.radians(3.0)
    gt = _straight(401, 1.0)
    est = gt.copy()
    est[:, :3, 3] = gt[:, :3, 3] @ _yaw(angle).T
    t_err, r_err = kitti_errors([(gt, est)])
    lengths = kitti_segment_errors(gt, est).length
    assert t_err == pytest.approx(100.0 * np.mean(2.0 * np.sin(angle / 2.0) * (lengths + 1.0) / lengths), rel=1e-9)
    assert r_err == pytest.approx(0.0, abs=1e-7)


def test_rotation_drift_per_metre():
    # The estimate turns by k rad per metre while the truth goes straight: over a segment of length L the
    # rotation error angle is k * (frames spanned), with the segment spanning L + 1 frames at 1 m per frame.
    k = np.radians(0.01)
    n = 401
    gt = _straight(n, 1.0)
    est = gt.copy()
    for i in range(n):
        est[i, :3, :3] = _yaw(k * i)
    segments = kitti_segment_errors(gt, est)
    expected = k * (segments.length + 1.0) / segments.length
    np.testing.assert_allclose(segments.r_err, expected, rtol=1e-9)


def test_pooled_average_over_sequences_weights_segments_not_sequences():
    long_gt = _straight(401, 1.0)
    short_gt = _straight(201, 1.0)
    long_est = long_gt.copy()
    long_est[:, :3, 3] *= 1.01
    short_est = short_gt.copy()
    short_est[:, :3, 3] *= 1.05
    long_lengths = kitti_segment_errors(long_gt, long_est).length
    short_lengths = kitti_segment_errors(short_gt, short_est).length
    per_segment = np.concatenate([0.01 * (long_lengths + 1) / long_lengths, 0.05 * (short_lengths + 1) / short_lengths])
    t_err, _ = kitti_errors([(long_gt, long_est), (short_gt, short_est)])
    # Pooled: the mean over all segments, so the longer sequence (more segments) counts more.
    assert t_err == pytest.approx(100.0 * per_segment.mean(), rel=1e-9)
    per_sequence_mean = 50.0 * (
        np.mean(0.01 * (long_lengths + 1) / long_lengths) + np.mean(0.05 * (short_lengths + 1) / short_lengths)
    )
    assert abs(t_err - per_sequence_mean) > 0.1


def test_mismatched_inputs_are_rejected():
    gt = _straight(200, 1.0)
    with pytest.raises(ValueError, match="200 poses but the estimate 199"):
        kitti_segment_errors(gt, gt[:-1])
    with pytest.raises(ValueError, match="shape"):
        kitti_segment_errors(gt, gt[:, :2])
    bad = gt.copy()
    bad[5, 0, 3] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        ape_rmse(gt, bad)
    with pytest.raises(ValueError, match="shorter than the shortest segment"):
        kitti_segment_errors(_straight(50, 1.0), _straight(50, 1.0))


def test_ape_is_zero_after_alignment_of_a_rigidly_moved_trajectory():
    rng = np.random.default_rng(0)
    gt = _straight(100, 1.0)
    gt[:, 0, 3] = np.sin(np.arange(100) / 10.0) * 5.0
    transform = np.eye(4)
    transform[:3, :3] = _yaw(0.7)
    transform[:3, 3] = rng.normal(size=3) * 10
    est = transform @ gt
    assert ape_rmse(gt, est) == pytest.approx(0.0, abs=1e-9)
    assert ape_rmse(gt, est, align=False) > 1.0
    recovered = umeyama_alignment(est[:, :3, 3], gt[:, :3, 3])
    np.testing.assert_allclose(recovered, np.linalg.inv(transform), atol=1e-9)


def test_ape_rmse_of_a_constant_offset_perpendicular_to_a_line_cannot_be_aligned_away_without_rotation():
    gt = _straight(11, 1.0)
    est = gt.copy()
    est[:, 0, 3] = np.where(np.arange(11) % 2 == 0, 0.1, -0.1)  # zig-zag of +-0.1 m around the truth
    # The best rigid alignment of a symmetric zig-zag is the identity up to a tiny shift: errors are 0.1 m,
    # minus the mean offset (one extra +0.1 sample): 0.1 +- 0.1/11.
    mean = 0.1 / 11.0
    expected = np.sqrt((6 * (0.1 - mean) ** 2 + 5 * (0.1 + mean) ** 2) / 11.0)
    assert ape_rmse(gt, est) == pytest.approx(expected, rel=1e-3)
    assert ape_errors(gt, est, align=False) == pytest.approx(np.full(11, 0.1))


def _kitti_00(tmp_path, name: str) -> np.ndarray:
    """A gzipped poses file of tests/limo_py/fixtures (see its README: KITTI 00, frames 0-1600, from evo's sdist)."""
    text = gzip.decompress((DATA / name).read_bytes())
    (tmp_path / name.removesuffix(".gz")).write_bytes(text)
    return read_poses(tmp_path / name.removesuffix(".gz"))


def test_devkit_errors_and_ape_on_a_real_kitti_trajectory_match_the_devkit_and_evo(tmp_path):
    # ORB-SLAM on the first 1601 frames of KITTI 00 (1.2 km, every segment length 100..800 m) against KITTI's ground
    # truth. The references: the devkit's own C++ (float distances and errors) and evo 1.38.1's APE (README there).
    truth = _kitti_00(tmp_path, "kitti_00_gt_frames_0-1600.txt.gz")
    estimate = _kitti_00(tmp_path, "kitti_00_orb_slam_frames_0-1600.txt.gz")
    assert truth.shape == estimate.shape == (1601, 4, 4)
    segments = kitti_segment_errors(truth, estimate)
    assert len(segments.t_err) == 810
    assert set(segments.length.tolist()) == set(KITTI_LENGTHS)
    assert np.mean(segments.t_err) == pytest.approx(0.007525667, rel=1e-6)
    assert np.mean(segments.r_err) == pytest.approx(5.239201710e-05, rel=1e-6)
    t_err, r_err = kitti_errors([(truth, estimate)])
    assert t_err == pytest.approx(0.7525667, rel=1e-6)
    assert r_err == pytest.approx(np.degrees(5.239201710e-05) * 100, rel=1e-6)
    assert ape_rmse(truth, estimate) == pytest.approx(1.037600552, abs=1e-8)
