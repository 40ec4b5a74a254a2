"""The bundle adjustment's motion prior (``ba.motion_prior_weight``): each keyframe pair's translation length held near
the frame-to-frame chain's, in that length's standard deviations, robust to a failed one, left out at weight 0; and the
frame-to-frame motion's length standard deviation it is measured in."""

import numpy as np
import pytest
from test_limo_backend import K, _drifting_ground, _keyframes, _landmarks, _perturb, _trajectory

from limo_py.bundle_adjustment import _Problem, bundle_adjust
from limo_py.config import LimoConfig
from limo_py.landmarks import select_landmarks
from limo_py.motion import estimate_motion, project
from limo_py.se3 import pose_matrix


def _relative(poses_cw: np.ndarray) -> np.ndarray:
    """Each keyframe's pose in the previous one's camera (camera k+1 in camera k), as the pipeline's priors are."""
    return np.array([a @ np.linalg.inv(b) for a, b in zip(poses_cw[:-1], poses_cw[1:])])


def _lengths(poses_cw: np.ndarray) -> np.ndarray:
    return np.linalg.norm(_relative(poses_cw)[:, :3, 3], axis=1)


def _window(seed: int, depth_fraction: float):
    rng = np.random.default_rng(seed)
    truth = _trajectory(5)
    points = _landmarks(rng, 200)
    return truth, _keyframes(truth, points, rng, depth_fraction=depth_fraction)


def _config(**changes) -> LimoConfig:
    return LimoConfig().replace(outlier_rejection_quantile=1.0, **{f"ba.{name}": value for name, value in changes.items()})


def test_the_prior_fixes_the_scale_that_landmarks_without_depth_leave_open():
    # Without depth and without eq. 2.6, the window's scale is free: a start 10 % short stays short. The prior (the
    # true frame-to-frame motions) makes every pair metric, not only the newest one.
    truth, keyframes = _window(3, depth_fraction=0.0)
    start = truth.copy()
    start[:, :3, 3] *= 0.9
    config = _config(scale_weight=0.0, motion_prior_weight=0.0)
    landmarks = select_landmarks(keyframes, start, K, config, {})
    without = bundle_adjust(start, landmarks, K, config, motion_priors=_relative(truth))
    assert np.all(np.abs(_lengths(without.poses_cw) / _lengths(truth) - 0.9) < 0.01)
    result = bundle_adjust(start, landmarks, K, _config(scale_weight=0.0), motion_priors=_relative(truth))
    assert np.all(np.abs(_lengths(result.poses_cw) / _lengths(truth) - 1.0) < 0.005)


def test_the_pull_grows_with_the_weight_and_shrinks_with_the_standard_deviation():
    # Priors 3 % longer than the truth, against landmarks with depth.
    truth, keyframes = _window(4, depth_fraction=0.6)
    priors = _relative(truth)
    priors[:, :3, 3] *= 1.03
    landmarks = select_landmarks(keyframes, truth, K, _config(), {})

    def ratio(weight: float, sigma_fraction: float) -> float:
        sigmas = sigma_fraction * np.linalg.norm(priors[:, :3, 3], axis=1)
        config = _config(motion_prior_weight=weight, motion_prior_cauchy=1e3)
        result = bundle_adjust(truth, landmarks, K, config, motion_priors=priors, motion_prior_sigmas=sigmas)
        return float(np.mean(_lengths(result.poses_cw) / _lengths(truth)))

    assert ratio(0.0, 0.01) == pytest.approx(1.0, abs=0.002)
    assert ratio(0.0, 0.01) < ratio(1.0, 0.01) < ratio(100.0, 0.01)
    assert ratio(1e4, 0.01) == pytest.approx(1.03, abs=0.002)
    assert ratio(1.0, 0.05) < ratio(1.0, 0.01)


def test_a_failed_frame_to_frame_length_is_outvoted_by_the_landmarks():
    # One prior 20 % too long (a failed frame-to-frame estimate) is 100 standard deviations off: beyond the Cauchy
    # scale the landmarks keep that pair near the truth, while the pull of a 1 % error passes.
    truth, keyframes = _window(5, depth_fraction=0.6)
    landmarks = select_landmarks(keyframes, truth, K, _config(), {})
    for error, tolerance in ((1.2, 0.01), (1.01, 0.02)):
        priors = _relative(truth)
        priors[2, :3, 3] *= error
        result = bundle_adjust(truth, landmarks, K, _config(motion_prior_weight=1.0), motion_priors=priors)
        assert abs(_lengths(result.poses_cw)[2] / _lengths(truth)[2] - 1.0) < tolerance
    assert abs(_lengths(result.poses_cw)[2] / _lengths(truth)[2] - 1.0) > 0.002  # the 1 % one did pull


def test_weight_zero_or_no_priors_is_the_adjustment_without_them():
    truth, keyframes = _window(6, depth_fraction=0.6)
    config = _config(motion_prior_weight=0.0)
    landmarks = select_landmarks(keyframes, truth, K, config, {})
    plain = bundle_adjust(truth, landmarks, K, config)
    priors = _relative(truth)
    priors[:, :3, 3] *= 1.5
    np.testing.assert_array_equal(plain.poses_cw, bundle_adjust(truth, landmarks, K, config, motion_priors=priors).poses_cw)
    np.testing.assert_array_equal(plain.poses_cw, bundle_adjust(truth, landmarks, K, _config()).poses_cw)
    with pytest.raises(ValueError, match="motion priors"):
        bundle_adjust(truth, landmarks, K, _config(), motion_priors=priors[:2])
    with pytest.raises(ValueError, match="one standard deviation per motion prior"):
        bundle_adjust(truth, landmarks, K, _config(), motion_priors=priors, motion_prior_sigmas=np.ones(2))


def test_the_prior_rows_in_the_jacobian_and_the_normal_equations():
    # The scipy solver's sparse Jacobian against finite differences of the residuals, and the Schur solver's normal
    # equations against the dense J^T W J and J^T W r of that Jacobian, with priors away from the start.
    rng = np.random.default_rng(8)
    truth, _, keyframes = _drifting_ground(0.3, rng)
    start = _perturb(truth, rng)
    priors = _relative(_perturb(truth, rng, rotation_deg=0.5, translation_m=0.1))
    config = LimoConfig()
    landmarks = select_landmarks(keyframes, start, K, config, {})
    sigmas = np.full(len(priors), 0.02)
    problem = _Problem(start, landmarks, K, config, np.ones(len(landmarks.obs_keyframe), bool), priors, sigmas)
    x = problem.pack(start, landmarks.positions)
    residuals = problem.residuals(x)
    assert len(residuals) == problem.n_rows + 1 + len(priors)
    jacobian = problem.jacobian(x).toarray()
    n_pose = 6 * (len(start) - 1)
    for column in range(n_pose):
        step = np.zeros(len(x))
        step[column] = 1e-6
        numeric = (problem.residuals(x + step) - problem.residuals(x - step)) / 2e-6
        np.testing.assert_allclose(jacobian[:, column], numeric, rtol=1e-4, atol=1e-4)
    weights = problem.loss(residuals**2)[1]
    normal = problem.normal_equations(x, residuals)
    hessian = jacobian.T @ (weights[:, None] * jacobian)
    gradient = jacobian.T @ (weights * residuals)
    np.testing.assert_allclose(normal.h_pp, hessian[:n_pose, :n_pose], rtol=1e-9, atol=1e-9 * np.abs(hessian).max())
    np.testing.assert_allclose(normal.g_p, gradient[:n_pose], rtol=1e-9, atol=1e-9 * np.abs(gradient).max())


def test_the_frame_to_frame_length_sigma_matches_the_spread_over_noise_draws():
    # 40 noise draws of one PnP-epipolar problem: the reported standard deviation of the translation's length is the
    # spread of the estimated lengths (within 40 %), and it doubles with the pixel noise.
    rng = np.random.default_rng(11)
    truth = pose_matrix(np.array([0.01, -0.02, 0.0, 0.05, -0.02, 1.2]))
    points = np.c_[rng.uniform(-8, 8, 60), rng.uniform(-2, 2, 60), rng.uniform(5, 30, 60)]
    far = np.c_[rng.uniform(-8, 8, 100), rng.uniform(-2, 2, 100), rng.uniform(15, 90, 100)]

    def draw(noise_px: float) -> tuple[float, float]:
        estimate = estimate_motion(
            points,
            project(points @ truth[:3, :3].T + truth[:3, 3], K) + rng.normal(0, noise_px, (60, 2)),
            project(far, K),
            project(far @ truth[:3, :3].T + truth[:3, 3], K) + rng.normal(0, noise_px, (100, 2)),
            K,
            prior=truth,
            reprojection_scale_px=1.6,
            epipolar_scale_px=1.0,
            min_pnp_points=6,
            max_iterations=50,
        )
        return float(np.linalg.norm(estimate.motion[:3, 3])), estimate.length_sigma_m

    low = np.array([draw(0.3) for _ in range(40)])
    high = np.array([draw(0.6) for _ in range(40)])
    assert np.median(low[:, 1]) == pytest.approx(np.std(low[:, 0]), rel=0.4)
    assert np.median(high[:, 1]) / np.median(low[:, 1]) == pytest.approx(2.0, rel=0.15)
