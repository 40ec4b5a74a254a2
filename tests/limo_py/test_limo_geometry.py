"""Depth from lidar, ground plane, feature tracking and frame-to-frame motion on synthetic geometry."""

import cv2
import numpy as np
import pytest

from limo_py import labels
from limo_py.config import LimoConfig
from limo_py.depth import estimate_depths, index_lidar, project_lidar
from limo_py.features import FeatureTracker, dynamic_fraction, flow_outliers
from limo_py.ground import GroundPlane, fit_ground_plane
from limo_py.motion import cauchy_loss, estimate_motion, pnp_jacobian, project, sampson_distances, sampson_jacobian
from limo_py.se3 import pose_matrix, rotation_angle_deg, rotation_matrices

K = np.array([[500.0, 0.0, 320.0], [0.0, 500.0, 120.0], [0.0, 0.0, 1.0]])
SIZE = (640, 240)


def _plane_cloud(normal: np.ndarray, offset: float, spacing_deg: float = 0.2) -> np.ndarray:
    """Lidar-like points (a grid of rays from the camera) on the plane normal . X = offset."""
    az, el = np.meshgrid(np.radians(np.arange(-30, 30, spacing_deg)), np.radians(np.arange(-12, 12, 2 * spacing_deg)))
    rays = np.stack([np.tan(az).ravel(), np.tan(el).ravel(), np.ones(az.size)], axis=1)
    t = offset / (rays @ normal)
    return rays[t > 0] * t[t > 0, None]


def _true_depth(features: np.ndarray, normal: np.ndarray, offset: float) -> np.ndarray:
    rays = np.c_[features, np.ones(len(features))] @ np.linalg.inv(K).T
    return offset / (rays @ normal)


def test_depth_on_a_tilted_plane_is_recovered():
    normal = np.array([0.3, 0.1, -1.0])
    normal /= np.linalg.norm(normal)
    offset = -12.0 / 1.0 * abs(normal[2])  # about 12 m ahead
    points = _plane_cloud(normal, offset)
    lidar = index_lidar(points, K, SIZE, np.zeros(len(points), bool))
    rng = np.random.default_rng(0)
    features = rng.uniform([60, 40], [580, 200], size=(300, 2))
    config = LimoConfig()
    depths = estimate_depths(features, lidar, K, config)
    truth = _true_depth(features, normal, offset)
    found = np.isfinite(depths.depth)
    assert found.mean() > 0.9
    np.testing.assert_allclose(depths.depth[found], truth[found], rtol=2e-3)
    assert not depths.on_ground.any()
    # The plane each depth came from: the true plane's normal, scaled to a unit dot product with the ray.
    rays = np.c_[features, np.ones(len(features))] @ np.linalg.inv(K).T
    np.testing.assert_allclose(np.einsum("ij,ij->i", depths.plane_normal[found], rays[found]), 1.0, rtol=1e-9)
    direction = depths.plane_normal[found] / np.linalg.norm(depths.plane_normal[found], axis=1, keepdims=True)
    np.testing.assert_allclose(np.abs(direction @ normal), 1.0, atol=1e-3)
    assert np.isnan(depths.plane_normal[~found]).all()


def test_depth_takes_the_foreground_and_rejects_far_and_oblique_planes():
    config = LimoConfig()
    near = _plane_cloud(np.array([0.0, 0.0, 1.0]), 8.0)
    far = _plane_cloud(np.array([0.0, 0.0, 1.0]), 20.0)
    # A foreground plane at 8 m covering the left half of the image in front of a wall at 20 m.
    left = near[near[:, 0] / near[:, 2] < 0.0]
    points = np.concatenate([left, far])
    lidar = index_lidar(points, K, SIZE, np.zeros(len(points), bool))
    features = np.array([[200.0, 120.0], [450.0, 120.0]])
    depths = estimate_depths(features, lidar, K, config)
    np.testing.assert_allclose(depths.depth, [8.0, 20.0], rtol=1e-6)
    # Beyond max_depth_m (30 m) nothing is accepted.
    beyond = _plane_cloud(np.array([0.0, 0.0, 1.0]), 45.0)
    lidar = index_lidar(beyond, K, SIZE, np.zeros(len(beyond), bool))
    assert np.isnan(estimate_depths(features, lidar, K, config).depth).all()
    # A plane almost along the viewing rays (a wall seen at a grazing angle) fails the angle test.
    normal = np.array([1.0, 0.0, -0.02])
    normal /= np.linalg.norm(normal)
    grazing = _plane_cloud(normal, -2.0 * normal[0] * 1.0, spacing_deg=0.1)
    lidar = index_lidar(grazing, K, SIZE, np.zeros(len(grazing), bool))
    strict = config.replace(max_ray_plane_angle_deg=60.0)
    feature = np.array([[120.0, 120.0]])
    assert np.isnan(estimate_depths(feature, lidar, K, strict).depth).all()


def test_a_feature_past_the_edge_of_a_nearer_plane_gets_no_depth_from_it():
    # A plane at 8 m ends at u = 320 in front of a wall at 20 m; the depth box (8 px wide) of a feature just past
    # the edge still holds the near plane's points, and foreground segmentation picks them.
    near = _plane_cloud(np.array([0.0, 0.0, 1.0]), 8.0, spacing_deg=0.1)
    far = _plane_cloud(np.array([0.0, 0.0, 1.0]), 20.0, spacing_deg=0.1)
    points = np.concatenate([near[near[:, 0] / near[:, 2] < 0.0], far])
    lidar = index_lidar(points, K, SIZE, np.zeros(len(points), bool))
    past_edge = np.array([[321.5, 120.0], [322.5, 100.0]])
    inside = np.array([[318.0, 120.0], [300.0, 110.0]])
    features = np.concatenate([past_edge, inside])
    surrounded = estimate_depths(features, lidar, K, LimoConfig())
    assert np.isnan(surrounded.depth[:2]).all()
    np.testing.assert_allclose(surrounded.depth[2:], 8.0, rtol=1e-6)
    # Without the test the features past the edge take the near plane's depth, 12 m short.
    unchecked = estimate_depths(features, lidar, K, LimoConfig().replace(surrounded_by_foreground=False))
    np.testing.assert_allclose(unchecked.depth, 8.0, rtol=1e-6)


def test_ransac_ground_plane_and_ground_feature_depth():
    rng = np.random.default_rng(1)
    ground = np.c_[rng.uniform(-10, 10, 4000), 1.65 + rng.normal(0, 0.02, 4000), rng.uniform(2, 30, 4000)]
    wall = np.c_[np.full(1500, 4.0), rng.uniform(-3, 1.6, 1500), rng.uniform(2, 30, 1500)]
    junk = rng.uniform([-10, 0.9, 2], [10, 1.6, 30], size=(500, 3))
    points = np.concatenate([ground, wall, junk])
    plane, inliers = fit_ground_plane(points, threshold_m=0.2, iterations=600, max_depth_m=30.0, rng=np.random.default_rng(0))
    np.testing.assert_allclose(plane.normal, [0.0, -1.0, 0.0], atol=5e-3)
    assert plane.offset == pytest.approx(1.65, abs=0.01)
    assert inliers[:4000].mean() > 0.99 and inliers[4000:5500].mean() < 0.1
    # A road feature (by label) gets its depth from the plane: y = 1.65 at depth z means v = cy + f 1.65 / z.
    features = np.array([[320.0, 120.0 + 500.0 * 1.65 / 10.0]])
    lidar = index_lidar(points[points[:, 2] > 0], K, SIZE, inliers)
    depths = estimate_depths(
        features,
        lidar,
        K,
        LimoConfig().replace(local_height=False),
        ground_plane=GroundPlane(normal=np.array([0, -1.0, 0]), offset=1.65),
        feature_labels=np.array([labels.ROAD]),
    )
    assert depths.on_ground[0] and depths.depth[0] == pytest.approx(10.0, rel=1e-9)


def test_ground_depth_follows_the_local_ground_height():
    # The road (left) is the frame's plane, 1.65 m below the camera; the verge (right) lies 3 cm lower.
    road, verge = (_plane_cloud(np.array([0.0, 1.0, 0.0]), height) for height in (1.65, 1.68))
    points = np.concatenate([road[road[:, 0] < 0], verge[verge[:, 0] >= 0]])
    lidar = index_lidar(points, K, SIZE, np.ones(len(points), bool))
    features = np.array([[200.0, 120.0 + 500.0 * 1.65 / 10.0], [450.0, 120.0 + 500.0 * 1.68 / 10.0]])
    plane = GroundPlane(normal=np.array([0, -1.0, 0]), offset=1.65)
    feature_labels = np.array([labels.ROAD, labels.TERRAIN])
    local = estimate_depths(features, lidar, K, LimoConfig(), ground_plane=plane, feature_labels=feature_labels)
    np.testing.assert_allclose(local.depth, [10.0, 10.0], rtol=1e-9)
    # Every point of the verge measures the verge feature's depth against the shifted plane: m . X = 10 m.
    verge_points = np.array([[0.0, 1.68, 4.0], [3.0, 1.68, 25.0], [-2.0, 1.68, 10.0]])
    np.testing.assert_allclose(verge_points @ local.plane_normal[1], 10.0, rtol=1e-9)
    # One plane for the frame puts the verge feature 1.8 % too near.
    single = estimate_depths(
        features, lidar, K, LimoConfig().replace(local_height=False), ground_plane=plane, feature_labels=feature_labels
    )
    np.testing.assert_allclose(single.depth, [10.0, 10.0 * 1.65 / 1.68], rtol=1e-9)


def test_lidar_projection_keeps_points_in_view():
    velo_to_cam = np.eye(4)
    velo_to_cam[:3, :3] = [[0, -1, 0], [0, 0, -1], [1, 0, 0]]
    scan = np.array([[10.0, 0.0, 0.0, 1.0], [-10.0, 0.0, 0.0, 1.0], [10.0, 50.0, 0.0, 1.0]])
    points = project_lidar(scan, velo_to_cam, K, SIZE, min_depth_m=1.0)
    np.testing.assert_allclose(points, [[0.0, 0.0, 10.0]])


def _random_scene(rng: np.random.Generator, n: int) -> np.ndarray:
    return np.c_[rng.uniform(-8, 8, n), rng.uniform(-2, 2, n), rng.uniform(5, 30, n)]


def test_pnp_with_epipolar_terms_recovers_motion_despite_noise_and_outliers():
    rng = np.random.default_rng(2)
    truth = pose_matrix(np.array([0.01, -0.03, 0.005, 0.1, -0.02, 1.2]))
    points = _random_scene(rng, 150)
    observed = project(points @ truth[:3, :3].T + truth[:3, 3], K) + rng.normal(0, 0.5, (150, 2))
    observed[:30] += rng.uniform(-40, 40, (30, 2))  # 20 % gross outliers
    far = _random_scene(rng, 200) * np.array([1, 1, 3])
    previous_2d = project(far, K)
    current_2d = project(far @ truth[:3, :3].T + truth[:3, 3], K) + rng.normal(0, 0.5, (200, 2))
    estimate = estimate_motion(
        points,
        observed,
        previous_2d,
        current_2d,
        K,
        prior=np.eye(4),
        reprojection_scale_px=1.6,
        epipolar_scale_px=1.0,
        min_pnp_points=6,
        max_iterations=50,
    )
    error = np.linalg.inv(truth) @ estimate.motion
    assert np.linalg.norm(error[:3, 3]) < 0.02
    assert rotation_angle_deg(error) < 0.05
    assert estimate.pnp_inliers[30:].mean() > 0.95 and estimate.pnp_inliers[:30].mean() < 0.2


def test_epipolar_only_motion_keeps_the_prior_scale():
    rng = np.random.default_rng(3)
    truth = pose_matrix(np.array([0.0, 0.02, 0.0, 0.05, 0.0, 1.0]))
    far = _random_scene(rng, 300)
    previous_2d = project(far, K)
    current_2d = project(far @ truth[:3, :3].T + truth[:3, 3], K) + rng.normal(0, 0.3, (300, 2))
    prior = pose_matrix(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]))
    estimate = estimate_motion(
        np.zeros((0, 3)),
        np.zeros((0, 2)),
        previous_2d,
        current_2d,
        K,
        prior=prior,
        reprojection_scale_px=1.6,
        epipolar_scale_px=1.0,
        min_pnp_points=6,
        max_iterations=100,
    )
    direction = estimate.motion[:3, 3] / np.linalg.norm(estimate.motion[:3, 3])
    np.testing.assert_allclose(direction, truth[:3, 3] / np.linalg.norm(truth[:3, 3]), atol=0.01)
    assert np.linalg.norm(estimate.motion[:3, 3]) == pytest.approx(1.0, rel=1e-3)
    assert rotation_angle_deg(np.linalg.inv(truth) @ estimate.motion) < 0.05


def test_motion_jacobians_match_finite_differences():
    rng = np.random.default_rng(11)
    k_inv = np.linalg.inv(K)
    x = np.array([0.02, -0.05, 0.01, 0.1, -0.05, 0.9])
    points = np.c_[rng.uniform(-5, 5, 20), rng.uniform(-2, 2, 20), rng.uniform(5, 30, 20)]
    x1 = rng.uniform(0, 600, (15, 2))
    x2 = x1 + rng.normal(0, 3, (15, 2))

    def pnp(v):
        return project(points @ rotation_matrices(v[None, :3])[0].T + v[3:], K).ravel()

    def sampson(v):
        return sampson_distances(rotation_matrices(v[None, :3])[0], v[3:], x1, x2, k_inv)

    for residuals, analytic in ((pnp, pnp_jacobian(x, points, K)), (sampson, sampson_jacobian(x[:3], x[3:], x1, x2, k_inv))):
        numeric = np.stack([(residuals(x + step) - residuals(x - step)) / 2e-7 for step in np.eye(6) * 1e-7], axis=1)
        np.testing.assert_allclose(analytic, numeric, rtol=1e-5, atol=1e-5 * np.abs(numeric).max())


def test_cauchy_loss_matches_its_formula_and_derivatives():
    scales = np.array([1.6, 0.16, 2.0])
    weights = np.array([1.0, 0.5, 2.0])
    z = np.array([0.3, 0.01, 9.0])
    rho = cauchy_loss(scales, weights)(z)
    np.testing.assert_allclose(rho[0], weights * scales**2 * np.log(1 + z / scales**2))
    h = 1e-6
    numeric = (cauchy_loss(scales, weights)(z + h)[0] - cauchy_loss(scales, weights)(z - h)[0]) / (2 * h)
    np.testing.assert_allclose(rho[1], numeric, rtol=1e-5)


def _texture(rng: np.random.Generator, shape=(240, 320)) -> np.ndarray:
    blocks = rng.integers(0, 255, (shape[0] // 8, shape[1] // 8)).astype(np.uint8)
    return cv2.GaussianBlur(cv2.resize(blocks, shape[::-1], interpolation=cv2.INTER_NEAREST), (3, 3), 0)


def test_tracker_follows_a_shift_and_rejects_dynamic_features():
    rng = np.random.default_rng(4)
    big = _texture(rng, (300, 400))
    first, second = big[20:260, 20:340], big[18:258, 17:337]  # content moves by (+3, +2) px
    label_image = np.full(first.shape, labels.BUILDING, np.uint8)
    label_image[:, 200:] = labels.CAR
    tracker = FeatureTracker(LimoConfig().replace(max_features=300))
    features = tracker.track(first, label_image)
    assert len(features.ids) > 100 and not features.tracked.any()
    assert np.all(features.points[:, 0] < 200 + 4)  # nothing on the car
    moved = tracker.track(second, label_image)
    tracked = moved.tracked
    assert tracked.sum() > 0.8 * len(features.ids)
    np.testing.assert_allclose(
        moved.points[tracked] - moved.previous_points[tracked], np.tile([3.0, 2.0], (tracked.sum(), 1)), atol=0.1
    )
    assert set(moved.ids[tracked]) <= set(features.ids)
    assert dynamic_fraction(label_image, np.array([[100.0, 10.0], [300.0, 10.0]]), labels.DYNAMIC_LABELS, 3).tolist() == [
        0.0,
        1.0,
    ]


def test_tracker_keeps_a_predicted_flow_too_large_for_the_pyramid():
    # 60 px of flow on a fine texture: the pyramid cannot find it from zero, the motion prior's prediction can. The
    # forward-backward check must then track back from the prediction too, or it drops every such track.
    rng = np.random.default_rng(4)
    blocks = rng.integers(0, 255, (100, 166)).astype(np.uint8)
    big = cv2.GaussianBlur(cv2.resize(blocks, (498, 300), interpolation=cv2.INTER_NEAREST), (3, 3), 0)
    first, second = big[20:260, 100:420], big[20:260, 40:360]  # content moves by (+60, 0) px
    tracker = FeatureTracker(LimoConfig().replace(max_features=300))
    features = tracker.track(first)
    truth = features.points + np.array([60.0, 0.0])
    moved = tracker.track(second, predicted=truth)
    in_view = np.all((truth > 8) & (truth < np.array([312, 232])), axis=1)
    kept = np.isin(features.ids, moved.ids[moved.tracked])
    assert in_view.sum() > 150 and (kept & in_view).sum() > 0.95 * in_view.sum()
    position = dict(zip(moved.ids[moved.tracked], moved.points[moved.tracked]))
    error = np.linalg.norm(np.array([position[i] for i in features.ids[kept]]) - truth[kept], axis=1)
    assert np.median(error) < 0.05 and np.max(error) < 0.5


def test_tracked_points_are_relocalised_onto_their_corner():
    # A bright square whose corner lies at a sub-pixel position, drawn at 8x and averaged down (fine pixel 8 x + 4
    # is the first one right of coarse coordinate x).
    true_corner = np.array([60.375, 40.625])
    fine = np.zeros((120 * 8, 160 * 8), np.float32)
    fine[int(true_corner[1] * 8 + 4) :, int(true_corner[0] * 8 + 4) :] = 200.0
    image = cv2.GaussianBlur(cv2.resize(fine, (160, 120), interpolation=cv2.INTER_AREA), (3, 3), 0).astype(np.uint8)
    drifted = np.array([[60.9, 40.2], [60.0, 41.0], [60.8, 41.1]], np.float32)  # where drifting tracks got to

    # Every drifted track lands on one repeatable position near the corner, so the error stops adding up along the
    # track (cornerSubPix's own bias on an 8-bit L-corner is about 0.2 px, the same in every frame).
    refined = FeatureTracker(LimoConfig().replace(klt_subpixel_window_px=4))._relocalise(image, drifted)
    assert np.max(np.linalg.norm(refined - refined.mean(axis=0), axis=1)) < 0.01
    assert np.linalg.norm(refined[0] - true_corner) < 0.3
    off = FeatureTracker(LimoConfig())._relocalise(image, drifted)  # off by default
    np.testing.assert_array_equal(off, drifted)
    # A refinement that would move a point further than allowed (onto another corner) is ignored.
    capped = FeatureTracker(LimoConfig().replace(klt_subpixel_window_px=4, klt_subpixel_max_shift_px=0.3))._relocalise(
        image, drifted
    )
    np.testing.assert_array_equal(capped, drifted)
    with pytest.raises(ValueError, match=r"tracking\.klt_subpixel_window_px=1\.5 must be an integer"):
        LimoConfig().replace(klt_subpixel_window_px=1.5)
    with pytest.raises(ValueError, match=r"tracking\.klt_subpixel_max_shift_px=0 must be > 0"):
        LimoConfig().replace(klt_subpixel_max_shift_px=0)


def test_flow_outliers_flags_features_moving_against_their_neighbours():
    rng = np.random.default_rng(5)
    previous = rng.uniform(0, 300, (200, 2))
    current = previous + np.array([5.0, 1.0]) + rng.normal(0, 0.2, (200, 2))
    current[:10] += np.array([-20.0, 15.0])
    current[10:20] = previous[10:20] + np.array([15.0, 3.0])  # near points at a depth edge: longer, same direction
    current[20:25] = previous[20:25]  # stuck tracks
    outliers = flow_outliers(previous, current, neighbours=8, threshold_px=3.0, max_angle_deg=30.0)
    assert outliers[:10].all() and outliers[20:25].all()
    assert not outliers[10:20].any() and outliers[25:].mean() < 0.02


def test_border_margin_ends_tracks_and_detections_near_the_edge():
    rng = np.random.default_rng(4)
    big = _texture(rng, (300, 400))
    first, second = big[20:260, 20:340], big[15:255, 12:332]  # content moves by (+8, +5) px
    width, height = first.shape[1], first.shape[0]

    def distance_to_edge(points: np.ndarray) -> np.ndarray:
        return np.minimum.reduce([points[:, 0], width - 1 - points[:, 0], points[:, 1], height - 1 - points[:, 1]])

    tracks = {}
    for margin in (0.0, 12.0):
        tracker = FeatureTracker(LimoConfig().replace(max_features=600, border_margin_px=margin))
        detected = tracker.track(first)
        moved = tracker.track(second)
        tracks[margin] = (detected, moved)
        assert np.all(distance_to_edge(detected.points) >= margin) and np.all(distance_to_edge(moved.points) >= margin)
    # without a margin some corners and tracks lie within 12 px of the edge; with it, those near the right and bottom
    # edges that the shift carries into the margin are dropped, and the rest are the same tracks at the same places
    plain_detected, plain_moved = tracks[0.0]
    assert (distance_to_edge(plain_detected.points) < 12).sum() > 20
    assert (distance_to_edge(plain_moved.points[plain_moved.tracked]) < 12).sum() > 20
    kept_detected, kept_moved = tracks[12.0]
    entered = distance_to_edge(kept_detected.points + np.array([8.0, 5.0])) < 12
    tracked_ids = set(kept_moved.ids[kept_moved.tracked])
    assert entered.sum() > 5 and not tracked_ids & set(kept_detected.ids[entered])
    error = np.linalg.norm(kept_moved.points - kept_moved.previous_points - np.array([8.0, 5.0]), axis=1)[kept_moved.tracked]
    assert kept_moved.tracked.sum() > 200 and np.quantile(error, 0.99) < 0.1


def test_border_margin_must_not_be_negative():
    with pytest.raises(ValueError, match="border_margin_px"):
        LimoConfig().replace(border_margin_px=-1.0)
