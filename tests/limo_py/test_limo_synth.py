"""Synthetic KITTI-layout sequences: layout, determinism, sensor geometry, labels, dynamics and texture."""

import cv2
import numpy as np
import pytest

from limo_py import labels
from limo_py.kitti import KittiSequence
from limo_py.synth import PRESETS, SensorRig, write_sequence
from limo_py.synth.render import KITTI_CX, KITTI_FX, RaycastFrame
from limo_py.synth.world import World

RIG = SensorRig(scale=0.25, azimuth_samples=512, supersampling=1)


@pytest.fixture(scope="module")
def small_sequence(tmp_path_factory):
    root = tmp_path_factory.mktemp("synth")
    write_sequence(root, preset="04", frames=6, seed=3, rig=RIG, stereo=True, progress=False)
    return root


def test_sequence_is_in_the_kitti_layout(small_sequence):
    seq_dir = small_sequence / "sequences" / "04"
    for name in ("image_0", "image_1", "velodyne", "labels_0", "calib.txt", "times.txt"):
        assert (seq_dir / name).exists(), name
    sequence = KittiSequence(seq_dir)
    assert len(sequence) == 6 and sequence.image_size == RIG.image_size and sequence.has_labels
    np.testing.assert_allclose(sequence.times, np.arange(6) * 0.1)
    poses = sequence.poses
    np.testing.assert_allclose(poses[0], np.eye(4), atol=1e-12)
    # Driving forward along camera z at about the preset speed.
    step = np.diff(poses[:, :3, 3], axis=0)
    assert np.all(step[:, 2] > 0.9) and np.all(np.abs(step[:, 0]) < 0.1)
    calibration = sequence.calibration
    assert calibration.camera_matrix[0, 0] == pytest.approx(KITTI_FX * 0.25)
    assert calibration.baseline_m == pytest.approx(0.54)
    # Lidar 0.27 m behind and 0.08 m above camera 0, axes as KITTI's Tr.
    np.testing.assert_allclose(calibration.velo_to_cam[:3, 3], [0.0, -0.08, -0.27], atol=1e-12)
    np.testing.assert_allclose(calibration.velo_to_cam[:3, :3], [[0, -1, 0], [0, 0, -1], [1, 0, 0]], atol=1e-12)


def test_full_resolution_rig_has_kitti_intrinsics():
    rig = SensorRig()
    assert rig.image_size == (1241, 376)
    np.testing.assert_allclose(rig.camera_matrix[:2, :], [[KITTI_FX, 0, KITTI_CX], [0, KITTI_FX, 185.2157]])


def test_lidar_has_64_beams_from_plus_2_to_minus_24_8_degrees(small_sequence):
    scan = KittiSequence(small_sequence / "sequences" / "04").read_lidar(0)
    elevation = np.degrees(np.arctan2(scan[:, 2], np.linalg.norm(scan[:, :2], axis=1)))
    beams = np.unique(np.round(elevation, 1))
    assert 55 <= len(beams) <= 64  # a few upward beams see only sky
    assert elevation.min() == pytest.approx(-24.8, abs=0.1)
    # The ground is 1.73 m below the lidar.
    ground = scan[elevation < -15]
    assert np.median(ground[:, 2]) == pytest.approx(-1.73, abs=0.05)
    assert np.all((scan[:, 3] >= 0) & (scan[:, 3] <= 1))


def test_same_seed_same_files_and_other_seed_other_world(tmp_path, small_sequence):
    write_sequence(tmp_path / "a", preset="04", frames=6, seed=3, rig=RIG, progress=False)
    write_sequence(tmp_path / "b", preset="04", frames=2, seed=4, rig=RIG, progress=False)
    ref = small_sequence / "sequences" / "04"
    same = tmp_path / "a" / "sequences" / "04"
    other = tmp_path / "b" / "sequences" / "04"
    for name in ("image_0/000001.png", "velodyne/000001.bin", "labels_0/000001.png"):
        assert (same / name).read_bytes() == (ref / name).read_bytes()
    assert (other / "image_0/000001.png").read_bytes() != (ref / "image_0/000001.png").read_bytes()


def test_labels_cover_the_scene_classes(small_sequence):
    sequence = KittiSequence(small_sequence / "sequences" / "04")
    present = set(np.unique(sequence.read_labels(0)).tolist())
    assert {labels.ROAD, labels.BUILDING, labels.VEGETATION, labels.CAR, labels.SKY} <= present


def test_moving_cars_move_and_parked_cars_do_not():
    world = World(PRESETS["00"], seed=0, extent_m=100.0)
    before, after = world.mesh_at(0.0), world.mesh_at(0.5)
    static = len(world.static.vertices)
    np.testing.assert_array_equal(before.vertices[:static], after.vertices[:static])
    n_moving = sum(len(car.body.vertices) for car in world.moving_cars)
    moved = np.linalg.norm(after.vertices[-n_moving:] - before.vertices[-n_moving:], axis=1)
    assert len(world.moving_cars) == PRESETS["00"].moving_cars and moved.min() > 1.0


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_presets_render_trackable_corners(preset):
    rig = SensorRig(scale=0.5, azimuth_samples=256)
    world = World(PRESETS[preset], seed=0, extent_m=50.0)
    frame = RaycastFrame(world.mesh_at(0.0))
    image, _ = frame.render_camera(world.body_pose(0.0) @ rig.camera_in_body, rig, np.random.default_rng(0))
    corners = cv2.goodFeaturesToTrack(image, maxCorners=2000, qualityLevel=0.01, minDistance=5)
    assert len(corners) > 300
    assert image.std() > 25


def test_presets_differ_like_kitti_00_01_04():
    assert PRESETS["00"].closed and not PRESETS["04"].closed  # the urban loop comes back
    assert PRESETS["01"].speed_mps > 1.5 * PRESETS["04"].speed_mps  # the highway is fast
    assert not PRESETS["01"].buildings and PRESETS["04"].buildings  # and has little structure
    assert all(curvature == 0.0 for _, curvature in PRESETS["04"].segments)  # 04 is straight


def test_bad_preset_and_rig_are_rejected(tmp_path):
    with pytest.raises(ValueError, match="preset='99' is not a preset"):
        write_sequence(tmp_path, preset="99", frames=3)
    with pytest.raises(ValueError, match="scale=3.0 must be in"):
        SensorRig(scale=3.0)
