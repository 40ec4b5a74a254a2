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
from limo_py.se3 import left_jacobians, pose_vector, rotation_matrices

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


@dataclass(frozen=True)
class _Normal:
    """
    The damping-independent parts of the Gauss-Newton normal equations (IRLS-weighted), in block form.

    :param h_pp: (P, P) pose block, P = 6 x free poses, with the scale term
    :param h_ll: (L, 3, 3) per-landmark blocks
    :param e: (L, P, 3) pose-landmark coupling, per landmark (dense in the poses: the window has few)
    :param g_p: (P,) pose gradient J^T W r
    :param g_l: (L, 3) landmark gradient
    """

    h_pp: np.ndarray
    h_ll: np.ndarray
    e: np.ndarray
    g_p: np.ndarray
    g_l: np.ndarray


class _Problem:
    """The residuals of eq. 2.7 over a parameter vector [free poses (6 each), landmarks (3 each)], with the motion prior
    on the translation length between consecutive keyframes when ``motion_priors`` are given."""

    def __init__(
        self,
        poses_cw: np.ndarray,
        landmarks: LandmarkSet,
        camera_matrix: np.ndarray,
        config: LimoConfig,
        keep: np.ndarray,
        motion_priors: np.ndarray | None = None,
        motion_prior_sigmas: np.ndarray | None = None,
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
        on_plane = np.all(np.isfinite(normals), axis=1, keepdims=True) & config.ba.depth_to_plane
        self.depth_normal = np.where(on_plane, normals, np.array([0.0, 0.0, 1.0]))
        weights = landmarks.weights[self.lm]
        n_obs, n_depth = len(self.kf), int(self.has_depth.sum())
        # Scale term between the last two poses, with s its value before optimisation (eq. 2.6).
        self.scale_target = float(np.linalg.norm(_relative_translation(poses_cw[-2], poses_cw[-1])))
        # Motion prior: each keyframe pair's translation length against the frame-to-frame chain's, in the chain's
        # standard deviations (floored at a fraction of the length).
        use_prior = motion_priors is not None and config.ba.motion_prior_weight > 0
        priors = motion_priors if use_prior and motion_priors is not None else np.zeros((0, 4, 4))
        self.prior_lengths = np.linalg.norm(priors[:, :3, 3], axis=1)
        floor = config.ba.motion_prior_min_sigma * np.maximum(self.prior_lengths, 0.1)
        sigmas = np.zeros(len(priors)) if motion_prior_sigmas is None else np.asarray(motion_prior_sigmas, dtype=float)
        self.prior_sigma = np.maximum(sigmas[: len(priors)], floor)
        n_prior = len(self.prior_sigma)
        self.n_rows = 2 * n_obs + n_depth
        self.scales = np.concatenate(
            [
                np.full(2 * n_obs, config.ba.reprojection_cauchy_px),
                np.full(n_depth, config.ba.depth_cauchy_m),
                [1e6],
                np.full(n_prior, config.ba.motion_prior_cauchy),
            ]
        )
        self.weights = np.concatenate(
            [
                np.repeat(config.ba.reprojection_weight * weights, 2),
                config.ba.depth_weight * weights[self.has_depth],
                [config.ba.scale_weight],
                np.full(n_prior, config.ba.motion_prior_weight),
            ]
        )
        self.loss = cauchy_loss(self.scales, self.weights)
        self._rows_of_keyframe = [np.flatnonzero(self.kf == k) for k in range(self.n_free + 1)]
        # The Jacobian's rows: u and v of each observation, then the depth rows; each depends on one keyframe and one
        # landmark. These index arrays do not change while the problem is solved.
        self._row_kf = np.concatenate([np.repeat(self.kf, 2), self.kf[self.has_depth]])
        self._row_lm = np.concatenate([np.repeat(self.lm, 2), self.lm[self.has_depth]])
        self._row_sets = [np.flatnonzero(self._row_kf == k) for k in range(self.n_free + 1)]
        free = self._row_kf > 0
        self._free_rows = np.flatnonzero(free)
        self._coupling_slot = self._row_lm[free] * self.n_free + self._row_kf[free] - 1

    def pack(self, poses_cw: np.ndarray, positions: np.ndarray) -> np.ndarray:
        return np.concatenate([np.concatenate([pose_vector(p) for p in poses_cw[1:]]), positions.ravel()])

    def unpack(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        vectors = x[: 6 * self.n_free].reshape(-1, 6)
        poses = np.tile(np.eye(4), (self.n_free + 1, 1, 1))
        poses[0] = self.fixed
        poses[1:, :3, :3] = rotation_matrices(vectors[:, :3])
        poses[1:, :3, 3] = vectors[:, 3:]
        return poses, x[6 * self.n_free :].reshape(-1, 3)

    def _camera_points(self, poses: np.ndarray, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:return: each observation's landmark rotated into its keyframe (O, 3), and in camera coordinates (O, 3)"""
        rotated = np.empty((len(self.kf), 3))
        for k, rows in enumerate(self._rows_of_keyframe):  # one matrix product per keyframe
            rotated[rows] = positions[self.lm[rows]] @ poses[k, :3, :3].T
        return rotated, rotated + poses[self.kf, :3, 3]

    def residuals(self, x: np.ndarray) -> np.ndarray:
        poses, positions = self.unpack(x)
        camera = self._camera_points(poses, positions)[1]
        z = np.maximum(camera[:, 2], 1e-2)
        projected = np.stack(
            [self.k[0, 0] * camera[:, 0] / z + self.k[0, 2], self.k[1, 1] * camera[:, 1] / z + self.k[1, 2]], axis=1
        )
        reprojection = (projected - self.uv).ravel()
        depth = self.depth - np.einsum("ni,ni->n", self.depth_normal, camera[self.has_depth])
        scale = np.linalg.norm(_relative_translation(poses[-2], poses[-1])) - self.scale_target
        return np.concatenate([reprojection, depth, [scale], self._prior_residuals(x[: 6 * self.n_free])])

    def _prior_residuals(self, pose_params: np.ndarray) -> np.ndarray:
        """
        :param pose_params: (6 free poses,) or a batch (B, 6 free poses) of the free poses' parameters
        :return: (K - 1,) or (B, K - 1): each consecutive pair's translation length minus its prior's, in standard
            deviations; empty without priors
        """
        batch = np.atleast_2d(pose_params)
        residuals = np.zeros((len(batch), 0))
        if len(self.prior_lengths):
            vectors = batch.reshape(len(batch), self.n_free, 6)
            rotations = rotation_matrices(vectors[:, :, :3].reshape(-1, 3)).reshape(len(batch), self.n_free, 3, 3)
            # Camera centres -R^T t; the first pose is fixed. A pair's translation length is its centres' distance.
            centres = np.empty((len(batch), self.n_free + 1, 3))
            centres[:, 0] = -self.fixed[:3, :3].T @ self.fixed[:3, 3]
            centres[:, 1:] = -np.einsum("bkji,bkj->bki", rotations, vectors[:, :, 3:])
            lengths = np.linalg.norm(np.diff(centres, axis=1), axis=2)
            residuals = (lengths - self.prior_lengths) / self.prior_sigma
        return residuals[0] if pose_params.ndim == 1 else residuals

    def prior_jacobian(self, x: np.ndarray) -> np.ndarray:
        """:return: (6 (K - 1), 6 free poses) the motion prior's derivatives by the free poses (central differences,
        one batch)"""
        segment = x[: 6 * self.n_free]
        steps = np.eye(len(segment)) * 1e-6
        both = self._prior_residuals(np.concatenate([segment + steps, segment - steps]))
        return (both[: len(segment)] - both[len(segment) :]).T / 2e-6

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

    def blocks(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        """
        The Jacobian in block form: every row but the last (the scale term) depends on one pose and one landmark.

        :return: per row (u and v of each observation, then the depth rows) its pose block (R, 6) and landmark block
            (R, 3), then the scale row's gradient and its first column
        """
        poses, positions = self.unpack(x)
        rotated, camera = self._camera_points(poses, positions)
        z = np.maximum(camera[:, 2], 1e-2)
        n_obs = len(self.kf)
        # d(u) / d(camera point) = (fx / z, 0, -fx x / z^2), d(v) / d(camera point) = (0, fy / z, -fy y / z^2).
        q = np.zeros((n_obs, 2, 3))
        q[:, 0, 0] = self.k[0, 0] / z
        q[:, 0, 2] = -self.k[0, 0] * camera[:, 0] / z**2
        q[:, 1, 1] = self.k[1, 1] / z
        q[:, 1, 2] = -self.k[1, 1] * camera[:, 1] / z**2
        # A row q of d(residual) / d(camera point), with the camera point R(r) X + t: d / dr = -q^T [R X]x J_l(r)
        # = (R X x q)^T J_l(r), d / dt = q^T, d / dX = q^T R. The depth rows have q = -m.
        normal = -self.depth_normal
        rows_q = np.concatenate([q.reshape(-1, 3), normal])
        rows_rotated = np.concatenate([np.repeat(rotated, 2, axis=0), rotated[self.has_depth]])
        cross = np.cross(rows_rotated, rows_q)
        left = np.tile(np.eye(3), (self.n_free + 1, 1, 1))
        left[1:] = left_jacobians(x[: 6 * self.n_free].reshape(-1, 6)[:, :3])
        pose_rows = np.empty((len(rows_q), 6))
        landmark_rows = np.empty((len(rows_q), 3))
        pose_rows[:, 3:] = rows_q
        for k, rows in enumerate(self._row_sets):  # one matrix product per keyframe
            pose_rows[rows, :3] = cross[rows] @ left[k]
            landmark_rows[rows] = rows_q[rows] @ poses[k, :3, :3]
        first_col = 6 * max(self.n_free - 2, 0)
        segment = x[first_col : 6 * self.n_free]
        steps = np.eye(len(segment)) * 1e-6
        scale_gradient = (self._scale_residuals(segment + steps) - self._scale_residuals(segment - steps)) / 2e-6
        return pose_rows, landmark_rows, scale_gradient, first_col

    def jacobian(self, x: np.ndarray) -> csr_matrix:
        """:return: the analytic Jacobian as a sparse matrix (for scipy's least_squares)"""
        pose_block, landmark_block, scale_gradient, first_col = self.blocks(x)
        prior = self.prior_jacobian(x)
        row_pose, row_landmark = self._row_kf - 1, self._row_lm
        rows_n = len(row_pose)
        free = row_pose >= 0
        prior_rows, prior_cols = np.nonzero(np.ones_like(prior, dtype=bool))
        rows = [
            np.repeat(np.nonzero(free)[0], 6),
            np.repeat(np.arange(rows_n), 3),
            np.full(len(scale_gradient), rows_n),
            rows_n + 1 + prior_rows,
        ]
        cols = [
            (6 * row_pose[free, None] + np.arange(6)).ravel(),
            (6 * self.n_free + 3 * row_landmark[:, None] + np.arange(3)).ravel(),
            first_col + np.arange(len(scale_gradient)),
            prior_cols,
        ]
        values = [pose_block[free].ravel(), landmark_block.ravel(), scale_gradient, prior.ravel()]
        shape = (rows_n + 1 + len(prior), 6 * self.n_free + 3 * self.n_landmarks)
        return csr_matrix((np.concatenate(values), (np.concatenate(rows), np.concatenate(cols))), shape=shape)

    def robust_cost(self, x: np.ndarray) -> float:
        """:return: 0.5 * sum of the weighted Cauchy costs (scipy's cost convention)"""
        return self._cost(self.residuals(x))

    def _cost(self, residuals: np.ndarray) -> float:
        return float(0.5 * np.sum(self.loss(residuals**2)[0]))

    def normal_equations(self, x: np.ndarray, residuals: np.ndarray) -> _Normal:
        """
        The IRLS-weighted normal equations J^T W J, J^T W r in block form, summed per observation and then per
        landmark and per pose (``np.bincount``: every observation couples one pose with one landmark).

        :param x: the parameters
        :param residuals: their residuals
        :return: the blocks, which do not depend on the damping
        """
        pose_rows, landmark_rows, scale_gradient, first_col = self.blocks(x)
        # IRLS weights rho'(r^2) of the Cauchy losses: the normal equations of the robust problem.
        irls = self.loss(residuals**2)[1]
        n_lm, n_pose, n_rows = self.n_landmarks, 6 * self.n_free, self.n_rows
        w, wr = irls[:n_rows], irls[:n_rows] * residuals[:n_rows]
        weighted_pose = pose_rows * w[:, None]
        h_pp = np.zeros((n_pose, n_pose))
        g_p = np.zeros(n_pose)
        for k, rows in enumerate(self._row_sets[1:]):  # block diagonal: one matrix product per free keyframe
            h_pp[6 * k : 6 * k + 6, 6 * k : 6 * k + 6] = weighted_pose[rows].T @ pose_rows[rows]
            g_p[6 * k : 6 * k + 6] = pose_rows[rows].T @ wr[rows]
        # Per landmark, its 3 x 3 block (the six distinct entries) and gradient, summed over its rows.
        weighted_landmark = landmark_rows * w[:, None]
        i, j = np.triu_indices(3)
        upper = _segment_sums(self._row_lm, weighted_landmark[:, i] * landmark_rows[:, j], n_lm)
        h_ll = np.empty((n_lm, 3, 3))
        h_ll[:, i, j] = upper
        h_ll[:, j, i] = upper
        g_l = _segment_sums(self._row_lm, landmark_rows * wr[:, None], n_lm)
        # The coupling of each (landmark, free keyframe) pair, summed over the pair's rows.
        free = self._free_rows
        products = (weighted_pose[free, :, None] * landmark_rows[free, None, :]).reshape(-1, 18)
        e = _segment_sums(self._coupling_slot, products, n_lm * self.n_free).reshape(n_lm, self.n_free, 6, 3)
        w_scale, r_scale = irls[n_rows], residuals[n_rows]
        cols = slice(first_col, n_pose)
        h_pp[cols, cols] += w_scale * np.outer(scale_gradient, scale_gradient)
        g_p[cols] += w_scale * scale_gradient * r_scale
        prior = self.prior_jacobian(x)
        w_prior, r_prior = irls[n_rows + 1 :], residuals[n_rows + 1 :]
        h_pp += prior.T @ (w_prior[:, None] * prior)
        g_p += prior.T @ (w_prior * r_prior)
        return _Normal(h_pp=h_pp, h_ll=h_ll, e=e.reshape(n_lm, n_pose, 3), g_p=g_p, g_l=g_l)

    @staticmethod
    def schur_step(normal: _Normal, damping: float) -> tuple[np.ndarray, np.ndarray]:
        """
        Solve the Levenberg-Marquardt system (H + damping diag(H)) delta = -g by eliminating the landmarks: the
        reduced system H_pp - sum_l E_l H_ll^-1 E_l^T is only 6 x (keyframes - 1) wide.

        :param normal: the normal equations
        :param damping: the LM damping (relative to the diagonal)
        :return: the pose step (P,) and the landmark step (L, 3)
        """
        h_ll = normal.h_ll + damping * (np.einsum("nii->ni", normal.h_ll)[:, :, None] * np.eye(3) + 1e-9 * np.eye(3))
        h_ll_inv = np.linalg.inv(h_ll)
        e_hinv = np.matmul(normal.e, h_ll_inv)  # (L, P, 3)
        reduced = normal.h_pp + damping * np.diag(np.diag(normal.h_pp) + 1e-9)
        reduced -= np.tensordot(e_hinv, normal.e, axes=([0, 2], [0, 2]))
        rhs = -normal.g_p + np.tensordot(e_hinv, normal.g_l, axes=([0, 2], [0, 1]))
        try:
            delta_p = np.linalg.solve(reduced, rhs)
        except np.linalg.LinAlgError:
            delta_p = np.linalg.lstsq(reduced, rhs, rcond=None)[0]
        back = normal.g_l + np.tensordot(normal.e, delta_p, axes=([1], [0]))
        delta_l = -np.matmul(h_ll_inv, back[:, :, None])[:, :, 0]
        return delta_p, delta_l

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
                loss=self.loss,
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
        with the Schur complement, as Ceres does for LIMO. The normal equations are built once per iteration; a
        rejected step only redoes the elimination with more damping.
        """
        residuals = self.residuals(x)
        cost = self._cost(residuals)
        damping = 1e-4
        for _ in range(max_iterations):
            normal = self.normal_equations(x, residuals)
            while True:
                delta_p, delta_l = self.schur_step(normal, damping)
                candidate = x + np.concatenate([delta_p, delta_l.ravel()])
                candidate_residuals = self.residuals(candidate)
                new_cost = self._cost(candidate_residuals)
                if np.isfinite(new_cost) and new_cost < cost:
                    break
                damping *= 4.0
                if damping > 1e8:
                    return x, cost
            converged = cost - new_cost < 1e-7 * cost
            x, cost, residuals = candidate, new_cost, candidate_residuals
            damping = max(damping / 3.0, 1e-7)
            if converged:
                break
        return x, cost


def _segment_sums(index: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """:return: (n, m) the sums of the rows of ``values`` (R, m) by ``index`` (R,), with one ``np.bincount``"""
    m = values.shape[1]
    flat = (index[:, None] * m + np.arange(m)).ravel()
    return np.bincount(flat, weights=values.ravel(), minlength=n * m).reshape(n, m)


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


def bundle_adjust(
    poses_cw: np.ndarray,
    landmarks: LandmarkSet,
    camera_matrix: np.ndarray,
    config: LimoConfig,
    motion_priors: np.ndarray | None = None,
    motion_prior_sigmas: np.ndarray | None = None,
) -> BundleResult:
    """
    Optimise keyframe poses (all but the first) and landmark positions, reject the observations whose
    reprojection error lies above the ``outlier_rejection_quantile`` quantile, and re-solve.

    :param poses_cw: (K, 4, 4) world-to-camera poses of the window, oldest first
    :param landmarks: landmarks and observations from :func:`limo_py.landmarks.select_landmarks`
    :param camera_matrix: 3x3 intrinsics
    :param config: costs, losses, weights, quantile and iteration limits
    :param motion_priors: (K - 1, 4, 4) each keyframe's frame-to-frame pose relative to the previous one (camera k+1 in
        camera k), whose translation length is the motion prior of ``ba.motion_prior_weight``; None leaves it out
    :param motion_prior_sigmas: (K - 1,) standard deviations of those lengths (m), floored at
        ``ba.motion_prior_min_sigma`` times the length; None: the floor alone
    :return: the optimised window
    """
    if len(poses_cw) < 2:
        raise ValueError(f"the window has {len(poses_cw)} keyframe(s); bundle adjustment needs at least 2")
    all_obs = np.ones(len(landmarks.obs_keyframe), dtype=bool)
    if motion_priors is not None and len(motion_priors) != len(poses_cw) - 1:
        raise ValueError(f"{len(motion_priors)} motion priors for {len(poses_cw)} keyframes; give one per consecutive pair")
    if motion_prior_sigmas is not None and (motion_priors is None or len(motion_prior_sigmas) != len(motion_priors)):
        raise ValueError("motion_prior_sigmas needs one standard deviation per motion prior")
    problem = _Problem(poses_cw, landmarks, camera_matrix, config, all_obs, motion_priors, motion_prior_sigmas)
    x0 = problem.pack(poses_cw, landmarks.positions)
    cost_before = problem.robust_cost(x0)
    first_x, first_cost = problem.solve(x0, config.ba.max_iterations, config.ba.solver)
    poses, positions = problem.unpack(first_x)

    errors = reprojection_errors(poses, positions, landmarks, camera_matrix)
    threshold = (
        np.quantile(errors[np.isfinite(errors)], config.ba.outlier_rejection_quantile) if np.isfinite(errors).any() else np.inf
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
    second_problem = _Problem(poses_cw, landmarks, camera_matrix, config, inliers, motion_priors, motion_prior_sigmas)
    second_x, second_cost = second_problem.solve(first_x, config.ba.max_iterations, config.ba.solver)
    poses, positions = second_problem.unpack(second_x)
    return BundleResult(
        poses_cw=poses,
        positions=positions,
        inliers=inliers,
        resolved=True,
        cost_before=cost_before,
        cost_after=second_cost,
    )
