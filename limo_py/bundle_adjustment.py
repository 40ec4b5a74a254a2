"""
Keyframe bundle adjustment (dissertation eq. 2.5-2.7): reprojection, depth and scale costs with per-residual
Cauchy losses and weights, then quantile outlier rejection (drop the observations above the delta quantile) and
a re-solve. Two solvers share the analytic Jacobian: a Schur-complement Levenberg-Marquardt (the default, the
method of Ceres that LIMO used) and ``scipy.optimize.least_squares`` (trf, sparse Jacobian, lsmr).
``benchmarks/limo_synth.py`` compares them: on keyframe windows the trust-region lsmr solver converges far more
slowly (it does not eliminate the landmarks, and its inexact steps crawl along the poorly conditioned pose-landmark
directions), so it is kept as a reference.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.sparse import csr_matrix

from limo_py.config import LimoConfig
from limo_py.landmarks import LandmarkSet
from limo_py.motion import cauchy_loss
from limo_py.se3 import pose_vector, rotation_matrices

#: A free keyframe must keep at least this many observations after outlier rejection for the re-solve.
MIN_OBSERVATIONS_PER_KEYFRAME = 8


@dataclass(frozen=True, kw_only=True)
class BundleResult:
    """
    :param poses_cw: (K, 4, 4) optimised world-to-camera poses (the first one is held fixed)
    :param positions: (L, 3) optimised landmark positions
    :param inliers: (O,) observations kept by the quantile outlier rejection
    :param resolved: whether the re-solve after outlier rejection ran
    :param cost_before: robust cost at the start
    :param cost_after: robust cost at the end
    """

    poses_cw: np.ndarray
    positions: np.ndarray
    inliers: np.ndarray
    resolved: bool
    cost_before: float
    cost_after: float


class _Problem:
    """The residuals of eq. 2.7 over a parameter vector [free poses (6 each), landmarks (3 each)]."""

    def __init__(
        self, poses_cw: np.ndarray, landmarks: LandmarkSet, camera_matrix: np.ndarray, config: LimoConfig, keep: np.ndarray
    ):
        self.k = camera_matrix
        self.fixed = poses_cw[0]
        self.n_free = len(poses_cw) - 1
        self.n_landmarks = len(landmarks.positions)
        self.kf = landmarks.obs_keyframe[keep]
        self.lm = landmarks.obs_landmark[keep]
        self.uv = landmarks.obs_points[keep]
        depths = landmarks.obs_depths[keep]
        self.has_depth = np.isfinite(depths)
        self.depth = depths[self.has_depth]
        # The depth cost depth - m . X: m is the plane's scaled normal (distance to the plane along the ray) or the
        # camera's z axis (the depth at the tracked pixel, which moves with every bit of tracker drift).
        normals = landmarks.obs_plane_normals[keep][self.has_depth]
        on_plane = np.all(np.isfinite(normals), axis=1, keepdims=True) & config.ba_depth_to_plane
        self.depth_normal = np.where(on_plane, normals, np.array([0.0, 0.0, 1.0]))
        weights = landmarks.weights[self.lm]
        n_obs, n_depth = len(self.kf), int(self.has_depth.sum())
        # Scale term between the last two poses, with s its value before optimisation (eq. 2.6).
        self.scale_target = float(np.linalg.norm(_relative_translation(poses_cw[-2], poses_cw[-1])))
        self.scales = np.concatenate(
            [np.full(2 * n_obs, config.ba_reprojection_cauchy_px), np.full(n_depth, config.ba_depth_cauchy_m), [1e6]]
        )
        self.weights = np.concatenate(
            [
                np.repeat(config.ba_reprojection_weight * weights, 2),
                config.ba_depth_weight * weights[self.has_depth],
                [config.ba_scale_weight],
            ]
        )

    def pack(self, poses_cw: np.ndarray, positions: np.ndarray) -> np.ndarray:
        return np.concatenate([np.concatenate([pose_vector(p) for p in poses_cw[1:]]), positions.ravel()])

    def unpack(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        vectors = x[: 6 * self.n_free].reshape(-1, 6)
        poses = np.tile(np.eye(4), (self.n_free + 1, 1, 1))
        poses[0] = self.fixed
        poses[1:, :3, :3] = rotation_matrices(vectors[:, :3])
        poses[1:, :3, 3] = vectors[:, 3:]
        return poses, x[6 * self.n_free :].reshape(-1, 3)

    def residuals(self, x: np.ndarray) -> np.ndarray:
        poses, positions = self.unpack(x)
        camera = np.einsum("nij,nj->ni", poses[self.kf, :3, :3], positions[self.lm]) + poses[self.kf, :3, 3]
        z = np.maximum(camera[:, 2], 1e-2)
        projected = np.stack(
            [self.k[0, 0] * camera[:, 0] / z + self.k[0, 2], self.k[1, 1] * camera[:, 1] / z + self.k[1, 2]], axis=1
        )
        reprojection = (projected - self.uv).ravel()
        depth = self.depth - np.einsum("ni,ni->n", self.depth_normal, camera[self.has_depth])
        scale = np.linalg.norm(_relative_translation(poses[-2], poses[-1])) - self.scale_target
        return np.concatenate([reprojection, depth, [scale]])

    def _scale_residuals(self, segments: np.ndarray) -> np.ndarray:
        """Scale residuals for a batch of parameter vectors of the last one or two free poses, (B, 6 or 12)."""
        vectors = segments.reshape(len(segments), -1, 6)
        batch, free = vectors.shape[:2]
        poses = np.tile(np.eye(4), (batch, 2, 1, 1))
        poses[:, 0] = self.fixed  # overwritten below when both poses are free
        poses[:, 2 - free :, :3, :3] = rotation_matrices(vectors[:, :, :3].reshape(-1, 3)).reshape(batch, free, 3, 3)
        poses[:, 2 - free :, :3, 3] = vectors[:, :, 3:]
        # Camera centres c = -R^T t; the relative translation's length is the distance between them.
        centres = -np.einsum("bkji,bkj->bki", poses[:, :, :3, :3], poses[:, :, :3, 3])
        return np.linalg.norm(centres[:, 1] - centres[:, 0], axis=1) - self.scale_target

    def blocks(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """
        The Jacobian in block form: every row but the last (the scale term) depends on one pose and one landmark.

        :return: per observation row its pose block (R, 6), landmark block (R, 3), free-pose index (-1 for the
            fixed pose) and landmark index, then the scale row's gradient and its first column
        """
        poses, positions = self.unpack(x)
        rotvecs = x[: 6 * self.n_free].reshape(-1, 6)[:, :3]
        rotation = poses[self.kf, :3, :3]
        rotated = np.einsum("nij,nj->ni", rotation, positions[self.lm])
        camera = rotated + poses[self.kf, :3, 3]
        z = np.maximum(camera[:, 2], 1e-2)
        fx, fy = self.k[0, 0], self.k[1, 1]
        n_obs = len(self.kf)
        # d(u, v) / d(camera point), (O, 2, 3).
        d_proj = np.zeros((n_obs, 2, 3))
        d_proj[:, 0, 0] = fx / z
        d_proj[:, 0, 2] = -fx * camera[:, 0] / z**2
        d_proj[:, 1, 1] = fy / z
        d_proj[:, 1, 2] = -fy * camera[:, 1] / z**2
        # d(camera point) / d(rotation vector) = -[R X]x J_l(r); d / d(translation) = I; d / d(landmark) = R.
        left = np.tile(np.eye(3), (self.n_free + 1, 1, 1))
        left[1:] = _left_jacobians(rotvecs)
        d_rot = -np.einsum("nij,njk->nik", _skews(rotated), left[self.kf])
        d_pose = np.concatenate([d_rot, np.tile(np.eye(3), (n_obs, 1, 1))], axis=2)  # (O, 3, 6)
        d_depth_pose = -np.einsum("ni,nij->nj", self.depth_normal, d_pose[self.has_depth])
        d_depth_landmark = -np.einsum("ni,nij->nj", self.depth_normal, rotation[self.has_depth])
        pose_block = np.concatenate([np.einsum("nij,njk->nik", d_proj, d_pose).reshape(-1, 6), d_depth_pose], axis=0)
        landmark_block = np.concatenate([np.einsum("nij,njk->nik", d_proj, rotation).reshape(-1, 3), d_depth_landmark], axis=0)
        row_pose = np.concatenate([np.repeat(self.kf - 1, 2), self.kf[self.has_depth] - 1])
        row_landmark = np.concatenate([np.repeat(self.lm, 2), self.lm[self.has_depth]])
        first_col = 6 * max(self.n_free - 2, 0)
        segment = x[first_col : 6 * self.n_free]
        steps = np.eye(len(segment)) * 1e-6
        scale_gradient = (self._scale_residuals(segment + steps) - self._scale_residuals(segment - steps)) / 2e-6
        return pose_block, landmark_block, row_pose, row_landmark, scale_gradient, first_col

    def jacobian(self, x: np.ndarray) -> csr_matrix:
        """:return: the analytic Jacobian as a sparse matrix (for scipy's least_squares)"""
        pose_block, landmark_block, row_pose, row_landmark, scale_gradient, first_col = self.blocks(x)
        rows_n = len(row_pose)
        free = row_pose >= 0
        rows = [np.repeat(np.nonzero(free)[0], 6), np.repeat(np.arange(rows_n), 3), np.full(len(scale_gradient), rows_n)]
        cols = [
            (6 * row_pose[free, None] + np.arange(6)).ravel(),
            (6 * self.n_free + 3 * row_landmark[:, None] + np.arange(3)).ravel(),
            first_col + np.arange(len(scale_gradient)),
        ]
        values = [pose_block[free].ravel(), landmark_block.ravel(), scale_gradient]
        shape = (rows_n + 1, 6 * self.n_free + 3 * self.n_landmarks)
        return csr_matrix((np.concatenate(values), (np.concatenate(rows), np.concatenate(cols))), shape=shape)

    def robust_cost(self, x: np.ndarray) -> float:
        """:return: 0.5 * sum of the weighted Cauchy costs (scipy's cost convention)"""
        return float(0.5 * np.sum(cauchy_loss(self.scales, self.weights)(self.residuals(x) ** 2)[0]))

    def solve(self, x0: np.ndarray, max_iterations: int, solver: str) -> tuple[np.ndarray, float]:
        """
        :param x0: start
        :param max_iterations: iterations (Schur LM) or function evaluations (scipy)
        :param solver: ``schur`` or ``scipy``
        :return: the solution and its robust cost
        """
        if solver == "scipy":
            result = least_squares(
                self.residuals,
                x0,
                jac=self.jacobian,
                loss=cauchy_loss(self.scales, self.weights),
                method="trf",
                x_scale="jac",
                max_nfev=max_iterations,
                tr_solver="lsmr",
            )
            return result.x, float(result.cost)
        return self._schur_levenberg_marquardt(x0, max_iterations)

    def _schur_levenberg_marquardt(self, x: np.ndarray, max_iterations: int) -> tuple[np.ndarray, float]:
        """
        Levenberg-Marquardt on the iteratively reweighted (Cauchy) normal equations, eliminating the landmarks
        with the Schur complement, as Ceres does for LIMO: the reduced system is only 6 x (keyframes - 1) wide.
        """
        n_pose, n_lm = 6 * self.n_free, self.n_landmarks
        cost = self.robust_cost(x)
        damping = 1e-4
        for _ in range(max_iterations):
            residuals = self.residuals(x)
            pose_block, landmark_block, row_pose, row_landmark, scale_gradient, first_col = self.blocks(x)
            # IRLS weights rho'(r^2) of the Cauchy losses: the normal equations of the robust problem.
            irls = cauchy_loss(self.scales, self.weights)(residuals**2)[1]
            w_obs, r_obs, w_scale, r_scale = irls[:-1], residuals[:-1], irls[-1], residuals[-1]
            free = row_pose >= 0
            fp = row_pose[free]
            wp = pose_block[free] * w_obs[free, None]
            h_pp = np.zeros((self.n_free, 6, 6))
            np.add.at(h_pp, fp, np.einsum("ni,nj->nij", wp, pose_block[free]))
            h_ll = np.zeros((n_lm, 3, 3))
            np.add.at(h_ll, row_landmark, np.einsum("ni,nj->nij", landmark_block * w_obs[:, None], landmark_block))
            g_p = np.zeros((self.n_free, 6))
            np.add.at(g_p, fp, wp * r_obs[free, None])
            g_l = np.zeros((n_lm, 3))
            np.add.at(g_l, row_landmark, landmark_block * (w_obs * r_obs)[:, None])
            # Pose-landmark coupling E (poses x landmarks x 6 x 3), dense: the window has few poses.
            coupling = np.zeros((self.n_free, n_lm, 6, 3))
            np.add.at(coupling, (fp, row_landmark[free]), np.einsum("ni,nj->nij", wp, landmark_block[free]))
            hessian_pp = np.zeros((n_pose, n_pose))
            for k in range(self.n_free):
                hessian_pp[6 * k : 6 * k + 6, 6 * k : 6 * k + 6] = h_pp[k]
            cols = slice(first_col, n_pose)
            hessian_pp[cols, cols] += w_scale * np.outer(scale_gradient, scale_gradient)
            gradient_p = g_p.ravel()
            gradient_p[cols] += w_scale * scale_gradient * r_scale
            e = coupling.transpose(0, 2, 1, 3).reshape(n_pose, n_lm, 3)
            while True:
                h_ll_damped = h_ll + damping * (np.einsum("nii->ni", h_ll)[:, :, None] * np.eye(3) + 1e-9 * np.eye(3))
                h_ll_inv = np.linalg.inv(h_ll_damped)
                e_hinv = np.einsum("pli,lij->plj", e, h_ll_inv)
                reduced = hessian_pp + damping * np.diag(np.diag(hessian_pp) + 1e-9)
                reduced -= np.einsum("plj,qlj->pq", e_hinv, e)
                rhs = -gradient_p + np.einsum("plj,lj->p", e_hinv, g_l)
                try:
                    delta_p = np.linalg.solve(reduced, rhs)
                except np.linalg.LinAlgError:
                    delta_p = np.linalg.lstsq(reduced, rhs, rcond=None)[0]
                delta_l = np.einsum("lij,lj->li", h_ll_inv, -g_l - np.einsum("plj,p->lj", e, delta_p))
                candidate = x + np.concatenate([delta_p, delta_l.ravel()])
                new_cost = self.robust_cost(candidate)
                if np.isfinite(new_cost) and new_cost < cost:
                    break
                damping *= 4.0
                if damping > 1e8:
                    return x, cost
            converged = cost - new_cost < 1e-7 * cost
            x, cost = candidate, new_cost
            damping = max(damping / 3.0, 1e-7)
            if converged:
                break
        return x, cost


def _skews(v: np.ndarray) -> np.ndarray:
    out = np.zeros((len(v), 3, 3))
    out[:, 0, 1], out[:, 0, 2], out[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    out[:, 1, 0], out[:, 2, 0], out[:, 2, 1] = v[:, 2], -v[:, 1], v[:, 0]
    return out


def _left_jacobians(rotvecs: np.ndarray) -> np.ndarray:
    """SO(3) left Jacobians J_l(r) = I + (1 - cos t) / t^2 [r]x + (t - sin t) / t^3 [r]x^2, so that
    d(R(r) y) / dr = -[R(r) y]x J_l(r)."""
    theta = np.linalg.norm(rotvecs, axis=1)
    small = theta < 1e-6
    t = np.where(small, 1.0, theta)
    a = np.where(small, 0.5, (1.0 - np.cos(t)) / t**2)
    b = np.where(small, 1.0 / 6.0, (t - np.sin(t)) / t**3)
    k = _skews(rotvecs)
    return np.eye(3) + a[:, None, None] * k + b[:, None, None] * (k @ k)


def _relative_translation(pose_a_cw: np.ndarray, pose_b_cw: np.ndarray) -> np.ndarray:
    """Translation of camera b relative to camera a (inv(P_a) P_b in camera-to-world terms)."""
    return (pose_a_cw @ np.linalg.inv(pose_b_cw))[:3, 3]


def reprojection_errors(
    poses_cw: np.ndarray, positions: np.ndarray, landmarks: LandmarkSet, camera_matrix: np.ndarray
) -> np.ndarray:
    """
    :param poses_cw: (K, 4, 4) world-to-camera poses
    :param positions: (L, 3) landmark positions
    :param landmarks: the observations
    :param camera_matrix: 3x3 intrinsics
    :return: (O,) reprojection error norms in pixels (inf behind the camera)
    """
    camera = np.einsum("nij,nj->ni", poses_cw[landmarks.obs_keyframe, :3, :3], positions[landmarks.obs_landmark])
    camera += poses_cw[landmarks.obs_keyframe, :3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = camera[:, :2] / camera[:, 2:3] * np.diag(camera_matrix)[:2] + camera_matrix[:2, 2]
    error = np.linalg.norm(uv - landmarks.obs_points, axis=1)
    return np.where(camera[:, 2] > 1e-2, error, np.inf)


def bundle_adjust(poses_cw: np.ndarray, landmarks: LandmarkSet, camera_matrix: np.ndarray, config: LimoConfig) -> BundleResult:
    """
    Optimise keyframe poses (all but the first) and landmark positions, reject the observations whose
    reprojection error lies above the ``outlier_rejection_quantile`` quantile, and re-solve.

    :param poses_cw: (K, 4, 4) world-to-camera poses of the window, oldest first
    :param landmarks: landmarks and observations from :func:`limo_py.landmarks.select_landmarks`
    :param camera_matrix: 3x3 intrinsics
    :param config: costs, losses, weights, quantile and iteration limits
    :return: the optimised window
    """
    if len(poses_cw) < 2:
        raise ValueError(f"the window has {len(poses_cw)} keyframe(s); bundle adjustment needs at least 2")
    all_obs = np.ones(len(landmarks.obs_keyframe), dtype=bool)
    problem = _Problem(poses_cw, landmarks, camera_matrix, config, all_obs)
    x0 = problem.pack(poses_cw, landmarks.positions)
    cost_before = problem.robust_cost(x0)
    first_x, first_cost = problem.solve(x0, config.ba_max_iterations, config.ba_solver)
    poses, positions = problem.unpack(first_x)

    errors = reprojection_errors(poses, positions, landmarks, camera_matrix)
    threshold = (
        np.quantile(errors[np.isfinite(errors)], config.outlier_rejection_quantile) if np.isfinite(errors).any() else np.inf
    )
    inliers = errors <= threshold
    per_keyframe = np.bincount(landmarks.obs_keyframe[inliers], minlength=len(poses_cw))
    if inliers.all() or np.any(per_keyframe[1:] < MIN_OBSERVATIONS_PER_KEYFRAME):
        # Nothing to reject, or too little would be left to constrain every pose: keep the first solve.
        return BundleResult(
            poses_cw=poses,
            positions=positions,
            inliers=all_obs,
            resolved=False,
            cost_before=cost_before,
            cost_after=first_cost,
        )
    second_problem = _Problem(poses_cw, landmarks, camera_matrix, config, inliers)
    second_x, second_cost = second_problem.solve(first_x, config.ba_max_iterations, config.ba_solver)
    poses, positions = second_problem.unpack(second_x)
    return BundleResult(
        poses_cw=poses,
        positions=positions,
        inliers=inliers,
        resolved=True,
        cost_before=cost_before,
        cost_after=second_cost,
    )
