"""The hard presets and difficulty knobs of limo-synth: each knob does what it says, the old presets are unchanged."""

import hashlib
import json

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from limo_py import labels
from limo_py.cli import synth_main
from limo_py.kitti import KittiSequence, read_calibration, read_poses
from limo_py.synth import PRESETS, SensorRig, effects, mesh, textures, write_sequence
from limo_py.synth.difficulty import CLEAN, Difficulty
from limo_py.synth.render import RaycastFrame, column_times, sweep_lidar, trace
from limo_py.synth.world import RoadPath, World
from limo_py.synth.writer import lidar_mounting

RIG = SensorRig(scale=0.25, azimuth_samples=512, supersampling=1)
TINY = SensorRig(scale=0.1, azimuth_samples=128, supersampling=1)
HARD = ("00h", "01h", "04h", "05h")
#: Hashes of everything `write_sequence(root, preset=P, frames=3, seed=3, rig=RIG, stereo=True)` writes, recorded before
#: the difficulty knobs existed (commit 4736de2, with the pinned constraints.txt): the old presets stay byte-identical.
OLD_HASHES = {
    "00": "e73d9b7f1b10f84395da05fcc472dff6831f2b75925e77aa0d33ba27eaec747b",
    "01": "29172b6d4e87d655e2e3eed21e2e6f7c69372b0adae613d2e91d545eae974507",
    "04": "7af624c13ebe63ad6c4341a309fdef284de2990db1c5b1cfd0f9275e8395d35c",
}


def _digest(root):
    files = {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(root.rglob("*")) if p.is_file()
    }
    return hashlib.sha256("".join(f"{k}:{v}\n" for k, v in sorted(files.items())).encode()).hexdigest()


@pytest.fixture(scope="module")
def hard_dataset(tmp_path_factory):
    # Named "04" so that KISS-ICP's KITTI loader, which wants a number, reads it too.
    root = tmp_path_factory.mktemp("hard")
    write_sequence(root, preset="04h", frames=3, seed=2, sequence="04", rig=RIG, progress=False)
    return root


# -- presets --------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("preset", sorted(OLD_HASHES))
def test_old_presets_write_the_same_bytes_as_before_the_knobs(tmp_path, preset):
    write_sequence(tmp_path, preset=preset, frames=3, seed=3, rig=RIG, stereo=True, progress=False)
    assert not (tmp_path / "sequences" / preset / "truth.json").exists()
    assert _digest(tmp_path) == OLD_HASHES[preset]


@pytest.mark.parametrize("preset", HARD)
def test_hard_presets_turn_every_knob_on_and_are_long_enough(preset):
    difficulty = PRESETS[preset].difficulty
    sub_parameters = {"hill_wavelength_m", "stop_duration_s"}  # shape a knob, are no knob of their own
    off = set(Difficulty.knob_names()) - set(difficulty.changed()) - sub_parameters
    assert off == ({"stop_spacing_m"} if preset == "01h" else set())  # no traffic lights on a highway
    world = World(PRESETS[preset], seed=0, extent_m=10.0)
    assert world.path.length >= 800.0  # the devkit's longest segment
    assert float(world.distance_driven(3600.0)) > 800.0
    assert all(PRESETS[name].difficulty == CLEAN for name in OLD_HASHES)
    assert {PRESETS[p].kind for p in HARD} == {"urban", "street", "highway"}


def test_hard_sequence_is_a_kitti_sequence_that_kiss_icp_reads(hard_dataset):
    seq_dir = hard_dataset / "sequences" / "04"
    sequence = KittiSequence(seq_dir)
    assert len(sequence) == 3 and sequence.has_labels and sequence.image_size == RIG.image_size
    for index in range(3):
        assert (seq_dir / "velodyne" / f"{index:06d}.bin").stat().st_size % 16 == 0  # x, y, z, reflectance only
        assert sequence.read_lidar(index).shape[1] == 4
    kitti = pytest.importorskip("kiss_icp.datasets.kitti")
    dataset = kitti.KITTIOdometryDataset(str(hard_dataset), "04")
    assert len(dataset) == 3 and len(dataset[0][0]) == len(sequence.read_lidar(0))
    tr = sequence.calibration.velo_to_cam
    np.testing.assert_allclose(dataset.gt_poses, [np.linalg.inv(tr) @ p @ tr for p in sequence.poses], atol=1e-5)


def test_hard_sequences_are_deterministic(tmp_path, hard_dataset):
    write_sequence(tmp_path, preset="04h", frames=3, seed=2, sequence="04", rig=RIG, progress=False)
    assert _digest(tmp_path) == _digest(hard_dataset)


# -- motion ---------------------------------------------------------------------------------------------------------
def test_speed_profile_stops_starts_and_stays_in_range():
    world = World(PRESETS["00h"], seed=0, extent_m=10.0)
    profile = world.profile
    speed_kmh = profile.knot_v * 3.6
    assert speed_kmh.max() <= 50.0 + 1e-9 and speed_kmh.max() > 45.0
    dt, dv = np.diff(profile.knot_t), np.diff(profile.knot_v)
    moving = dt > 0
    assert np.all(dv[moving] / dt[moving] <= 1.5 + 1e-6) and np.all(dv[moving] / dt[moving] >= -2.5 - 1e-6)
    assert len(profile.stops) >= 3
    for s_stop, duration in profile.stops:
        assert 3.0 <= duration <= 12.0
        arrive = profile.knot_t[np.flatnonzero(profile.knot_s == s_stop)[0]]
        times = arrive + np.linspace(0.0, duration, 20)
        # It stands still where it stopped for the whole stop, and moves off after it.
        np.testing.assert_allclose(world.distance_driven(times), s_stop)
        assert world.distance_driven(arrive + duration + 2.0) > s_stop + 1.0
    # Slow in the 90-degree turns (14 m radius): at most sqrt(2 m/s^2 * 14 m), about 19 km/h.
    curvature = np.abs(world.path.curvature_at(profile.knot_s))
    assert np.all(profile.knot_v[curvature > 0] <= np.sqrt(2.0 / curvature[curvature > 0]) + 1e-9)


def test_urban_roads_turn_by_90_degrees():
    for preset in ("00h", "05h"):
        path = RoadPath(PRESETS[preset].segments, closed=PRESETS[preset].closed)
        turns = [(length, curvature) for length, curvature in PRESETS[preset].segments if curvature]
        assert len(turns) >= 5 and {np.sign(c) for _, c in turns} == {-1.0, 1.0}
        np.testing.assert_allclose([abs(length * c) for length, c in turns], np.pi / 2)
        assert path.heading[-1] == pytest.approx(np.round(path.heading[-1] / (np.pi / 2)) * np.pi / 2, abs=1e-9)
        if path.closed:
            assert np.linalg.norm(path.xy[-1] - path.xy[0]) < 0.02  # the loop closes


# -- terrain --------------------------------------------------------------------------------------------------------
def _height_below(frame, x, y):
    t, _, _ = frame.hits(np.array([x, y, 100.0]), np.array([[0.0, 0.0, -1.0]]))
    return 100.0 - t[0]


def _only(world_mesh, keep):
    """The triangles of ``world_mesh`` whose labels are in ``keep``."""
    chosen = np.isin(world_mesh.label, keep)
    return mesh.Mesh(
        vertices=world_mesh.vertices,
        triangles=world_mesh.triangles[chosen],
        **{name: getattr(world_mesh, name)[chosen] for name in ("label", "kind", "seed", "origin", "axes", "param")},
    )


def test_terrain_has_slopes_a_crowned_road_and_curbs():
    preset = PRESETS["04h"]
    world = World(preset, seed=0, extent_m=400.0)
    d = preset.difficulty
    s = np.linspace(0.0, 300.0, 3001)
    elevation = world.terrain.elevation(s)
    assert np.max(np.abs(np.gradient(elevation, s))) == pytest.approx(d.hill_grade, rel=0.01)
    assert np.ptp(elevation) > 2 * d.hill_grade * d.hill_wavelength_m / (2 * np.pi) * 0.9  # a crest and a trough
    frame = RaycastFrame(_only(world.static, [labels.ROAD, labels.SIDEWALK]))  # nothing standing on them
    half, walk = preset.road_half_width_m, preset.sidewalk_width_m
    # On the straight road x is the arc length and y the lateral offset.
    for x in (37.0, 151.0):
        centre, edge = _height_below(frame, x, 0.0), _height_below(frame, x, -half + 0.01)
        sidewalk = _height_below(frame, x, -half - walk / 2)
        assert centre - edge == pytest.approx(d.crown_m, abs=0.005)
        assert sidewalk - world.terrain.elevation(x) == pytest.approx(d.curb_m, abs=0.002)
        assert edge == pytest.approx(float(world.terrain.elevation(x)), abs=0.005)
    # The car rides the slope: nose up uphill, at the road's height.
    times = np.linspace(0.0, 30.0, 7)
    poses = world.body_poses(times)
    along = world.distance_driven(times)
    np.testing.assert_allclose(poses[:, 2, 0], np.sin(np.arctan(world.terrain.slope(along))), atol=0.006)
    np.testing.assert_allclose(poses[:, 2, 3], world.terrain.height(along, preset.ego_lateral_m))


# -- lidar ----------------------------------------------------------------------------------------------------------
def _room(kind=mesh.STRIPES, size=(40.0, 30.0, 12.0)):
    # A closed box around the origin: every lidar ray hits it.
    return RaycastFrame(
        mesh.box(center=np.array([0.0, 0.0, 2.0]), size=size, yaw=0.0, label=labels.BUILDING, kind=kind, seed=1)
    )


def _moving_poses(times, speed):
    poses = np.tile(np.eye(4), (len(times), 1, 1))
    poses[:, 0, 3] = speed * times
    return poses


def test_sweep_skews_the_scan_of_a_moving_car_by_its_speed_times_the_sweep():
    rig = SensorRig(azimuth_samples=256, range_noise_m=0.0)
    room, speed = [_room(size=(40.0, 30.0, 100.0))], 10.0  # every beam behind meets the wall at x = -20
    times = column_times(0.0, rig, sweep=True)
    swept = sweep_lidar(room, lambda t: None, _moving_poses(times, speed), times, rig, np.random.default_rng(0))
    start = np.full(rig.azimuth_samples, times[0])
    still = sweep_lidar(room, lambda t: None, _moving_poses(start, speed), start, rig, np.random.default_rng(0))
    sweep = 0.1 * (1 - 1 / rig.azimuth_samples)  # from the first column's time to the last's
    assert np.ptp(times) == pytest.approx(sweep)
    azimuth = np.arctan2(swept[:, 1], swept[:, 0])
    behind = np.abs(azimuth) > np.radians(170)  # the wall at x = -20, seen at the start and at the end of the sweep
    np.testing.assert_allclose(still[np.abs(np.arctan2(still[:, 1], still[:, 0])) > np.radians(170), 0], -20 + speed * 0.05)
    # Each point's time is implicit in its azimuth (as in KITTI): t = -azimuth / (2 pi) * 0.1 s (the seam left out).
    step = 2 * np.pi / rig.azimuth_samples
    inner = behind & (np.abs(azimuth) < np.pi - step / 2)
    np.testing.assert_allclose(swept[inner, 0], -20.0 - speed * (-azimuth[inner] / (2 * np.pi) * 0.1), atol=1e-3)
    # The last column is displaced by speed x the sweep from the instantaneous scan at the sweep's start.
    last = behind & (np.abs(azimuth - (-np.pi + step)) < step / 2)
    assert last.sum() > 10
    np.testing.assert_allclose(swept[last, 0], -20 + speed * 0.05 - speed * sweep, atol=1e-3)


def test_dropout_glass_and_range_noise():
    rig = SensorRig(azimuth_samples=512, range_noise_m=0.0)
    times = column_times(0.0, rig, sweep=False)
    poses = _moving_poses(times, 0.0)
    n_rays = rig.beams * rig.azimuth_samples
    kept = sweep_lidar([_room()], lambda t: None, poses, times, rig, np.random.default_rng(1), dropout=0.2)
    assert len(kept) / n_rays == pytest.approx(0.8, abs=0.01)
    # Glass returns nothing in glass_dropout of the hits; the cabin's pillars are not glass.
    glass_room = [_room(kind=mesh.CAR_GLASS)]
    _, _, _, glass = trace(glass_room, np.zeros(3), rig.lidar_directions())
    kept = sweep_lidar(glass_room, lambda t: None, poses, times, rig, np.random.default_rng(2), glass_dropout=0.75)
    assert 0.2 < glass.mean() < 0.95
    assert len(kept) == pytest.approx((~glass).sum() + 0.25 * glass.sum(), abs=4 * np.sqrt(glass.sum() * 0.1875))
    # Range noise: the rig's 2 cm plus 0.2 % of the range.
    noisy_rig = SensorRig(azimuth_samples=512, range_noise_m=0.02)
    long_room = [_room(size=(160.0, 20.0, 40.0))]
    clean = sweep_lidar(long_room, lambda t: None, poses, times, rig, np.random.default_rng(3))
    noisy = sweep_lidar(long_room, lambda t: None, poses, times, noisy_rig, np.random.default_rng(3), range_noise_per_m=0.002)
    r_clean, r_noisy = np.linalg.norm(clean[:, :3], axis=1), np.linalg.norm(noisy[:, :3], axis=1)
    for low, high in ((9.0, 12.0), (60.0, 80.0)):
        band = (r_clean > low) & (r_clean < high)
        expected = 0.02 + 0.002 * np.mean(r_clean[band])
        assert np.std(r_noisy[band] - r_clean[band]) == pytest.approx(expected, rel=0.1)


# -- calibration ----------------------------------------------------------------------------------------------------
def test_extrinsic_error_is_in_the_truth_file_not_in_calib_txt(hard_dataset):
    seq_dir = hard_dataset / "sequences" / "04"
    truth = json.loads((seq_dir / "truth.json").read_text())
    nominal = read_calibration(seq_dir / "calib.txt").velo_to_cam
    np.testing.assert_allclose(nominal, RIG.velo_to_cam, atol=1e-9)
    np.testing.assert_allclose(truth["velo_to_cam_in_calib_txt"], nominal, atol=1e-9)
    error = np.linalg.inv(nominal) @ np.array(truth["velo_to_cam"])
    d = PRESETS["04h"].difficulty
    assert np.degrees(Rotation.from_matrix(error[:3, :3]).magnitude()) == pytest.approx(d.extrinsic_rotation_deg)
    assert np.linalg.norm(error[:3, 3]) == pytest.approx(d.extrinsic_translation_m)
    assert truth["lidar_time_offset_s"] == d.lidar_time_offset_s and truth["difficulty"]["lidar_sweep"] is True


def test_scan_is_taken_with_the_true_extrinsic(tmp_path):
    # Flat and still: the ground's normal in the scan is the true lidar's up, not calib.txt's.
    knobs = {"extrinsic_rotation_deg": 2.0}
    write_sequence(tmp_path, preset="04", frames=2, seed=5, rig=RIG, progress=False, knobs=knobs)
    scan = KittiSequence(tmp_path / "sequences" / "04").read_lidar(0)
    body = World(PRESETS["04"], seed=5, extent_m=10.0).body_pose(0.0)  # the suspension's roll at t = 0 too
    true_rotation = body[:3, :3] @ lidar_mounting(RIG, CLEAN.replace(**knobs), 5)[:3, :3]
    true_up, nominal_up = true_rotation.T @ [0.0, 0.0, 1.0], body[:3, :3].T @ [0.0, 0.0, 1.0]
    assert np.degrees(np.arccos(true_up @ nominal_up)) > 1.0  # the seed's axis tilts the lidar
    near = scan[np.linalg.norm(scan[:, :2], axis=1) < 5.5]  # the road and the sidewalk, level; the grass is 3 cm lower
    ground = near[near[:, :3] @ true_up < -1.5]
    centred = ground[:, :3] - ground[:, :3].mean(axis=0)
    normal = np.linalg.svd(centred)[2][-1]
    assert np.degrees(np.arccos(abs(normal @ true_up))) < 0.1


def test_lidar_time_offset_shifts_the_scan_in_time(tmp_path):
    rig = SensorRig(scale=0.1, azimuth_samples=256, supersampling=1, range_noise_m=0.0)
    # The same camera-only knob on in both, so that both take the same (knobbed) renderer.
    write_sequence(
        tmp_path / "a", preset="04", frames=2, rig=rig, progress=False, knobs={"lidar_time_offset_s": 0.1, "vignetting": 0.1}
    )
    write_sequence(tmp_path / "b", preset="04", frames=2, rig=rig, progress=False, knobs={"vignetting": 0.1})
    a, b = (KittiSequence(tmp_path / name / "sequences" / "04") for name in ("a", "b"))
    # Frame 0's scan with a 0.1 s offset is frame 1's without; frame 0 without differs.
    distance, _ = cKDTree(b.read_lidar(1)[:, :3]).query(a.read_lidar(0)[:, :3])
    assert np.quantile(distance, 0.99) < 1e-3
    distance, _ = cKDTree(b.read_lidar(0)[:, :3]).query(a.read_lidar(0)[:, :3])
    assert np.median(distance) > 0.01


# -- camera ---------------------------------------------------------------------------------------------------------
def test_vignetting_darkens_the_corners_by_its_strength():
    k = RIG.camera_matrix
    width, height = RIG.image_size
    factor = effects.vignetting((height, width), k, 0.3)
    assert factor.min() == pytest.approx(0.7) and factor.max() == pytest.approx(1.0, abs=1e-3)
    assert factor[round(k[1, 2]), round(k[0, 2])] == pytest.approx(1.0, abs=1e-3)


def test_auto_exposure_follows_the_scene_with_a_lag_and_drifts():
    exposure = effects.Exposure(auto=True, variation=0.0, rng=np.random.default_rng(0))
    assert exposure(0.0, 0.3) == pytest.approx(effects.EXPOSURE_TARGET / 0.3)
    # The scene darkens: the gain moves 35 % of the way to its target (clipped to 2) per frame.
    assert exposure(0.1, 0.15) == pytest.approx(1.5 + effects.EXPOSURE_LAG * (2.0 - 1.5))
    drifting = effects.Exposure(auto=False, variation=0.2, rng=np.random.default_rng(1))
    gains = np.array([drifting(t, 0.5) for t in np.arange(0.0, 120.0, 0.1)])
    assert np.all(np.abs(np.log(gains)) <= 0.2) and np.ptp(np.log(gains)) > 0.2
    assert np.max(np.abs(np.diff(np.log(gains)))) < 0.03  # smooth from frame to frame


def test_motion_blur_smears_an_edge_by_the_flow_during_the_exposure():
    k = np.array([[100.0, 0.0, 50.0], [0.0, 100.0, 20.0], [0.0, 0.0, 1.0]])
    image = np.zeros((40, 100))
    image[:, 50:] = 1.0
    depth = np.full(image.shape, 10.0)
    motions = np.tile(np.eye(4), (5, 1, 1))
    np.testing.assert_allclose(effects.motion_blur(image, depth, k, motions), image)
    motions[:, 0, 3] = np.linspace(-0.5, 0.5, 5)  # 1 m sideways at 10 m: 10 px of flow
    blurred = effects.motion_blur(image, depth, k, motions)
    ramp = np.flatnonzero((blurred[20] > 0.05) & (blurred[20] < 0.95))
    assert 8 <= len(ramp) <= 11
    assert blurred[20].mean() == pytest.approx(image[20].mean(), abs=0.01)


def test_shot_noise_grows_with_brightness():
    rng = np.random.default_rng(0)
    for grey in (20.0, 200.0):
        noisy = effects.sensor_noise(np.full(200_000, grey), read_noise=1.5, shot_noise=0.08, rng=rng)
        assert noisy.std() == pytest.approx(np.sqrt(1.5**2 + 0.08 * grey), rel=0.02)


def test_road_contrast_scales_the_asphalt_texture():
    rng = np.random.default_rng(0)
    n = 20_000
    uvw = np.c_[rng.uniform(0, 100, n), rng.uniform(-1.5, -0.3, n), np.zeros(n)]  # between the lane lines
    args = (np.full(n, mesh.ASPHALT), uvw, np.full(n, 2), np.tile([0.0, 3.5, 5.5], (n, 1)))
    full, low = textures.albedo(*args), textures.albedo(*args, road_contrast=0.3)
    assert low.std() / full.std() == pytest.approx(0.3, rel=1e-6)
    assert low.mean() == pytest.approx(full.mean(), abs=0.01)


def test_objects_cast_shadows_from_the_sun():
    ground = mesh.box(
        center=np.array([0.0, 0.0, -0.5]), size=(200.0, 200.0, 1.0), yaw=0.0, label=labels.ROAD, kind=mesh.GRASS, seed=1
    )
    block = mesh.box(
        center=np.array([0.0, 0.0, 5.0]), size=(4.0, 4.0, 10.0), yaw=0.0, label=labels.BUILDING, kind=mesh.FACADE, seed=2
    )
    frames = [RaycastFrame(ground), RaycastFrame(block)]
    behind = -textures.SUN[:2] / textures.SUN[2] * 5.0  # ground point whose sunward ray meets the block at 5 m
    origins = np.array([[*behind, 30.0], [40.0, 40.0, 30.0]])
    down = np.array([[0.0, 0.0, -1.0], [0.0, 0.0, -1.0]])
    _, _, lit, _ = trace(frames, origins, down)
    _, _, shaded, _ = trace(frames, origins, down, shadows=True)
    assert shaded[0] / lit[0] == pytest.approx(0.5 / (0.5 + 0.5 * textures.SUN[2]))  # the sun's share is gone
    assert shaded[1] == lit[1]


# -- world ----------------------------------------------------------------------------------------------------------
def test_pedestrians_and_cyclists_stand_walk_ride_and_park():
    world = World(PRESETS["04h"], seed=0, extent_m=300.0)
    static_labels = set(np.unique(world.static.label).tolist())
    assert {labels.PERSON, labels.BICYCLE} <= static_labels  # standing pedestrians, parked bicycles
    walkers = [m for m in world.movers if labels.PERSON in m.body.label]
    cyclists = [m for m in world.movers if labels.RIDER in m.body.label]
    assert len(walkers) >= 10 and len(cyclists) >= 2
    assert all(0.9 <= abs(m.speed) <= 1.6 for m in walkers) and all(3.5 <= abs(m.speed) <= 6.5 for m in cyclists)
    assert {labels.RIDER, labels.BICYCLE} <= set(np.unique(cyclists[0].body.label).tolist())
    before, after = world.traffic_at(0.0), world.traffic_at(1.0)
    n_cars = sum(len(car.body.vertices) for car in world.moving_cars)
    moved = np.linalg.norm(after.vertices[n_cars:] - before.vertices[n_cars:], axis=1)
    assert moved.min() > 0.85  # every pedestrian and cyclist moved at its speed for a second
    # Pedestrians walk on the raised sidewalk.
    person = np.flatnonzero(before.label == labels.PERSON)
    feet = before.vertices[before.triangles[person]].reshape(-1, 3)
    s_feet = feet[:, 0]
    assert np.min(feet[:, 2] - world.terrain.elevation(s_feet)) > world.terrain.curb_m - 0.05


def _labels_image():
    image = np.full((376, 1241), labels.ROAD, np.uint8)
    image[:150] = labels.SKY
    image[150:250, :600] = labels.BUILDING
    image[200:300, 700:900] = labels.CAR
    return image


def test_mislabelled_fraction_is_near_the_setting_with_confusable_classes():
    clean = _labels_image()
    for seed in range(3):
        noisy = effects.label_errors(clean, boundary_px=0, mislabel_fraction=0.03, rng=np.random.default_rng(seed))
        changed = noisy != clean
        assert 0.03 <= changed.mean() <= 0.036
        for old in np.unique(clean[changed]):
            assert set(np.unique(noisy[changed & (clean == old)])) <= set(effects.CONFUSIONS[int(old)])


def test_label_boundaries_are_eroded_and_dilated():
    import cv2

    clean = _labels_image()
    edges = np.zeros(clean.shape, np.uint8)
    edges[:-1] |= clean[:-1] != clean[1:]
    edges[:, :-1] |= clean[:, :-1] != clean[:, 1:]
    distance = cv2.distanceTransform((edges == 0).astype(np.uint8), cv2.DIST_L2, 5)
    grew, shrank = False, False
    for seed in range(6):
        noisy = effects.label_errors(clean, boundary_px=3, mislabel_fraction=0.0, rng=np.random.default_rng(seed))
        changed = noisy != clean
        assert changed.any() and distance[changed].max() <= 3 + 1.5  # only near boundaries
        area = np.count_nonzero(noisy == labels.CAR) / np.count_nonzero(clean == labels.CAR)
        grew, shrank = grew or area > 1.01, shrank or area < 0.99
    assert grew and shrank


# -- each knob reaches the files ------------------------------------------------------------------------------------
#: Which file a knob changes in the first two frames (stops and their durations only show later; see above).
KNOB_FILES = {
    "speed_range_kmh": "poses",
    "hill_grade": "poses",
    "crown_m": "poses",
    "curb_m": "velodyne/000001.bin",
    "lidar_sweep": "velodyne/000001.bin",
    "lidar_dropout": "velodyne/000001.bin",
    "glass_dropout": "velodyne/000001.bin",
    "range_noise_per_m": "velodyne/000001.bin",
    "extrinsic_rotation_deg": "velodyne/000001.bin",
    "extrinsic_translation_m": "velodyne/000001.bin",
    "lidar_time_offset_s": "velodyne/000001.bin",
    "auto_exposure": "image_0/000001.png",
    "exposure_variation": "image_0/000001.png",
    "vignetting": "image_0/000001.png",
    "exposure_time_s": "image_0/000001.png",
    "shot_noise": "image_0/000001.png",
    "road_contrast": "image_0/000001.png",
    "shadows": "image_0/000001.png",
    "pedestrian_spacing_m": "velodyne/000001.bin",
    "cyclist_spacing_m": "velodyne/000001.bin",
    "bicycle_spacing_m": "velodyne/000001.bin",
    "label_boundary_px": "labels_0/000001.png",
    "mislabel_fraction": "labels_0/000001.png",
}


def test_knob_table_covers_every_knob():
    assert set(KNOB_FILES) | {"stop_spacing_m", "stop_duration_s", "hill_wavelength_m"} == set(Difficulty.knob_names())


def _read(root, name):
    if name == "poses":
        return read_poses(root / "poses" / "04h.txt").tobytes()
    return (root / "sequences" / "04h" / name).read_bytes()


@pytest.mark.slow
@pytest.mark.parametrize("knob", sorted(KNOB_FILES))
def test_each_knob_changes_what_it_should(tmp_path, knob):
    write_sequence(tmp_path / "on", preset="04h", frames=2, rig=TINY, progress=False)
    write_sequence(tmp_path / "off", preset="04h", frames=2, rig=TINY, progress=False, knobs={knob: getattr(CLEAN, knob)})
    assert _read(tmp_path / "on", KNOB_FILES[knob]) != _read(tmp_path / "off", KNOB_FILES[knob])


# -- bad input ------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "argv, message",
    [
        (["--preset", "99"], "argument --preset: invalid choice: '99'"),
        (["--knob", "lidar_dropout=1.5"], "lidar_dropout=1.5 must be in [0, 1)"),
        (["--knob", "lidar_drop=0.1"], "'lidar_drop' is not a difficulty knob; choose from speed_range_kmh,"),
        (["--knob", "lidar_dropout"], "--knob 'lidar_dropout' must look like NAME=VALUE"),
        (["--knob", "shadows=maybe"], "'maybe' is not a number, boolean, pair or None"),
        (["--knob", "label_boundary_px=1.5"], "label_boundary_px=1.5 must be a whole number"),
        (["--knob", "speed_range_kmh=(50, 20)"], "speed_range_kmh=(50, 20) must be (low, high) with 5 <= low <= high"),
        (["--preset", "04", "--frames", "1"], "frames=1 must be >= 2"),
    ],
)
def test_bad_synth_input_is_one_readable_line(tmp_path, capsys, argv, message):
    with pytest.raises(SystemExit) as exit_info:
        synth_main([str(tmp_path), "--no-progress", *argv])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "sequences").exists()
