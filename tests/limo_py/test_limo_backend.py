"""Keyframe selection, landmark bins and vegetation weights, and the bundle adjustment with quantile rejection."""

import numpy as np
import pytest

from limo_py import labels
from limo_py.bundle_adjustment import _Problem, bundle_adjust, reprojection_errors
from limo_py.config import LimoConfig
from limo_py.keyframes import Keyframe, KeyframeSelector
from limo_py.landmarks import select_landmarks
from limo_py.motion import project
from limo_py.se3 import pose_matrix, rotation_angle_deg

K = np.array([[500.0, 0.0, 320.0], [0.0, 500.0, 120.0], [0.0, 0.0, 1.0]])


def _trajectory(n: int) -> np.ndarray:
    """World-to-camera poses of a camera driving 1 m per keyframe along z while turning slowly."""
    return np.array([pose_matrix(np.array([0.0, 0.01 * i, 0.0, 0.0, 0.0, -1.0 * i])) for i in range(n)])


def _landmarks(rng: np.random.Generator, n: int) -> np.ndarray:
    return np.c_[rng.uniform(-10, 10, n), rng.uniform(-3, 1.5, n), rng.uniform(8, 35, n)]


def _keyframes(poses_cw, points, rng, *, pixel_noise=0.3, outlier_fraction=0.0, depth_fraction=0.6, label_of=None):
    keyframes = []
    for k, pose in enumerate(poses_cw):
        camera = points @ pose[:3, :3].T + pose[:3, 3]
        uv = project(camera, K) + rng.normal(0, pixel_noise, (len(points), 2))
        outliers = rng.random(len(points)) < outlier_fraction
        uv[outliers] += rng.uniform(15, 30, (outliers.sum(), 2)) * rng.choice([-1, 1], (outliers.sum(), 2))
        depth = np.where(rng.random(len(points)) < depth_fraction, camera[:, 2] + rng.normal(0, 0.03, len(points)), np.nan)
        point_labels = np.full(len(points), labels.BUILDING) if label_of is None else label_of
        keyframes.append(Keyframe(frame=3 * k, ids=np.arange(len(points)), points=uv, depths=depth, labels=point_labels))
    return keyframes


def _perturb(poses_cw, rng, rotation_deg=0.3, translation_m=0.05):
    out = poses_cw.copy()
    for i in range(1, len(out)):
        delta = pose_matrix(np.r_[rng.normal(0, np.radians(rotation_deg), 3), rng.normal(0, translation_m, 3)])
        out[i] = delta @ out[i]
    return out


def _pose_errors(estimate, truth):
    errors = [np.linalg.inv(t) @ e for e, t in zip(estimate, truth)]
    return max(np.linalg.norm(e[:3, 3]) for e in errors), max(rotation_angle_deg(e) for e in errors)


def test_bundle_adjustment_recovers_motion_and_structure_despite_outliers():
    rng = np.random.default_rng(0)
    truth = _trajectory(6)
    points = _landmarks(rng, 300)
    keyframes = _keyframes(truth, points, rng, outlier_fraction=0.08)
    start = _perturb(truth, rng)
    config = LimoConfig().replace(outlier_rejection_quantile=0.9)
    landmarks = select_landmarks(keyframes, start, K, config, {})
    assert len(landmarks.ids) == 300
    result = bundle_adjust(start, landmarks, K, config)
    translation_error, rotation_error = _pose_errors(result.poses_cw, truth)
    start_translation, _ = _pose_errors(start, truth)
    assert translation_error < 0.02 < start_translation
    assert rotation_error < 0.05
    assert np.median(np.linalg.norm(result.positions - points[landmarks.ids], axis=1)) < 0.05
    # The quantile rejection dropped the worst 10 %: most injected outliers, hardly any good observations.
    # (A landmark initialised from an outlier can settle on it, so not every outlier is caught.)
    errors_at_truth = reprojection_errors(truth, points[landmarks.ids], landmarks, K)
    injected = errors_at_truth > 10.0
    assert result.resolved
    assert (~result.inliers[injected]).mean() > 0.6
    assert (~result.inliers[~injected]).mean() < 0.05
    assert result.inliers.mean() == pytest.approx(0.9, abs=0.01)
    assert result.cost_after < result.cost_before


def test_quantile_one_keeps_every_observation_and_skips_the_resolve():
    rng = np.random.default_rng(1)
    truth = _trajectory(4)
    points = _landmarks(rng, 100)
    keyframes = _keyframes(truth, points, rng)
    config = LimoConfig().replace(outlier_rejection_quantile=1.0)
    landmarks = select_landmarks(keyframes, _perturb(truth, rng), K, config, {})
    result = bundle_adjust(_perturb(truth, rng), landmarks, K, config)
    assert result.inliers.all() and not result.resolved


def test_depth_cost_fixes_the_scale():
    # Without depth the problem's scale comes from the scale term only; with lidar depth the poses are metric
    # even from a start whose translations are all 10 % too short.
    rng = np.random.default_rng(2)
    truth = _trajectory(5)
    points = _landmarks(rng, 200)
    keyframes = _keyframes(truth, points, rng, depth_fraction=0.7)
    start = truth.copy()
    start[:, :3, 3] *= 0.9
    config = LimoConfig().replace(scale_weight=0.0, outlier_rejection_quantile=1.0)
    landmarks = select_landmarks(keyframes, start, K, config, {})
    result = bundle_adjust(start, landmarks, K, config)
    assert _pose_errors(result.poses_cw, truth)[0] < 0.02


def _drifting_ground(drift_px: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, list[Keyframe]]:
    """200 road landmarks 1.65 m below the first camera and 100 wall landmarks. The tracked road pixels slide outward
    by ``drift_px`` more at each keyframe, and their depths come from the ground plane at the drifted pixel, as
    the pipeline's are; the walls' depths are measured along z."""
    truth = _trajectory(5)
    road = np.c_[rng.uniform(-6, 6, 200), np.full(200, 1.65), rng.uniform(6, 25, 200)]
    points = np.concatenate([road, _landmarks(rng, 100)])
    on_road = np.arange(300) < 200
    keyframes = []
    for k, pose in enumerate(truth):
        camera = points @ pose[:3, :3].T + pose[:3, 3]
        uv = project(camera, K) + rng.normal(0, 0.2, (300, 2))
        outward = (uv - K[:2, 2]) / np.linalg.norm(uv - K[:2, 2], axis=1, keepdims=True)
        uv[on_road] += drift_px * k * outward[on_road]
        rays = np.c_[uv, np.ones(300)] @ np.linalg.inv(K).T
        # The road in this camera: normal . X = offset.
        normal = pose[:3, :3] @ np.array([0.0, -1.0, 0.0])
        offset = -1.65 + normal @ pose[:3, 3]
        depth, normals = np.full(300, np.nan), np.full((300, 3), np.nan)
        depth[on_road] = offset / (rays[on_road] @ normal)
        normals[on_road] = normal / (rays[on_road] @ normal)[:, None]
        wall = ~on_road & (rng.random(300) < 0.6)
        depth[wall] = camera[wall, 2] + rng.normal(0, 0.03, wall.sum())
        normals[wall] = [0.0, 0.0, 1.0]
        kind = np.where(on_road, labels.ROAD, labels.BUILDING)
        ids = np.arange(300)
        keyframes.append(Keyframe(frame=3 * k, ids=ids, points=uv, depths=depth, labels=kind, plane_normals=normals))
    return truth, points, keyframes


def test_depth_cost_to_the_plane_is_blind_to_drift_along_the_surface():
    rng = np.random.default_rng(7)
    truth, points, keyframes = _drifting_ground(0.6, rng)
    start = _perturb(truth, rng)
    errors = {}
    for to_plane in (True, False):
        config = LimoConfig().replace(depth_to_plane=to_plane, outlier_rejection_quantile=1.0)
        landmarks = select_landmarks(keyframes, start, K, config, {})
        # At the true poses and positions the road's depth residuals vanish only when measured to the plane.
        problem = _Problem(truth, landmarks, K, config, np.ones(len(landmarks.obs_keyframe), bool))
        residuals = problem.residuals(problem.pack(truth, points[landmarks.ids]))
        depth_residuals = residuals[2 * len(landmarks.obs_keyframe) : -1]
        road_depth = landmarks.ids[landmarks.obs_landmark[np.isfinite(landmarks.obs_depths)]] < 200
        drifted = np.abs(depth_residuals[road_depth])
        assert (drifted.max() < 1e-9) if to_plane else (np.median(drifted) > 0.05)
        errors[to_plane] = _pose_errors(bundle_adjust(start, landmarks, K, config).poses_cw, truth)
    # The reprojection cost still sees the drift, so the plane cost lowers the pose errors rather than removing them.
    assert errors[True][0] < 0.75 * errors[False][0]
    assert errors[True][1] < 0.2 * errors[False][1]


@pytest.mark.parametrize("to_plane", [True, False])
def test_analytic_jacobian_matches_finite_differences(to_plane):
    rng = np.random.default_rng(8)
    truth, _, keyframes = _drifting_ground(0.3, rng)
    start = _perturb(truth, rng)
    config = LimoConfig().replace(depth_to_plane=to_plane)
    landmarks = select_landmarks(keyframes, start, K, config, {})
    problem = _Problem(start, landmarks, K, config, np.ones(len(landmarks.obs_keyframe), bool))
    x = problem.pack(start, landmarks.positions)
    analytic = problem.jacobian(x).toarray()
    poses = 6 * (len(start) - 1)
    for column in [*range(poses), *rng.choice(np.arange(poses, len(x)), 30, replace=False)]:
        step = np.zeros(len(x))
        step[column] = 1e-6
        numeric = (problem.residuals(x + step) - problem.residuals(x - step)) / 2e-6
        np.testing.assert_allclose(analytic[:, column], numeric, rtol=1e-4, atol=1e-4)


def test_schur_step_equals_the_dense_solve_of_the_damped_normal_equations():
    # Reference: J^T W J and J^T W r built densely from the sparse Jacobian, damped the same way, solved directly.
    rng = np.random.default_rng(9)
    truth, _, keyframes = _drifting_ground(0.3, rng)
    start = _perturb(truth, rng)
    config = LimoConfig()
    landmarks = select_landmarks(keyframes, start, K, config, {})
    problem = _Problem(start, landmarks, K, config, np.ones(len(landmarks.obs_keyframe), bool))
    x = problem.pack(start, landmarks.positions)
    residuals = problem.residuals(x)
    jacobian = problem.jacobian(x).toarray()
    weights = problem.loss(residuals**2)[1]
    hessian = jacobian.T @ (weights[:, None] * jacobian)
    gradient = jacobian.T @ (weights * residuals)
    n_pose = 6 * (len(start) - 1)
    normal = problem.normal_equations(x, residuals)
    np.testing.assert_allclose(normal.h_pp, hessian[:n_pose, :n_pose], rtol=1e-9, atol=1e-9 * np.abs(hessian).max())
    np.testing.assert_allclose(normal.g_p, gradient[:n_pose], rtol=1e-9, atol=1e-9 * np.abs(gradient).max())
    for damping in (1e-4, 0.3):
        damped = hessian + damping * np.diag(np.diag(hessian) + 1e-9)
        dense = np.linalg.solve(damped, -gradient)
        delta_p, delta_l = problem.schur_step(normal, damping)
        np.testing.assert_allclose(np.concatenate([delta_p, delta_l.ravel()]), dense, rtol=1e-6, atol=1e-9)


def _binned_keyframes(rng: np.random.Generator) -> tuple[np.ndarray, list[Keyframe]]:
    """60 near, 60 middle and 60 far landmarks seen in 4 keyframes; landmarks 0..9 (near), 60..69 (middle) and
    120..129 (far) are missing from the first keyframe, so their tracks are shorter."""
    truth = _trajectory(4)
    near = np.c_[rng.uniform(-2, 2, 60), rng.uniform(-1, 1, 60), rng.uniform(6, 10, 60)]
    middle = np.c_[rng.uniform(-4, 4, 60), rng.uniform(-1, 1, 60), rng.uniform(16, 22, 60)]
    far = np.c_[rng.uniform(-8, 8, 60), rng.uniform(-1, 1, 60), rng.uniform(30, 40, 60)]
    keyframes = _keyframes(truth, np.concatenate([near, middle, far]), rng, depth_fraction=1.0)
    first = keyframes[0]
    keep = (first.ids % 60) >= 10
    keyframes[0] = Keyframe(
        frame=0, ids=first.ids[keep], points=first.points[keep], depths=first.depths[keep], labels=first.labels[keep]
    )
    return truth, keyframes


def test_landmark_bins_keep_at_most_their_maximum_longest_tracks_first():
    truth, keyframes = _binned_keyframes(np.random.default_rng(3))
    # Depths are measured in the newest keyframe, 3 m further along: near < 12 m, middle < 25 m.
    config = LimoConfig().replace(max_landmarks_near=40, max_landmarks_middle=25, max_landmarks_far=0, selection="longest")
    landmarks = select_landmarks(keyframes, truth, K, config, {})
    assert np.bincount(landmarks.bins, minlength=3).tolist() == [40, 25, 0]
    near_ids = landmarks.ids[landmarks.bins == 0]
    assert np.all(near_ids >= 10)  # 50 full-length near tracks exist, so the 10 short ones are left out
    assert np.all((landmarks.ids[landmarks.bins == 1] >= 70) & (landmarks.ids[landmarks.bins == 1] < 120))
    none = select_landmarks(keyframes, truth, K, config.replace(max_landmarks_near=0, max_landmarks_middle=0), {})
    assert len(none.ids) == 0 and len(none.obs_keyframe) == 0


def test_limo_selection_keeps_the_largest_flow_near_a_random_middle_and_the_longest_far():
    truth, keyframes = _binned_keyframes(np.random.default_rng(3))
    config = LimoConfig().replace(max_landmarks_near=20, max_landmarks_middle=25, max_landmarks_far=30)
    assert config.landmarks.selection == "limo"  # LIMO's rule is the default
    landmarks = select_landmarks(keyframes, truth, K, config, {}, rng=np.random.default_rng(0))
    assert np.bincount(landmarks.bins, minlength=3).tolist() == [20, 25, 30]
    # Near: the 20 largest image flows (summed pixel distance between consecutive observations), computed plainly.
    flow = {}
    for track in range(60):
        seen = [kf.points[kf.ids == track][0] for kf in keyframes if track in kf.ids]
        flow[track] = sum(np.linalg.norm(b - a) for a, b in zip(seen[:-1], seen[1:]))
    assert set(landmarks.ids[landmarks.bins == 0]) == set(sorted(flow, key=lambda t: -flow[t])[:20])
    # Far: the longest tracks, so none of the 10 short ones.
    assert np.all(landmarks.ids[landmarks.bins == 2] >= 130)
    # Middle: a uniform random choice of 25 of the 60, short tracks included, which changes with the generator.
    chosen = np.zeros(180)
    picks = set()
    for seed in range(200):
        pick = select_landmarks(keyframes, truth, K, config, {}, rng=np.random.default_rng(seed))
        middle = pick.ids[pick.bins == 1]
        chosen[middle] += 1
        picks.add(tuple(sorted(middle)))
    frequency = chosen[60:120] / 200
    assert np.all((frequency > 0.25) & (frequency < 0.6)) and abs(frequency.mean() - 25 / 60) < 1e-12
    assert len(picks) == 200
    again = select_landmarks(keyframes, truth, K, config, {}, rng=np.random.default_rng(0))
    np.testing.assert_array_equal(again.ids, landmarks.ids)


def test_vegetation_landmarks_get_weight_mu_and_zero_removes_them():
    rng = np.random.default_rng(4)
    truth = _trajectory(3)
    points = _landmarks(rng, 100)
    label_of = np.where(np.arange(100) < 30, labels.VEGETATION, labels.BUILDING)
    keyframes = _keyframes(truth, points, rng, label_of=label_of)
    landmarks = select_landmarks(keyframes, truth, K, LimoConfig().replace(vegetation_weight=0.25), {})
    np.testing.assert_allclose(landmarks.weights, np.where(landmarks.ids < 30, 0.25, 1.0))
    without = select_landmarks(keyframes, truth, K, LimoConfig().replace(vegetation_weight=0.0), {})
    assert without.ids.min() == 30 and len(without.ids) == 70


def test_a_low_vegetation_weight_protects_the_poses_from_swaying_trees():
    rng = np.random.default_rng(5)
    truth = _trajectory(5)
    points = _landmarks(rng, 240)
    label_of = np.where(np.arange(240) < 120, labels.VEGETATION, labels.BUILDING)
    keyframes = _keyframes(truth, points, rng, label_of=label_of, depth_fraction=0.5)
    # Wind: the vegetation observations of each keyframe are shifted together by a few pixels.
    for k, kf in enumerate(keyframes):
        shift = np.where(label_of[:, None] == labels.VEGETATION, np.array([[2.5, 0.0]]) * (k % 2 * 2 - 1), 0.0)
        keyframes[k] = Keyframe(frame=kf.frame, ids=kf.ids, points=kf.points + shift, depths=kf.depths, labels=kf.labels)
    start = _perturb(truth, rng)
    errors = {}
    for mu in (1.0, 0.05):
        config = LimoConfig().replace(vegetation_weight=mu, outlier_rejection_quantile=1.0)
        landmarks = select_landmarks(keyframes, start, K, config, {})
        errors[mu] = _pose_errors(bundle_adjust(start, landmarks, K, config).poses_cw, truth)[1]
    assert errors[0.05] < 0.5 * errors[1.0]


def test_keyframe_selection_rejects_standstill_and_keeps_one_every_interval():
    selector = KeyframeSelector(LimoConfig().replace(interval_s=0.3, min_translation_m=0.1, max_rotation_deg=5.0))
    moved = pose_matrix(np.array([0, 0, 0, 0, 0, 1.0]))
    assert selector.is_keyframe(0.0, np.eye(4))  # the first frame
    assert not selector.is_keyframe(0.1, moved)  # too soon
    assert not selector.is_keyframe(0.5, np.eye(4))  # due, but the car stands still
    assert selector.is_keyframe(0.5, moved)
    assert not selector.is_keyframe(0.6, moved)
    turned = pose_matrix(np.array([0, np.radians(8.0), 0, 0, 0, 0.5]))
    assert selector.is_keyframe(0.7, turned)  # a fast turn forces a keyframe early


def test_scipy_solver_lowers_the_cost_on_the_same_problem():
    rng = np.random.default_rng(6)
    truth = _trajectory(4)
    points = _landmarks(rng, 80)
    keyframes = _keyframes(truth, points, rng)
    start = _perturb(truth, rng)
    config = LimoConfig().replace(solver="scipy", outlier_rejection_quantile=1.0, **{"ba.max_iterations": 20})
    landmarks = select_landmarks(keyframes, start, K, config, {})
    result = bundle_adjust(start, landmarks, K, config)
    assert result.cost_after < 0.5 * result.cost_before
    with pytest.raises(ValueError, match="ba.solver='ceres' must be one of 'schur', 'scipy'"):
        LimoConfig().replace(solver="ceres")


def test_frames_between_keyframes_share_the_adjustment_of_the_later_keyframe():
    from limo_py.kitti import Calibration
    from limo_py.pipeline import LimoOdometry

    def moved(x: float, yaw_deg: float = 0.0) -> np.ndarray:
        return pose_matrix(np.array([0.0, np.radians(yaw_deg), 0.0, x, 0.0, 0.0]))

    calibration = Calibration(projections={"P0": np.c_[K, np.zeros(3)]}, velo_to_cam=np.eye(4))
    odometry = LimoOdometry(calibration, (400, 300))
    # Keyframes 0 and 3; frame-to-frame tracking put 3 at x = 3, the adjustment at x = 3.3 turned by 1 degree.
    odometry._keyframe_pose = {0: np.eye(4), 3: moved(3.3, 1.0)}
    odometry._keyframe_prior = {3: moved(3.0)}
    odometry._relative = [(0, np.eye(4)), (0, moved(1.0)), (0, moved(2.0)), (3, np.eye(4)), (3, moved(1.0))]
    poses = odometry.poses()
    np.testing.assert_allclose(poses[0], np.eye(4), atol=1e-12)
    np.testing.assert_allclose(poses[3], moved(3.3, 1.0), atol=1e-12)
    # A third and two thirds of the correction (pure x shift plus yaw: shares of a rotation vector and translation)
    np.testing.assert_allclose(poses[1], moved(1.0) @ pose_matrix(np.array([0, np.radians(1 / 3), 0, 0.1, 0, 0])), atol=1e-9)
    np.testing.assert_allclose(poses[2], moved(2.0) @ pose_matrix(np.array([0, np.radians(2 / 3), 0, 0.2, 0, 0])), atol=1e-9)
    # After the last keyframe there is no later correction: the frame follows its keyframe rigidly.
    np.testing.assert_allclose(poses[4], moved(3.3, 1.0) @ moved(1.0), atol=1e-12)
