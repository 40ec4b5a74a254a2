"""Every parameter of the limo_py pipeline in one typed, validated, immutable object."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from limo_py import labels

#: The five hyperparameters GA-LIMO tunes (dissertation section 2.3), in chromosome order.
GA_PARAMETERS: tuple[str, ...] = (
    "outlier_rejection_quantile",
    "max_landmarks_near",
    "max_landmarks_middle",
    "max_landmarks_far",
    "vegetation_weight",
)


@dataclass(frozen=True, kw_only=True)
class LimoConfig:
    """
    Parameters of the LIMO pipeline (SPEC section 5). Defaults follow the dissertation and LIMO's sources;
    where they differ the docstring says which one is used.

    Feature tracking (viso2-style corners tracked with pyramidal KLT):

    :param max_features: most features tracked at once
    :param feature_quality: Shi-Tomasi quality level relative to the strongest corner
    :param feature_min_distance_px: non-maximum suppression radius of the corner detector
    :param klt_window_px: side of the KLT search window; small, because a translation-only tracker lags behind
        the image expansion of a forward-moving camera (a 21 px window biased the scale by -1.5 % here, 11 px by -0.5 %)
    :param klt_pyramid_levels: pyramid levels of the KLT tracker
    :param klt_subpixel_window_px: half side of the window in which each tracked point is re-localised onto its
        corner after every KLT step (``cv2.cornerSubPix``), so that the error of a long track stops adding up; 0 (the
        default) leaves the KLT positions alone. 4, the detector's window, makes a detected corner a fixed point. On
        the synthetic sequences it lowered r_err on some and raised t_err on others (docs/results/limo_synth.md)
    :param klt_subpixel_max_shift_px: a re-localisation that moves a point further than this is ignored
    :param max_forward_backward_px: a track is dropped when tracking back lands further than this from its start
    :param flow_neighbours: neighbours compared in the flow-based outlier rejection
    :param flow_outlier_px: a feature whose flow differs from its neighbours' median flow by more than this and
        points elsewhere (see ``flow_outlier_angle_deg``) is an outlier
    :param flow_outlier_angle_deg: largest angle between a feature's flow and its neighbours' median flow
    :param semantic_window_px: half side of the label neighbourhood scanned around each feature
    :param dynamic_fraction: a feature is rejected when more than this fraction of its neighbourhood is dynamic
    :param dynamic_labels: label ids of moving classes (cars, people)
    :param moving_object_window_px: half side of the window in which a feature counts as at an object's edge. Each
        connected region of dynamic labels is an object; it is moving when its edge features' median reprojection
        error, under the motion estimated without them, exceeds ``moving_object_px``. Edge features of moving objects
        are left out of the motion and the landmarks (0 turns this off: LIMO's label check alone)
    :param moving_object_px: median reprojection error above which an object is moving
    :param moving_object_min_features: an object with fewer edge features with depth counts as moving
    :param vegetation_labels: label ids of vegetation
    :param ground_labels: label ids of the ground (road, sidewalk, terrain)

    Depth from lidar:

    :param depth_box_width_px: width of the image box around a feature whose lidar points are used
    :param depth_box_height_px: height of that box. LIMO's config uses 6 x 9 px for KITTI's HDL-64 (~0.09 deg
        between samples); 8 x 12 px holds as many points of the 2048-sample (0.18 deg) lidar of the synthetic
        sequences and doubles the features with a local-plane depth there
    :param depth_histogram_bin_m: bin width of the foreground depth histogram
    :param min_foreground_points: fewest foreground points needed for a plane
    :param max_foreground_points: most foreground points (nearest first) searched for the largest triangle
    :param min_triangle_area_px2: smallest area of the largest triangle, measured in the image (scale-free)
    :param min_depth_m: depths below this are rejected
    :param max_depth_m: depths beyond this are rejected (30 m in the dissertation, 100 m in LIMO's config)
    :param max_ray_plane_angle_deg: largest angle between the viewing ray and the local plane's normal
    :param depth_surrounded_by_foreground: accept a local-plane depth only where the feature lies among its foreground
        points in the image (no half-plane through the feature holds them all). A feature just past the edge of a
        nearer object otherwise takes that object's depth: on a synthetic street 13 % of the non-ground depths were
        more than 5 % off (nearly all too near, most by 10-60 %), 0.9 % with this test. Not in LIMO

    Ground plane:

    :param ground_ransac_threshold_m: inlier distance of the RANSAC ground plane
    :param ground_ransac_iterations: RANSAC hypotheses
    :param ground_min_inlier_fraction: a feature is on the ground when at least this fraction of its box
        points are ground inliers (or its label is a ground label)
    :param ground_max_depth_m: ground depths beyond this are rejected
    :param ground_local_height: intersect each ground feature's ray with the plane moved to the median height of the
        ground points in its depth box (when it has at least ``min_foreground_points``); False uses the frame's
        plane for every feature

    Frame-to-frame motion (eq. 2.1-2.4):

    :param motion_reprojection_cauchy_px: Cauchy scale of the PnP reprojection residuals
    :param motion_epipolar_cauchy_px: Cauchy scale of the epipolar (Sampson) residuals
    :param motion_min_pnp_points: fewest features with depth for the PnP prior
    :param motion_max_iterations: function evaluations of the motion solver

    Keyframes:

    :param keyframe_interval_s: time between keyframes (0.3 s)
    :param keyframe_min_translation_m: frames that moved less than this from the last keyframe are rejected
    :param keyframe_max_rotation_deg: a rotation above this forces a keyframe
    :param ba_window_keyframes: keyframes in the bundle adjustment window. LIMO uses ~12; here windows longer than
        ~7 keyframes made the synthetic 04 sequence worse (t_err 0.28 % at 5, 0.33 % at 7, 0.79 % at 9, 1.96 % at 12,
        frame-to-frame only 0.48 %), most likely from the drift of long KLT tracks, so the default is 5

    Landmarks and bundle adjustment (eq. 2.5-2.7):

    :param near_depth_m: landmarks nearer than this go to the near bin
    :param middle_depth_m: landmarks nearer than this (and not near) go to the middle bin; the rest are far
    :param max_landmarks_near: most landmarks kept in the near bin (GA gene epsilon_near)
    :param max_landmarks_middle: most landmarks in the middle bin (GA gene epsilon_middle)
    :param max_landmarks_far: most landmarks in the far bin (GA gene epsilon_far)
    :param vegetation_weight: weight mu of the costs of landmarks on vegetation (GA gene mu)
    :param outlier_rejection_quantile: after the first solve, residuals above this quantile are dropped and the
        problem re-solved (GA gene delta; 1 keeps everything)
    :param min_landmark_observations: fewest keyframes that must see a landmark
    :param ba_reprojection_cauchy_px: Cauchy scale of the reprojection cost
    :param ba_depth_cauchy_m: Cauchy scale of the depth cost
    :param ba_scale_weight: w0, weight of the scale cost (eq. 2.6)
    :param ba_reprojection_weight: w1, weight of the reprojection cost
    :param ba_depth_weight: w2, weight of the depth cost. With the depth measured to the plane, 30 / 100 / 300 give
        about the same error on the development sequences; along the ray it set the streets' scale (100 made their
        paths 0.4 % too long, docs/results/limo_synth.md)
    :param ba_depth_to_plane: the depth cost measures a landmark's distance, along its ray, from the plane its depth
        came from (the local plane or the ground). Drift of the tracked pixel along the surface then leaves the cost
        unchanged. False compares the landmark's camera z with the depth at the tracked pixel (eq. 2.5)
    :param ba_max_iterations: iterations of each of the two solves (function evaluations for the scipy solver)
    :param ba_solver: ``schur`` (Schur-complement Levenberg-Marquardt) or ``scipy`` (least_squares, trf + lsmr)
    :param bundle_adjustment: run the keyframe bundle adjustment (False gives frame-to-frame odometry only)
    :param min_tracked_features: tracking is lost when fewer features than this are tracked into a frame
    :param seed: seed of the RANSAC random generator
    """

    max_features: int = 1200
    feature_quality: float = 0.005
    feature_min_distance_px: int = 9
    klt_window_px: int = 11
    klt_pyramid_levels: int = 4
    klt_subpixel_window_px: int = 0
    klt_subpixel_max_shift_px: float = 1.0
    max_forward_backward_px: float = 1.0
    flow_neighbours: int = 8
    flow_outlier_px: float = 3.0
    flow_outlier_angle_deg: float = 30.0
    semantic_window_px: int = 3
    dynamic_fraction: float = 0.5
    dynamic_labels: tuple[int, ...] = labels.DYNAMIC_LABELS
    moving_object_window_px: int = 5
    moving_object_px: float = 3.0
    moving_object_min_features: int = 3
    vegetation_labels: tuple[int, ...] = labels.VEGETATION_LABELS
    ground_labels: tuple[int, ...] = labels.GROUND_LABELS

    depth_box_width_px: int = 8
    depth_box_height_px: int = 12
    depth_histogram_bin_m: float = 0.3
    min_foreground_points: int = 3
    max_foreground_points: int = 10
    min_triangle_area_px2: float = 2.0
    min_depth_m: float = 1.0
    max_depth_m: float = 30.0
    max_ray_plane_angle_deg: float = 85.0
    depth_surrounded_by_foreground: bool = True

    ground_ransac_threshold_m: float = 0.2
    ground_ransac_iterations: int = 600
    ground_min_inlier_fraction: float = 0.6
    ground_max_depth_m: float = 30.0
    ground_local_height: bool = True

    motion_reprojection_cauchy_px: float = 1.6
    motion_epipolar_cauchy_px: float = 1.0
    motion_min_pnp_points: int = 6
    motion_max_iterations: int = 50

    keyframe_interval_s: float = 0.3
    keyframe_min_translation_m: float = 0.1
    keyframe_max_rotation_deg: float = 5.0
    ba_window_keyframes: int = 5

    near_depth_m: float = 12.0
    middle_depth_m: float = 25.0
    max_landmarks_near: int = 400
    max_landmarks_middle: int = 400
    max_landmarks_far: int = 400
    vegetation_weight: float = 0.9
    outlier_rejection_quantile: float = 0.95
    min_landmark_observations: int = 2
    ba_reprojection_cauchy_px: float = 1.6
    ba_depth_cauchy_m: float = 0.16
    ba_scale_weight: float = 100.0
    ba_reprojection_weight: float = 1.0
    ba_depth_weight: float = 100.0
    ba_depth_to_plane: bool = True
    ba_max_iterations: int = 15
    ba_solver: str = "schur"
    bundle_adjustment: bool = True
    min_tracked_features: int = 10
    seed: int = 0

    def __post_init__(self) -> None:
        _positive_int(self, "max_features", "feature_min_distance_px", "klt_pyramid_levels", "flow_neighbours")
        _positive_int(self, "min_foreground_points", "ground_ransac_iterations", "motion_min_pnp_points")
        _positive_int(self, "motion_max_iterations", "ba_max_iterations", "min_landmark_observations")
        _positive_int(self, "depth_box_width_px", "depth_box_height_px", "min_tracked_features")
        _positive(self, "feature_quality", "max_forward_backward_px", "depth_histogram_bin_m", "min_depth_m")
        _positive(self, "max_depth_m", "ground_ransac_threshold_m", "ground_max_depth_m")
        _positive(self, "motion_reprojection_cauchy_px", "motion_epipolar_cauchy_px", "keyframe_interval_s")
        _positive(self, "near_depth_m", "ba_reprojection_cauchy_px", "ba_depth_cauchy_m", "ba_reprojection_weight")
        _non_negative(self, "flow_outlier_px", "flow_outlier_angle_deg", "min_triangle_area_px2", "keyframe_min_translation_m")
        _non_negative(self, "ba_scale_weight", "ba_depth_weight", "semantic_window_px", "moving_object_window_px")
        _positive(self, "klt_subpixel_max_shift_px")
        _positive(self, "moving_object_px")
        _positive_int(self, "moving_object_min_features")
        _unit_interval(self, "dynamic_fraction", "ground_min_inlier_fraction", "vegetation_weight")
        _unit_interval(self, "outlier_rejection_quantile")
        _non_negative_int(self, "max_landmarks_near", "max_landmarks_middle", "max_landmarks_far", "klt_subpixel_window_px")
        if self.klt_window_px < 3 or self.klt_window_px % 2 == 0:
            raise ValueError(f"klt_window_px={self.klt_window_px!r} must be an odd integer >= 3")
        if self.max_foreground_points < self.min_foreground_points or self.min_foreground_points < 3:
            raise ValueError(
                f"min_foreground_points={self.min_foreground_points!r} must be >= 3 and <= "
                f"max_foreground_points={self.max_foreground_points!r} (a plane needs three points)"
            )
        if not 0.0 < self.max_ray_plane_angle_deg <= 90.0:
            raise ValueError(f"max_ray_plane_angle_deg={self.max_ray_plane_angle_deg!r} must be in (0, 90]")
        if self.min_depth_m >= self.max_depth_m:
            raise ValueError(f"min_depth_m={self.min_depth_m!r} must be < max_depth_m={self.max_depth_m!r}")
        if self.middle_depth_m <= self.near_depth_m:
            raise ValueError(f"middle_depth_m={self.middle_depth_m!r} must be > near_depth_m={self.near_depth_m!r}")
        if self.ba_window_keyframes < 2:
            raise ValueError(f"ba_window_keyframes={self.ba_window_keyframes!r} must be >= 2")
        if self.ba_solver not in ("schur", "scipy"):
            raise ValueError(f"ba_solver={self.ba_solver!r} must be 'schur' or 'scipy'")
        if self.keyframe_max_rotation_deg <= 0:
            raise ValueError(f"keyframe_max_rotation_deg={self.keyframe_max_rotation_deg!r} must be > 0")

    def replace(self, **changes: Any) -> LimoConfig:
        """
        Return a copy with some parameters changed (validated like the constructor).

        :param changes: parameter names and their new values
        :return: the new configuration
        """
        unknown = sorted(set(changes) - {f.name for f in dataclasses.fields(self)})
        if unknown:
            raise ValueError(f"unknown LimoConfig parameter(s) {unknown}; see LimoConfig's docstring for the names")
        return dataclasses.replace(self, **changes)

    def ga_parameters(self) -> dict[str, float | int]:
        """:return: the five GA-LIMO hyperparameters of this configuration, by name"""
        return {name: getattr(self, name) for name in GA_PARAMETERS}


def _positive_int(config: LimoConfig, *names: str) -> None:
    for name in names:
        value = getattr(config, name)
        if not isinstance(value, int) or isinstance(value, bool) or value <= 0:
            raise ValueError(f"{name}={value!r} must be an integer > 0")


def _non_negative_int(config: LimoConfig, *names: str) -> None:
    for name in names:
        value = getattr(config, name)
        if not isinstance(value, int) or isinstance(value, bool) or value < 0:
            raise ValueError(f"{name}={value!r} must be an integer >= 0")


def _positive(config: LimoConfig, *names: str) -> None:
    for name in names:
        value = getattr(config, name)
        if not value > 0:
            raise ValueError(f"{name}={value!r} must be > 0")


def _non_negative(config: LimoConfig, *names: str) -> None:
    for name in names:
        value = getattr(config, name)
        if not value >= 0:
            raise ValueError(f"{name}={value!r} must be >= 0")


def _unit_interval(config: LimoConfig, *names: str) -> None:
    for name in names:
        value = getattr(config, name)
        if not 0.0 <= value <= 1.0:
            raise ValueError(f"{name}={value!r} must be in [0, 1]")
