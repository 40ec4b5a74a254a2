"""Deskewing a rotating lidar's scan, and KLT through an exposure change."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from scipy.linalg import expm

from limo_py.config import DepthConfig, LimoConfig, TrackingConfig
from limo_py.depth import SWEEP_PERIOD_S, deskew_scan
from limo_py.features import FeatureTracker
from limo_py.se3 import skew

#: KITTI-like lidar-to-camera transform: camera z forward = lidar x, camera x right = -lidar y.
VELO_TO_CAM = np.array([[0.0, -1.0, 0.0, 0.02], [0.0, 0.0, -1.0, -0.08], [1.0, 0.0, 0.0, -0.27], [0.0, 0.0, 0.0, 1.0]])
FRAME_INTERVAL_S = 0.1


def _twist(omega: list[float], v: list[float]) -> np.ndarray:
    """:return: the 4x4 matrix of the se(3) twist (omega, v)"""
    twist = np.zeros((4, 4))
    twist[:3, :3] = skew(np.asarray(omega, dtype=np.float64))
    twist[:3, 3] = v
    return twist


def _swept_scan(camera_twist: np.ndarray, n: int = 400, time_offset_s: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """
    A static world scanned by a lidar that moves at constant velocity: the camera's pose at time t (from the frame
    time) is expm(t / FRAME_INTERVAL_S * camera_twist), and the column at azimuth a is measured at
    time_offset_s - a / (2 pi) * SWEEP_PERIOD_S.

    :return: the scan as measured (each point in the lidar frame of its own time) and the same world points in the
        lidar frame at the frame time (the instantaneous scan)
    """
    rng = np.random.default_rng(3)
    azimuth = rng.uniform(-np.pi, np.pi, n)
    distance = rng.uniform(3.0, 60.0, n)
    measured = np.c_[distance * np.cos(azimuth), distance * np.sin(azimuth), rng.uniform(-1.7, 3.0, n)]
    cam_to_velo = np.linalg.inv(VELO_TO_CAM)
    instantaneous = np.empty_like(measured)
    for i, (point, a) in enumerate(zip(measured, azimuth)):
        time_s = time_offset_s - a / (2.0 * np.pi) * SWEEP_PERIOD_S
        # Lidar pose at its time relative to the frame time, in the lidar frame: Tr^-1 exp(s xi) Tr.
        relative = cam_to_velo @ expm(time_s / FRAME_INTERVAL_S * camera_twist) @ VELO_TO_CAM
        instantaneous[i] = relative[:3, :3] @ point + relative[:3, 3]
    return measured, instantaneous


def test_deskew_gives_the_instantaneous_scan() -> None:
    # A hard turn, so that any error shows: per frame 0.35 rad of yaw (about the camera's y) and 1.2 m forward.
    camera_twist = _twist([0.02, -0.35, 0.01], [0.1, 0.05, 1.2])
    measured, instantaneous = _swept_scan(camera_twist)
    # The motion as the pipeline has it: previous camera frame -> current one, i.e. the inverse of the pose increment.
    motion = expm(-camera_twist)
    deskewed = deskew_scan(measured, motion, VELO_TO_CAM, frame_interval_s=FRAME_INTERVAL_S)
    np.testing.assert_allclose(deskewed, instantaneous, rtol=0, atol=1e-9)
    assert np.abs(measured - instantaneous).max() > 1.0  # the sweep skews the scan by metres
    # Interpolating the other way round (or with the time's sign flipped) is metres off.
    wrong = deskew_scan(measured, np.linalg.inv(motion), VELO_TO_CAM, frame_interval_s=FRAME_INTERVAL_S)
    assert np.abs(wrong - instantaneous).max() > 1.0


def test_deskew_scales_with_the_frame_interval() -> None:
    # The same motion over two frame intervals is half the velocity: the skew halves.
    camera_twist = _twist([0.0, -0.1, 0.0], [0.0, 0.0, 1.5])
    measured, instantaneous = _swept_scan(0.5 * camera_twist)
    deskewed = deskew_scan(measured, expm(-camera_twist), VELO_TO_CAM, frame_interval_s=2 * FRAME_INTERVAL_S)
    np.testing.assert_allclose(deskewed, instantaneous, rtol=0, atol=1e-9)


def test_deskew_with_a_clock_offset() -> None:
    camera_twist = _twist([0.0, 0.0, 0.0], [0.0, 0.0, 1.4])  # straight ahead at 14 m/s
    measured, instantaneous = _swept_scan(camera_twist, time_offset_s=0.005)
    motion = expm(-camera_twist)
    deskewed = deskew_scan(measured, motion, VELO_TO_CAM, frame_interval_s=FRAME_INTERVAL_S, time_offset_s=0.005)
    np.testing.assert_allclose(deskewed, instantaneous, rtol=0, atol=1e-9)
    # Ignoring the 5 ms leaves every point 7 cm (14 m/s x 5 ms) off.
    ignored = deskew_scan(measured, motion, VELO_TO_CAM, frame_interval_s=FRAME_INTERVAL_S)
    np.testing.assert_allclose(np.linalg.norm(ignored - instantaneous, axis=1), 0.07, rtol=1e-9)


def test_deskew_without_motion_or_straight_ahead_leaves_points_alone() -> None:
    rng = np.random.default_rng(0)
    scan = rng.normal(0.0, 20.0, (200, 4)).astype(np.float32)
    unchanged = deskew_scan(scan, np.eye(4), VELO_TO_CAM, frame_interval_s=FRAME_INTERVAL_S)
    assert unchanged.dtype == np.float32
    np.testing.assert_array_equal(unchanged, scan)  # reflectance kept, points exactly where they were
    # A point straight ahead (azimuth 0) was measured at the frame time: any motion leaves it.
    ahead = np.array([[25.0, 0.0, -1.0, 0.3]])
    moved = deskew_scan(ahead, expm(-_twist([0.01, -0.2, 0.0], [0.0, 0.0, 2.0])), VELO_TO_CAM, frame_interval_s=0.1)
    np.testing.assert_allclose(moved, ahead, rtol=0, atol=1e-12)


def test_deskew_refuses_a_non_positive_interval() -> None:
    with pytest.raises(ValueError, match="frame_interval_s=0.0 must be > 0"):
        deskew_scan(np.zeros((1, 4)), np.eye(4), VELO_TO_CAM, frame_interval_s=0.0)


def test_the_options_are_validated_and_on_by_default() -> None:
    config = LimoConfig()
    assert config.depth.deskew is True
    assert config.tracking.normalise_images == "gain"
    with pytest.raises(ValueError, match=r"depth.deskew='yes' must be True or False"):
        DepthConfig(deskew="yes")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"tracking.normalise_images='gamma' must be one of 'none', 'gain', 'clahe'"):
        TrackingConfig(normalise_images="gamma")
    assert config.depth.lidar_time_offset_s == 0.0
    with pytest.raises(ValueError, match=r"depth.lidar_time_offset_s=0.2 must be in \[-0.1, 0.1\]"):
        DepthConfig(lidar_time_offset_s=0.2)
    assert LimoConfig().replace(deskew=False, normalise_images="clahe").get("depth.deskew") is False


def _textured(shift: tuple[float, float], gain: float, size: tuple[int, int] = (96, 64)) -> np.ndarray:
    """A smooth random texture (grey 30-110) moved by ``shift`` pixels, times ``gain``, 8 bit."""
    width, height = size
    texture = cv2.GaussianBlur(np.random.default_rng(0).uniform(0, 1, (2 * height, 2 * width)), (0, 0), 2.0)
    texture = ((texture - texture.min()) / np.ptp(texture)).astype(np.float32)
    # Shift at twice the size, then average down: sub-pixel motion without the interpolator's smoothing.
    warp = np.float32([[1, 0, 2 * shift[0]], [0, 1, 2 * shift[1]]])
    moved = cv2.warpAffine(texture, warp, (2 * width, 2 * height), flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)
    small = cv2.resize(moved, (width, height), interpolation=cv2.INTER_AREA)
    return np.clip(np.round((30.0 + 80.0 * small) * gain), 0, 255).astype(np.uint8)


def _accurate_tracks(normalise: str, gain: float) -> tuple[int, int]:
    """:return: features detected in the first image and those tracked into the second within 0.2 px of the truth"""
    shift = np.array([1.6, -1.0])
    tracker = FeatureTracker(LimoConfig().replace(normalise_images=normalise))
    first = tracker.track(_textured((0.0, 0.0), 1.0))
    second = tracker.track(_textured((float(shift[0]), float(shift[1])), gain))
    tracked = second.tracked
    error = np.linalg.norm(second.points[tracked] - second.previous_points[tracked] - shift, axis=1)
    return len(first.ids), int((error < 0.2).sum())


@pytest.mark.parametrize("normalise", ["gain", "clahe"])
def test_normalisation_keeps_klt_through_an_exposure_change(normalise: str) -> None:
    detected, same_exposure = _accurate_tracks("none", 1.0)
    assert same_exposure >= 0.8 * detected  # the pair is trackable as it is
    _, raw = _accurate_tracks("none", 2.0)
    detected, normalised = _accurate_tracks(normalise, 2.0)
    assert normalised >= 0.8 * detected
    assert raw <= 0.1 * normalised  # twice the exposure: KLT on the raw images loses (nearly) every track
