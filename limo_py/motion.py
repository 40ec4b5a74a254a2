"""
Frame-to-frame motion (dissertation eq. 2.1-2.4): PnP reprojection residuals on features with depth plus
epipolar residuals on features without, each Cauchy-robustified with its own outlier scale.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import least_squares

from limo_py.se3 import homogeneous, left_jacobians, pose_matrix, pose_vector, rotation_matrices, skew, skews

#: Weight (per metre) of the scale prior used when too few features have depth to fix the scale.
SCALE_PRIOR_WEIGHT = 100.0


def cauchy_loss(scales: np.ndarray, weights: np.ndarray | None = None):
    """
    A per-residual Cauchy loss ``w a^2 log(1 + r^2 / a^2)`` for ``scipy.optimize.least_squares``, so that
    groups of residuals keep their own outlier thresholds a (and weights w) in one problem.

    :param scales: (m,) outlier scale a per residual
    :param weights: (m,) weight per residual (1 by default)
    :return: the loss callable (z = r^2 to the rows rho, rho', rho'')
    """
    a2 = np.asarray(scales, dtype=np.float64) ** 2
    w = np.ones_like(a2) if weights is None else np.asarray(weights, dtype=np.float64)

    def loss(z: np.ndarray) -> np.ndarray:
        t = 1.0 + z / a2
        return np.stack([w * a2 * np.log1p(z / a2), w / t, -w / (a2 * t**2)])

    return loss


def project(points: np.ndarray, camera_matrix: np.ndarray) -> np.ndarray:
    """
    :param points: (N, 3) camera-frame points
    :param camera_matrix: 3x3 intrinsics
    :return: (N, 2) pixel positions (points behind the camera are clamped to 1 cm depth)
    """
    z = np.maximum(points[:, 2], 1e-2)
    return np.stack(
        [
            camera_matrix[0, 0] * points[:, 0] / z + camera_matrix[0, 2],
            camera_matrix[1, 1] * points[:, 1] / z + camera_matrix[1, 2],
        ],
        axis=1,
    )


def pnp_jacobian(x: np.ndarray, points: np.ndarray, camera_matrix: np.ndarray) -> np.ndarray:
    """
    The derivatives of the reprojection residuals ``project(R(r) X + t) - observed`` with respect to (r, t):
    d(R(r) X) / dr = -[R(r) X]x J_l(r), d / dt = I.

    :param x: (6,) rotation vector and translation
    :param points: (N, 3) points in the previous camera frame
    :param camera_matrix: 3x3 intrinsics
    :return: (2 N, 6) the rows in the order of the residuals (u and v of each point)
    """
    rotated = points @ rotation_matrices(x[None, :3])[0].T
    camera = rotated + x[3:]
    clamped = camera[:, 2] < 1e-2  # project() holds such points at 1 cm, where they do not move with z
    z = np.maximum(camera[:, 2], 1e-2)
    d_proj = np.zeros((len(points), 2, 3))
    d_proj[:, 0, 0] = camera_matrix[0, 0] / z
    d_proj[:, 1, 1] = camera_matrix[1, 1] / z
    d_proj[:, 0, 2] = np.where(clamped, 0.0, -camera_matrix[0, 0] * camera[:, 0] / z**2)
    d_proj[:, 1, 2] = np.where(clamped, 0.0, -camera_matrix[1, 1] * camera[:, 1] / z**2)
    d_pose = np.empty((len(points), 3, 6))
    d_pose[:, :, :3] = -skews(rotated) @ left_jacobians(x[None, :3])[0]
    d_pose[:, :, 3:] = np.eye(3)
    return np.matmul(d_proj, d_pose).reshape(-1, 6)


def sampson_distances(
    rotation: np.ndarray, translation: np.ndarray, x1: np.ndarray, x2: np.ndarray, k_inv: np.ndarray
) -> np.ndarray:
    """
    First-order geometric (Sampson) distance to the epipolar constraint ``x2^T F x1 = 0`` in pixels: the
    algebraic epipolar error of eq. 2.3 normalised so that it is measured in pixels like the PnP residuals.

    :param rotation: 3x3 rotation from frame 1 to frame 2
    :param translation: translation from frame 1 to frame 2 (only its direction matters)
    :param x1: (M, 2) pixels in frame 1
    :param x2: (M, 2) pixels in frame 2
    :param k_inv: inverse intrinsics
    :return: (M,) signed distances
    """
    fundamental = k_inv.T @ skew(translation) @ rotation @ k_inv
    h1 = homogeneous(x1)
    h2 = homogeneous(x2)
    f_x1 = h1 @ fundamental.T
    ft_x2 = h2 @ fundamental
    algebraic = np.einsum("ij,ij->i", h2, f_x1)
    norm = np.sqrt(f_x1[:, 0] ** 2 + f_x1[:, 1] ** 2 + ft_x2[:, 0] ** 2 + ft_x2[:, 1] ** 2)
    return algebraic / np.maximum(norm, 1e-12)


def sampson_jacobian(
    rotvec: np.ndarray, translation: np.ndarray, x1: np.ndarray, x2: np.ndarray, k_inv: np.ndarray
) -> np.ndarray:
    """
    The derivatives of :func:`sampson_distances` with respect to the motion's rotation vector and translation.
    With y = K^-1 [x, 1], E = [t]x R, A the first two rows of K^-T, a = y2^T E y1 and
    N = sqrt(|A E y1|^2 + |A E^T y2|^2), the distance is a / N and its gradient with respect to E is
    (y2 y1^T - a / N^2 ((A^T A E y1) y1^T + y2 (A^T A E^T y2)^T)) / N; dE/dt_k = [e_k]x R and, as
    d R = [J_l(r) dr]x R, dE/dr_k = [t]x [J_l(r) e_k]x R.

    :param rotvec: rotation vector from frame 1 to frame 2
    :param translation: translation from frame 1 to frame 2
    :param x1: (M, 2) pixels in frame 1
    :param x2: (M, 2) pixels in frame 2
    :param k_inv: inverse intrinsics
    :return: (M, 6) derivatives by rotation vector and translation
    """
    rotation = rotation_matrices(rotvec[None])[0]
    essential = skew(translation) @ rotation
    y1 = homogeneous(x1) @ k_inv.T
    y2 = homogeneous(x2) @ k_inv.T
    a2 = k_inv.T[:2]
    e_y1, et_y2 = y1 @ essential.T, y2 @ essential
    u, v = e_y1 @ a2.T, et_y2 @ a2.T
    algebraic = np.einsum("ij,ij->i", y2, e_y1)
    norm = np.sqrt(np.sum(u**2, axis=1) + np.sum(v**2, axis=1))
    safe = np.maximum(norm, 1e-12)
    au, av = u @ a2, v @ a2  # A^T A E y1 and A^T A E^T y2
    gradient = y2[:, :, None] * y1[:, None, :] - (algebraic / safe**2)[:, None, None] * (
        au[:, :, None] * y1[:, None, :] + y2[:, :, None] * av[:, None, :]
    )
    gradient /= safe[:, None, None]
    gradient[norm < 1e-12] = 0.0
    left = left_jacobians(rotvec[None])[0]
    d_essential = np.concatenate([skew(translation) @ skews(left.T) @ rotation, skews(np.eye(3)) @ rotation])
    return gradient.reshape(len(x1), 9) @ d_essential.reshape(6, 9).T


@dataclass(frozen=True, kw_only=True)
class MotionEstimate:
    """
    :param motion: 4x4 transform from the previous camera frame to the current one
    :param pnp_inliers: (N,) features with depth whose reprojection error is below 3 Cauchy scales
    :param epipolar_inliers: (M,) features without depth whose epipolar error is below 3 Cauchy scales
    :param length_sigma_m: standard deviation of the translation's length from the Gauss-Newton covariance of the
        robust problem at the solution, (J^T J)^-1 scaled by the residuals' robust variance (inf where the problem
        has fewer residuals than unknowns or a singular J^T J)
    """

    motion: np.ndarray
    pnp_inliers: np.ndarray
    epipolar_inliers: np.ndarray
    length_sigma_m: float = float("inf")


def estimate_motion(
    points_3d: np.ndarray,
    observed: np.ndarray,
    previous_2d: np.ndarray,
    current_2d: np.ndarray,
    camera_matrix: np.ndarray,
    *,
    prior: np.ndarray,
    reprojection_scale_px: float,
    epipolar_scale_px: float,
    min_pnp_points: int,
    max_iterations: int,
) -> MotionEstimate:
    """
    :param points_3d: (N, 3) features with depth, in the previous camera frame
    :param observed: (N, 2) their pixels in the current frame
    :param previous_2d: (M, 2) pixels of features without depth in the previous frame
    :param current_2d: (M, 2) their pixels in the current frame
    :param camera_matrix: 3x3 intrinsics
    :param prior: 4x4 motion guess (the previous frame's motion: constant velocity)
    :param reprojection_scale_px: Cauchy scale of the reprojection residuals
    :param epipolar_scale_px: Cauchy scale of the epipolar residuals
    :param min_pnp_points: fewest features with depth to fix the scale (below, the prior's scale is kept)
    :param max_iterations: function evaluations of the solver (the analytic Jacobian costs none)
    :return: the motion and its inliers
    """
    k_inv = np.linalg.inv(camera_matrix)
    n, m = len(points_3d), len(previous_2d)
    start = prior
    if n >= max(min_pnp_points, 6):
        ok, rvec, tvec, _ = cv2.solvePnPRansac(
            points_3d, observed, camera_matrix, None, iterationsCount=100, reprojectionError=2.0, flags=cv2.SOLVEPNP_EPNP
        )
        if ok and np.all(np.isfinite(tvec)):
            candidate = np.eye(4)
            candidate[:3, :3] = cv2.Rodrigues(rvec)[0]
            candidate[:3, 3] = tvec.ravel()
            start = min(
                (prior, candidate),
                key=lambda pose: _robust_pnp_cost(pose, points_3d, observed, camera_matrix, reprojection_scale_px),
            )
    use_scale_prior = n < min_pnp_points
    prior_length = float(np.linalg.norm(prior[:3, 3]))

    def residuals(x: np.ndarray) -> np.ndarray:
        rotation = rotation_matrices(x[None, :3])[0]
        parts = []
        if n:
            parts.append((project(points_3d @ rotation.T + x[3:], camera_matrix) - observed).ravel())
        if m:
            parts.append(sampson_distances(rotation, x[3:], previous_2d, current_2d, k_inv))
        if use_scale_prior:
            parts.append([SCALE_PRIOR_WEIGHT * (np.linalg.norm(x[3:]) - prior_length)])
        return np.concatenate(parts) if parts else np.zeros(1)

    def jacobian(x: np.ndarray) -> np.ndarray:
        parts = []
        if n:
            parts.append(pnp_jacobian(x, points_3d, camera_matrix))
        if m:
            parts.append(sampson_jacobian(x[:3], x[3:], previous_2d, current_2d, k_inv))
        if use_scale_prior:
            parts.append(np.r_[0.0, 0.0, 0.0, SCALE_PRIOR_WEIGHT * x[3:] / max(float(np.linalg.norm(x[3:])), 1e-12)][None])
        return np.concatenate(parts)

    scales = np.concatenate(
        [np.full(2 * n, reprojection_scale_px), np.full(m, epipolar_scale_px), np.full(int(use_scale_prior), 1e6)]
    )
    if len(scales) < 6:
        return MotionEstimate(motion=prior.copy(), pnp_inliers=np.zeros(n, bool), epipolar_inliers=np.zeros(m, bool))
    solution = least_squares(
        residuals,
        pose_vector(start),
        jac=jacobian,
        loss=cauchy_loss(scales),
        method="trf",
        max_nfev=max_iterations,
        x_scale=1.0,
    )
    motion = pose_matrix(solution.x)
    final = solution.fun
    reprojection = np.linalg.norm(final[: 2 * n].reshape(-1, 2), axis=1) if n else np.zeros(0)
    epipolar = np.abs(final[2 * n : 2 * n + m])
    return MotionEstimate(
        motion=motion,
        pnp_inliers=reprojection < 3.0 * reprojection_scale_px,
        epipolar_inliers=epipolar < 3.0 * epipolar_scale_px,
        length_sigma_m=_length_sigma(solution.jac, 2.0 * float(solution.cost), solution.x[3:]),
    )


def _length_sigma(jacobian: np.ndarray, robust_sum: float, translation: np.ndarray) -> float:
    """
    :param jacobian: (m, 6) the loss-scaled Jacobian at the solution (J^T J approximates the robust cost's Hessian)
    :param robust_sum: the robust sum of squares at the solution (twice scipy's cost)
    :param translation: (3,) the solution's translation
    :return: the standard deviation of the translation's length, from (J^T J)^-1 times robust_sum / (m - 6)
    """
    jacobian = np.asarray(jacobian)
    length = float(np.linalg.norm(translation))
    if len(jacobian) <= 6 or length < 1e-9:
        return float("inf")
    try:
        covariance = np.linalg.inv(jacobian.T @ jacobian)[3:, 3:] * robust_sum / (len(jacobian) - 6)
    except np.linalg.LinAlgError:
        return float("inf")
    direction = translation / length
    return float(np.sqrt(max(float(direction @ covariance @ direction), 0.0)))


def _robust_pnp_cost(
    pose: np.ndarray, points: np.ndarray, observed: np.ndarray, camera_matrix: np.ndarray, scale: float
) -> float:
    error = np.linalg.norm(project(points @ pose[:3, :3].T + pose[:3, 3], camera_matrix) - observed, axis=1)
    return float(np.sum(np.log1p((error / scale) ** 2)))
