"""The LIMO odometry loop: tracking, lidar depth, frame-to-frame motion, keyframes and bundle adjustment."""

from __future__ import annotations

import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np
from threadpoolctl import threadpool_limits
from tqdm import tqdm

from limo_py.bundle_adjustment import BundleResult, bundle_adjust
from limo_py.config import LimoConfig
from limo_py.depth import FeatureDepths, LidarImage, deskew_scan, estimate_depths, index_lidar, project_lidar
from limo_py.features import FeatureTracker, TrackedFeatures
from limo_py.ground import GroundPlane, fit_ground_plane
from limo_py.keyframes import Keyframe, KeyframeSelector
from limo_py.kitti import Calibration, KittiSequence
from limo_py.landmarks import LandmarkSet, select_landmarks
from limo_py.motion import MotionEstimate, estimate_motion, project
from limo_py.moving_objects import moving_object_ids, object_map, touching_object
from limo_py.se3 import homogeneous, pose_matrix, pose_vector

#: The stages :attr:`OdometryStats.stage_seconds` times.
STAGES: tuple[str, ...] = ("tracking", "depth", "motion", "backend")
#: Fewest landmarks worth a bundle adjustment.
MIN_BA_LANDMARKS = 10


class TrackingLostError(RuntimeError):
    """The odometry cannot continue (too few tracked features, or a non-finite motion)."""


@dataclass(kw_only=True)
class OdometryStats:
    """
    Counters of one run.

    :param features: features per frame
    :param with_depth: features with a lidar depth per frame
    :param keyframes: frame indices of the keyframes
    :param ba_runs: bundle adjustments run
    :param ba_resolves: re-solves after quantile outlier rejection
    :param moving_objects: objects judged moving per frame (their edge features are left out)
    :param parked_objects: objects judged parked per frame
    :param seconds: processing time per frame (without reading the files); with ``ba.threaded`` a keyframe's frame
        includes the wait for the previous adjustment, and the last frame the wait in :meth:`LimoOdometry.finish`
    :param stage_seconds: processing time summed over the frames per stage: ``tracking`` (features), ``depth`` (deskewing,
        lidar projection, ground plane, feature depths), ``motion`` (moving objects and frame-to-frame motion), ``backend``
        (keyframes, landmark selection and bundle adjustment, or with ``ba.threaded`` the wait for it)
    """

    features: list[int] = field(default_factory=list)
    with_depth: list[int] = field(default_factory=list)
    keyframes: list[int] = field(default_factory=list)
    ba_runs: int = 0
    ba_resolves: int = 0
    moving_objects: list[int] = field(default_factory=list)
    parked_objects: list[int] = field(default_factory=list)
    seconds: list[float] = field(default_factory=list)
    stage_seconds: dict[str, float] = field(default_factory=lambda: dict.fromkeys(STAGES, 0.0))

    @property
    def seconds_per_frame(self) -> float:
        """:return: the mean processing time per frame"""
        return float(np.mean(self.seconds)) if self.seconds else float("nan")


class LimoOdometry:
    """
    Online lidar-monocular odometry. Feed frames in order with :meth:`process`; :meth:`poses` gives the
    trajectory with every frame expressed relative to its (bundle-adjusted) keyframe, and the frames between two
    keyframes moved by their share of the correction the bundle adjustment gave the later keyframe.

    With ``ba.threaded`` (the default) a keyframe's landmark selection and bundle adjustment run on a second thread
    while the next frames are tracked, as in LIMO, and are applied when the next keyframe starts from the adjusted one
    (or in :meth:`finish`); BLAS runs on one thread until :meth:`close`. No frame-to-frame step reads a keyframe's
    absolute pose, so :meth:`poses` is the same to the last bit either way; only the pose :meth:`process` returns
    between two keyframes lacks the adjustment still running.

    :param calibration: camera 0 intrinsics and the lidar-to-camera transform
    :param image_size: (width, height) of the images
    :param config: all parameters
    """

    def __init__(self, calibration: Calibration, image_size: tuple[int, int], config: LimoConfig | None = None) -> None:
        self.config = config or LimoConfig()
        self.camera_matrix = calibration.camera_matrix
        self.velo_to_cam = calibration.velo_to_cam
        self.image_size = image_size
        self.stats = OdometryStats()
        self._k_inv = np.linalg.inv(self.camera_matrix)
        self._tracker = FeatureTracker(self.config)
        self._selector = KeyframeSelector(self.config)
        self._rng = np.random.default_rng(self.config.seed)
        # Its own stream for the middle landmark bin, so that the landmark choice leaves the RANSAC draws alone.
        self._landmark_rng = np.random.default_rng([self.config.seed, 1])
        self._window: list[Keyframe] = []
        self._keyframe_pose: dict[int, np.ndarray] = {}  # frame -> camera-to-world pose of the keyframe
        self._relative: list[tuple[int, np.ndarray]] = []  # per frame: (reference keyframe, pose relative to it)
        self._keyframe_prior: dict[int, np.ndarray] = {}  # keyframe -> frame-to-frame pose relative to the previous one
        # keyframe -> standard deviation of that pose's translation length (the frames' variances added up)
        self._keyframe_prior_sigma: dict[int, float] = {}
        self._length_variance = 0.0  # summed since the last keyframe
        self._landmark_positions: dict[int, np.ndarray] = {}
        self._previous: tuple[np.ndarray, np.ndarray] | None = None  # the previous frame's feature ids and depths
        self._since_keyframe = np.eye(4)  # the previous frame's pose relative to its keyframe
        self._backend = ThreadPoolExecutor(max_workers=1, thread_name_prefix="limo-ba") if self.config.ba.threaded else None
        # BLAS's own threads and the backend thread fight over the cores: with OpenBLAS's default of one thread per
        # core, threaded runs took 0.4-0.9 s per frame on 2 cores instead of 0.1. One BLAS thread until close().
        self._blas_limit = threadpool_limits(limits=1, user_api="blas") if self._backend is not None else None
        self._adjusting: tuple[list[Keyframe], Future] | None = None  # the window on the backend thread
        self._last_motion = np.eye(4)
        self._previous_points = np.zeros((0, 2))
        self._previous_time = -np.inf

    def process(self, image: np.ndarray, scan: np.ndarray, time_s: float, label_image: np.ndarray | None = None) -> np.ndarray:
        """
        :param image: grey camera 0 image
        :param scan: (M, 4) lidar points in the lidar frame
        :param time_s: timestamp
        :param label_image: per-pixel semantic labels, or None
        :return: the current camera-to-world pose estimate (the first frame is the world)
        :raises TrackingLostError: when too few features are tracked or the motion is not finite
        """
        c = self.config
        start = time.perf_counter()
        frame = len(self._relative)
        features = self._tracker.track(image, label_image, self._predict())
        after_tracking = time.perf_counter()

        if label_image is not None and c.semantics.moving_object_window_px > 0:
            objects = object_map(label_image, c.semantics.dynamic_labels)
            touching = touching_object(objects, features.points, c.semantics.moving_object_window_px)
        else:
            touching = np.zeros(len(features.ids), dtype=np.int32)
        objects_seen = set(np.unique(touching[touching > 0]).tolist())
        # The motion needs only the previous frame's depths, so it comes first and deskews this frame's scan.
        if self._previous is None:
            since_keyframe = np.eye(4)
            moving = objects_seen  # nothing judged yet: every object counts as moving
        else:
            motion, moving, length_sigma = self._frame_motion(features, touching, frame)
            self._length_variance += length_sigma**2
            self._last_motion = motion
            since_keyframe = self._since_keyframe @ np.linalg.inv(motion)
        after_motion = time.perf_counter()

        if c.depth.deskew and self._previous is not None and time_s > self._previous_time:
            scan = deskew_scan(
                scan[self._near_view(scan)],
                self._last_motion,
                self.velo_to_cam,
                frame_interval_s=time_s - self._previous_time,
                time_offset_s=c.depth.lidar_time_offset_s,
            )
        cloud = project_lidar(scan, self.velo_to_cam, self.camera_matrix, self.image_size, min_depth_m=c.depth.min_depth_m)
        fitted = fit_ground_plane(
            cloud,
            threshold_m=c.ground.ransac_threshold_m,
            iterations=c.ground.ransac_iterations,
            max_depth_m=c.ground.max_depth_m,
            rng=self._rng,
        )
        plane, ground_mask = fitted if fitted is not None else (None, np.zeros(len(cloud), dtype=bool))
        lidar = index_lidar(cloud, self.camera_matrix, self.image_size, ground_mask)
        feature_depths = self._feature_depths(features, lidar, plane, with_labels=label_image is not None)
        depths = feature_depths.depth
        after_depth = time.perf_counter()

        reference = self._relative[-1][0] if self._relative else frame
        if self._selector.is_keyframe(time_s, since_keyframe):
            if self._keyframe_pose:
                self._keyframe_prior[frame] = since_keyframe
                self._keyframe_prior_sigma[frame] = float(np.sqrt(self._length_variance))
            self._length_variance = 0.0
            static = ~np.isin(touching, list(moving))  # moving objects' features never become landmarks
            keyframe = Keyframe(
                frame=frame,
                ids=features.ids[static],
                points=features.points[static],
                depths=depths[static],
                labels=features.labels[static],
                plane_normals=feature_depths.plane_normal[static],
            )
            self._add_keyframe(keyframe, reference, since_keyframe)
            reference, since_keyframe = frame, np.eye(4)
        self._relative.append((reference, since_keyframe))
        self._since_keyframe = since_keyframe
        self._previous = (features.ids, depths)
        self._previous_points = features.points
        self._previous_time = time_s
        self.stats.features.append(len(features.ids))
        self.stats.with_depth.append(int(np.isfinite(depths).sum()))
        self.stats.moving_objects.append(len(moving))
        self.stats.parked_objects.append(len(objects_seen - moving))
        end = time.perf_counter()
        self.stats.seconds.append(end - start)
        for stage, seconds in (
            ("tracking", after_tracking - start),
            ("motion", after_motion - after_tracking),
            ("depth", after_depth - after_motion),
            ("backend", end - after_depth),
        ):
            self.stats.stage_seconds[stage] += seconds
        return self._keyframe_pose[reference] @ since_keyframe

    def _feature_depths(
        self, features: TrackedFeatures, lidar: LidarImage, plane: GroundPlane | None, *, with_labels: bool
    ) -> FeatureDepths:
        """This frame's feature depths from its indexed lidar cloud and ground plane (``with_labels``: the features'
        labels came from a label image)."""
        return estimate_depths(
            features.points,
            lidar,
            self.camera_matrix,
            self.config,
            ground_plane=plane,
            feature_labels=features.labels if with_labels else None,
        )

    def _near_view(self, scan: np.ndarray) -> np.ndarray:
        """
        The points that can reach the camera's view once deskewed, so that only they are deskewed (a quarter of a
        scan): ahead of the camera and within its horizontal field of view widened by 10 % and 1 m. A point at the
        view's edge was measured about 11 ms (plus the clock offset) from the frame time, in which a car moves a few
        decimetres.

        :param scan: (M, >=3) lidar points
        :return: (M,) mask
        """
        # Column by column in the scan's own precision: a ninth of the time of a float64 einsum over the whole scan,
        # and the margin is a metre wide, so rounding moves no point that could reach the image.
        sx, sy, sz = scan[:, 0], scan[:, 1], scan[:, 2]
        t = self.velo_to_cam.astype(scan.dtype)
        z = sx * t[2, 0] + sy * t[2, 1] + sz * t[2, 2] + t[2, 3]
        x = sx * t[0, 0] + sy * t[0, 1] + sz * t[0, 2] + t[0, 3]
        k = self.camera_matrix
        half_width = 1.1 * max(k[0, 2], self.image_size[0] - k[0, 2]) / k[0, 0]
        return (z > 0.0) & (np.abs(x) < half_width * z + 1.0)

    def _frame_motion(self, features: TrackedFeatures, touching: np.ndarray, frame: int) -> tuple[np.ndarray, set[int], float]:
        """
        The motion from the previous frame: first without the features at object edges, then each object judged by
        its edge features' residuals under that motion, then the motion again with the parked objects' features.

        :param features: this frame's features
        :param touching: (N,) the object at each feature's edge (0 for none)
        :param frame: this frame's index (for the error message)
        :return: the 4x4 motion, the ids of the moving objects and the standard deviation of the motion's translation length
        :raises TrackingLostError: when too few features are tracked or the motion is not finite
        """
        c = self.config
        if self._previous is None:
            raise RuntimeError("the first frame has no motion; _frame_motion needs a previous frame")
        previous_ids, previous_depths = self._previous
        tracked = features.tracked
        if tracked.sum() < c.tracking.min_tracked_features:
            count = int(tracked.sum())
            raise TrackingLostError(f"frame {frame}: only {count} features tracked ({c.tracking.min_tracked_features=})")
        depth_before = previous_depths[np.searchsorted(previous_ids, features.ids[tracked])]
        before, after = features.previous_points[tracked], features.points[tracked]
        has_depth = np.isfinite(depth_before)
        points_3d = (homogeneous(before[has_depth]) @ self._k_inv.T) * depth_before[has_depth, None]
        near_object = touching[tracked] > 0
        if (~near_object).sum() < c.tracking.min_tracked_features:
            near_object[:] = False
        estimate = self._motion(points_3d, after, before, has_depth, ~near_object)
        motion = estimate.motion
        residuals = np.full(len(touching), np.nan)
        residuals[np.flatnonzero(tracked)[has_depth]] = np.linalg.norm(
            project(points_3d @ motion[:3, :3].T + motion[:3, 3], self.camera_matrix) - after[has_depth], axis=1
        )
        moving = moving_object_ids(
            touching, residuals, threshold_px=c.semantics.moving_object_px, min_features=c.semantics.moving_object_min_features
        )
        on_moving = np.isin(touching[tracked], list(moving))
        if not np.array_equal(on_moving, near_object):
            estimate = self._motion(points_3d, after, before, has_depth, ~on_moving)
        return estimate.motion, moving, estimate.length_sigma_m

    def _motion(
        self, points_3d: np.ndarray, after: np.ndarray, before: np.ndarray, has_depth: np.ndarray, use: np.ndarray
    ) -> MotionEstimate:
        """The frame-to-frame motion from the tracked features ``use`` selects (``has_depth`` marks those with a
        3-D point in ``points_3d``; ``before`` and ``after`` are all tracked features' pixels)."""
        c = self.config
        estimate = estimate_motion(
            points_3d[use[has_depth]],
            after[has_depth & use],
            before[~has_depth & use],
            after[~has_depth & use],
            self.camera_matrix,
            prior=self._last_motion,
            reprojection_scale_px=c.motion.reprojection_cauchy_px,
            epipolar_scale_px=c.motion.epipolar_cauchy_px,
            min_pnp_points=c.motion.min_pnp_points,
            max_iterations=c.motion.max_iterations,
        )
        if not np.all(np.isfinite(estimate.motion)):
            raise TrackingLostError(f"frame {len(self._relative)}: the motion estimate is not finite")
        return estimate

    def _predict(self) -> np.ndarray | None:
        """Where the previous features should appear under the constant-velocity prior (features without depth
        are predicted at infinity, i.e. by the rotation alone)."""
        if self._previous is None:
            return None
        _, depths = self._previous
        points = self._previous_points
        rays = homogeneous(points) @ self._k_inv.T
        rotation, translation = self._last_motion[:3, :3], self._last_motion[:3, 3]
        # M (d r) = d (R r + t / d): the direction after the motion, with t / d = 0 for points at infinity.
        inverse_depth = np.zeros(len(depths))
        np.divide(1.0, depths, out=inverse_depth, where=np.isfinite(depths))
        moved = rays @ rotation.T + inverse_depth[:, None] * translation
        z = np.maximum(moved[:, 2], 1e-3)
        k = self.camera_matrix
        return np.stack([k[0, 0] * moved[:, 0] / z + k[0, 2], k[1, 1] * moved[:, 1] / z + k[1, 2]], axis=1)

    def _add_keyframe(self, keyframe: Keyframe, reference: int, since_reference: np.ndarray) -> None:
        """
        Start a keyframe where the frame-to-frame chain puts it, from the previous keyframe once adjusted, and adjust
        the window (on the backend thread with ``ba.threaded``).

        :param keyframe: the new keyframe
        :param reference: the previous keyframe's frame (unused for the first keyframe)
        :param since_reference: the new keyframe's pose relative to the previous keyframe
        """
        c = self.config
        self._wait_for_adjustment()
        self.stats.keyframes.append(keyframe.frame)
        start = self._keyframe_pose[reference] @ since_reference if self._keyframe_pose else np.eye(4)
        self._keyframe_pose[keyframe.frame] = start
        self._window = (self._window + [keyframe])[-c.ba.window_keyframes :]
        if not c.ba.enabled or len(self._window) < 3:
            return
        window = self._window
        poses_cw = np.array([np.linalg.inv(self._keyframe_pose[kf.frame]) for kf in window])
        priors = np.array([self._keyframe_prior[kf.frame] for kf in window[1:]])
        sigmas = np.array([self._keyframe_prior_sigma[kf.frame] for kf in window[1:]])
        if self._backend is None:
            self._apply_adjustment(window, self._adjust(window, poses_cw, priors, sigmas))
        else:
            self._adjusting = window, self._backend.submit(self._adjust, window, poses_cw, priors, sigmas)

    def _adjust(
        self, window: list[Keyframe], poses_cw: np.ndarray, priors: np.ndarray, sigmas: np.ndarray
    ) -> tuple[LandmarkSet, BundleResult] | None:
        """Landmark selection and bundle adjustment of a window, from its keyframes' world-to-camera poses; reads
        only its arguments and the last adjustment's landmark positions, so that it can run on the backend thread.
        :return: the landmarks and the adjustment, or None with too few landmarks"""
        c = self.config
        landmarks = select_landmarks(window, poses_cw, self.camera_matrix, c, self._landmark_positions, rng=self._landmark_rng)
        if len(landmarks.ids) < MIN_BA_LANDMARKS:
            return None
        result = bundle_adjust(poses_cw, landmarks, self.camera_matrix, c, motion_priors=priors, motion_prior_sigmas=sigmas)
        return landmarks, result

    def _apply_adjustment(self, window: list[Keyframe], outcome: tuple[LandmarkSet, BundleResult] | None) -> None:
        if outcome is None:
            return
        landmarks, result = outcome
        if not (np.all(np.isfinite(result.poses_cw)) and np.all(np.isfinite(result.positions))):
            return  # keep the frame-to-frame estimate rather than a diverged adjustment
        self.stats.ba_runs += 1
        self.stats.ba_resolves += int(result.resolved)
        for kf, pose_cw in zip(window, result.poses_cw):
            self._keyframe_pose[kf.frame] = np.linalg.inv(pose_cw)
        self._landmark_positions = dict(zip(landmarks.ids.tolist(), result.positions))

    def _wait_for_adjustment(self) -> None:
        """Apply the adjustment running on the backend thread, if any (re-raising its error)."""
        if self._adjusting is not None:
            (window, adjusting), self._adjusting = self._adjusting, None
            self._apply_adjustment(window, adjusting.result())

    def finish(self) -> None:
        """
        Wait for the bundle adjustment still running on the backend thread and apply it (:meth:`poses` calls this).
        The wait counts as the last frame's backend time.
        """
        start = time.perf_counter()
        self._wait_for_adjustment()
        if self.stats.seconds:
            waited = time.perf_counter() - start
            self.stats.seconds[-1] += waited
            self.stats.stage_seconds["backend"] += waited

    def close(self) -> None:
        """Stop the backend thread once its adjustment has finished (:meth:`poses` applies it) and give BLAS back its
        threads; :func:`run_sequence` calls this, also when a frame fails. Frames processed afterwards are adjusted
        on the calling thread."""
        if self._backend is not None:
            self._backend.shutdown(wait=True)
            self._backend = None
        if self._blas_limit is not None:
            self._blas_limit.restore_original_limits()
            self._blas_limit = None

    def poses(self) -> np.ndarray:
        """:return: (N, 4, 4) camera-to-world poses of all frames processed so far"""
        self.finish()
        keyframes = sorted(self._keyframe_pose)
        # Per keyframe, the correction the adjustment gave the next keyframe against its frame-to-frame prediction
        # (as a twist) and the frames between them; without a share of it the frames before a keyframe would jump.
        corrections = {
            reference: (
                pose_vector(
                    np.linalg.inv(self._keyframe_pose[reference] @ self._keyframe_prior[later]) @ self._keyframe_pose[later]
                ),
                later - reference,
            )
            for reference, later in zip(keyframes[:-1], keyframes[1:])
        }
        poses = []
        for frame, (reference, relative) in enumerate(self._relative):
            pose = self._keyframe_pose[reference] @ relative
            if reference in corrections and frame != reference:
                correction, span = corrections[reference]
                pose = pose @ pose_matrix((frame - reference) / span * correction)
            poses.append(pose)
        return np.array(poses)


def run_sequence(
    sequence: KittiSequence, config: LimoConfig | None = None, *, max_frames: int | None = None, progress: bool = True
) -> tuple[np.ndarray, OdometryStats]:
    """
    Run the odometry over a KITTI-layout sequence.

    :param sequence: the sequence
    :param config: parameters (defaults to ``LimoConfig()``)
    :param max_frames: process only the first frames
    :param progress: show a progress bar
    :return: (N, 4, 4) camera-to-world poses and the run's counters
    :raises TrackingLostError: when the odometry fails
    :raises ValueError: for ``max_frames`` below 1
    """
    if max_frames is not None and max_frames < 1:
        raise ValueError(f"{max_frames=} must be >= 1 (None processes every frame)")
    odometry = LimoOdometry(sequence.calibration, sequence.image_size, config)
    count = len(sequence) if max_frames is None else min(max_frames, len(sequence))
    try:
        for index in tqdm(range(count), desc=f"limo {sequence.name}", unit="frame", disable=not progress):
            image, scan, labels = sequence.read_image(index), sequence.read_lidar(index), sequence.read_labels(index)
            odometry.process(image, scan, float(sequence.times[index]), labels)
        odometry.finish()  # the last adjustment's wait counts as processing time
    finally:
        odometry.close()
    return odometry.poses(), odometry.stats
