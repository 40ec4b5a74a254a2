"""
Every parameter of the limo_py pipeline in one typed, validated, immutable object, grouped by stage as KISS-ICP
groups its configuration: ``LimoConfig(tracking=..., semantics=..., depth=..., ground=..., motion=..., keyframes=...,
landmarks=..., ba=..., seed=...)``.

A parameter is named ``group.name`` (``ba.solver``) or, where the name is unique across the groups, by its name alone
(``vegetation_weight``): that is how ``limo-run --set``, ``ga-tune --limo-set`` and the GA's genes address them.
Every field declares its range, and the groups check it on construction. Why the defaults are what they are, with the
measurements behind them, is in docs/limo.md.
"""

from __future__ import annotations

import ast
import dataclasses
import difflib
import math
from dataclasses import dataclass
from typing import Any, ClassVar

from limo_py import labels

#: The five hyperparameters GA-LIMO tunes (dissertation section 2.3), in chromosome order.
GA_PARAMETERS: tuple[str, ...] = (
    "outlier_rejection_quantile",
    "max_landmarks_near",
    "max_landmarks_middle",
    "max_landmarks_far",
    "vegetation_weight",
)


def _p(
    default: Any,
    *,
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    choices: tuple[str, ...] | None = None,
) -> Any:
    """A field with its valid range (``ge``: >=, ``gt``: >, ``le``: <=) or its allowed strings (``choices``)."""
    return dataclasses.field(default=default, metadata={"ge": ge, "gt": gt, "le": le, "choices": choices})


def _range_text(ge: float | None, gt: float | None, le: float | None) -> str:
    low = f"[{ge:g}" if ge is not None else (f"({gt:g}" if gt is not None else None)
    if low is not None and le is not None:
        return f"in {low}, {le:g}]"
    if ge is not None:
        return f">= {ge:g}"
    if gt is not None:
        return f"> {gt:g}"
    return f"<= {le:g}" if le is not None else ""


def _check_field(group: str, field: dataclasses.Field, value: Any) -> Any:
    """:return: the value, converted where that loses nothing (an int for a float, a list of label ids to a tuple)
    :raises ValueError: naming the parameter, its value and what it must be"""
    name = f"{group}.{field.name}" if group else field.name
    kind = type(field.default)
    ge, gt, le, choices = (field.metadata.get(key) for key in ("ge", "gt", "le", "choices"))
    if kind is bool:
        if not isinstance(value, bool):
            raise ValueError(f"{name}={value!r} must be True or False")
        return value
    if kind is str:
        if value not in (choices or ()):
            raise ValueError(f"{name}={value!r} must be one of {', '.join(map(repr, choices or ()))}")
        return value
    if kind is tuple:
        if not isinstance(value, tuple | list) or not all(isinstance(v, int) and not isinstance(v, bool) for v in value):
            raise ValueError(f"{name}={value!r} must be a tuple of integer label ids, e.g. (24, 26)")
        return tuple(value)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{name}={value!r} must be {'an integer' if kind is int else 'a number'}")
    if kind is int and not isinstance(value, int):
        raise ValueError(f"{name}={value!r} must be an integer")
    if not math.isfinite(value):
        raise ValueError(f"{name}={value!r} must be a finite number")
    if (ge is not None and value < ge) or (gt is not None and value <= gt) or (le is not None and value > le):
        article = "an integer " if kind is int else ""
        raise ValueError(f"{name}={value!r} must be {article}{_range_text(ge, gt, le)}")
    return float(value) if kind is float else value


class _Group:
    """Checks every field of a group against its declared range on construction, then the group's own rules."""

    group: ClassVar[str] = ""

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):  # type: ignore[arg-type]
            object.__setattr__(self, field.name, _check_field(self.group, field, getattr(self, field.name)))
        self._check()

    def _check(self) -> None:
        """Rules between fields (none by default)."""


@dataclass(frozen=True, kw_only=True)
class TrackingConfig(_Group):
    """
    Feature tracking: viso2-style corners tracked with pyramidal KLT (``limo_py/features.py``).

    :param max_features: most features tracked at once
    :param feature_quality: Shi-Tomasi quality level relative to the strongest corner
    :param feature_min_distance_px: non-maximum suppression radius of the corner detector
    :param klt_window_px: side of the KLT window (odd); small, because a translation-only tracker lags behind the
        image expansion of a forward-moving camera
    :param klt_pyramid_levels: pyramid levels of the KLT tracker
    :param klt_subpixel_window_px: half side of the window in which each tracked point is re-localised onto its
        corner after every KLT step (``cv2.cornerSubPix``), so that the error of a long track stops adding up; 0 leaves
        the KLT positions alone
    :param klt_subpixel_max_shift_px: a re-localisation that moves a point further than this is ignored
    :param klt_affine_iterations: Gauss-Newton iterations of an affine Lucas-Kanade refinement of each KLT track at full
        resolution (the window's translation and its 2 x 2 deformation, against the previous frame's window). The
        translation-only KLT is biased on the ground, whose image stretches and shears from frame to frame near the
        car: on the hard presets its flows there came out about 0.3 % short (on flat ground 0.9 %), and so did the
        path. Off (0) by default: the refinement removes that bias, but with the mounting errors of the synthetic
        sequences it lowered t_err on some and raised it on others (docs/limo.md, "Affine track refinement"), and it
        costs about 34 ms per frame at KITTI's resolution (6 iterations)
    :param border_margin_px: a track that lands within this many pixels of the image's edge ends there, and no corner
        is detected there. Near the edge the KLT window reaches past the image, whose replicated border does not move,
        and those tracks come out short: on the hard preset ``00h`` (true calibration, exact depths) the tracks within
        20 px of the edge were 0.8-1.5 % short of their flow, the others 0.05-0.5 % (docs/results/limo_shortfall.md).
        In pixels of the image given. Off (0) by default, as the affine refinement, for the same reason
    :param max_forward_backward_px: a track is dropped when tracking back lands further than this from its start
    :param flow_neighbours: neighbours compared in the flow-based outlier rejection
    :param flow_outlier_px: a feature whose flow differs from its neighbours' median flow by more than this and points
        elsewhere (see ``flow_outlier_angle_deg``) is an outlier
    :param flow_outlier_angle_deg: largest angle between a feature's flow and its neighbours' median flow
    :param min_tracked_features: tracking is lost when fewer features than this are tracked into a frame
    :param normalise_images: what each image goes through before corner detection and KLT, so that a change of
        exposure between two frames does not break KLT's brightness constancy. ``gain``: scaled and shifted to a
        mean of 128 and a standard deviation of 48 grey levels (a global gain and bias cancel); ``clahe``: that, then
        OpenCV's contrast-limited adaptive histogram equalisation (clip limit 2, 8 x 8 tiles), which raises the
        contrast of faint texture; ``none``: the image as read
    """

    group: ClassVar[str] = "tracking"

    max_features: int = _p(1200, ge=1)
    feature_quality: float = _p(0.005, gt=0.0, le=1.0)
    feature_min_distance_px: int = _p(9, ge=1)
    klt_window_px: int = _p(11, ge=3)
    klt_pyramid_levels: int = _p(4, ge=1)
    klt_subpixel_window_px: int = _p(0, ge=0)
    klt_subpixel_max_shift_px: float = _p(1.0, gt=0.0)
    klt_affine_iterations: int = _p(0, ge=0)
    border_margin_px: float = _p(0.0, ge=0.0)
    max_forward_backward_px: float = _p(1.0, gt=0.0)
    flow_neighbours: int = _p(8, ge=1)
    flow_outlier_px: float = _p(3.0, ge=0.0)
    flow_outlier_angle_deg: float = _p(30.0, ge=0.0, le=180.0)
    min_tracked_features: int = _p(10, ge=1)
    normalise_images: str = _p("gain", choices=("none", "gain", "clahe"))

    def _check(self) -> None:
        if self.klt_window_px % 2 == 0:
            raise ValueError(f"tracking.klt_window_px={self.klt_window_px!r} must be odd (a window centred on the point)")


@dataclass(frozen=True, kw_only=True)
class SemanticsConfig(_Group):
    """
    Semantic labels (Cityscapes ids, ``limo_py/labels.py``) and the moving-object judge (``limo_py/moving_objects.py``).

    :param dynamic_window_px: half side of the label neighbourhood scanned around each feature
    :param dynamic_fraction: a feature is rejected when more than this fraction of its neighbourhood is dynamic
    :param dynamic_labels: label ids of moving classes (cars, people)
    :param vegetation_labels: label ids of vegetation (weighted by ``landmarks.vegetation_weight``)
    :param ground_labels: label ids of the ground (road, sidewalk, terrain)
    :param moving_object_window_px: half side of the window in which a feature counts as at an object's edge. Each
        connected region of dynamic labels is an object; it is moving when its edge features' median reprojection
        error, under the motion estimated without them, exceeds ``moving_object_px``. Edge features of moving objects
        are left out of the motion and the landmarks (0 turns this off: LIMO's label check alone)
    :param moving_object_px: median reprojection error above which an object is moving
    :param moving_object_min_features: an object with fewer edge features with depth counts as moving
    """

    group: ClassVar[str] = "semantics"

    dynamic_window_px: int = _p(3, ge=0)
    dynamic_fraction: float = _p(0.5, ge=0.0, le=1.0)
    dynamic_labels: tuple[int, ...] = _p(labels.DYNAMIC_LABELS)
    vegetation_labels: tuple[int, ...] = _p(labels.VEGETATION_LABELS)
    ground_labels: tuple[int, ...] = _p(labels.GROUND_LABELS)
    moving_object_window_px: int = _p(5, ge=0)
    moving_object_px: float = _p(3.0, gt=0.0)
    moving_object_min_features: int = _p(3, ge=1)


@dataclass(frozen=True, kw_only=True)
class DepthConfig(_Group):
    """
    Depth of a feature from the lidar points around it (``limo_py/depth.py``).

    :param box_width_px: width of the image box around a feature whose lidar points are used (LIMO: 6)
    :param box_height_px: height of that box (LIMO: 9); docs/limo.md says why 8 x 12 here
    :param histogram_bin_m: bin width of the foreground depth histogram
    :param min_foreground_points: fewest foreground points needed for a plane (at least 3)
    :param max_foreground_points: most foreground points (nearest first) searched for the largest triangle
    :param min_triangle_area_px2: smallest area of the largest triangle, measured in the image (scale-free)
    :param min_depth_m: depths below this are rejected
    :param max_depth_m: depths beyond this are rejected (30 m in the dissertation, 100 m in LIMO's config)
    :param max_ray_plane_angle_deg: largest angle between the viewing ray and the local plane's normal
    :param surrounded_by_foreground: accept a local-plane depth only where the feature lies among its foreground
        points in the image (no half-plane through the feature holds them all), so that a feature just past the edge
        of a nearer object does not take that object's depth. Not in LIMO
    :param deskew: motion-compensate each lidar scan before the depths are taken from it (``limo_py.depth.deskew_scan``): a
        rotating lidar measures each point at its own time, implicit in its azimuth (a 10 Hz sweep facing forward at
        the camera's frame time, as KITTI's), and a moving car skews the scan; each point is moved to where it was at
        the frame time under the frame's motion estimate at constant velocity. False takes the scan as instantaneous
    :param lidar_time_offset_s: with ``deskew``, the sweep faces forward this long after the camera's frame time (0
        where the lidar triggers the camera, as in KITTI; a calibration that knows better sets it)
    """

    group: ClassVar[str] = "depth"

    box_width_px: int = _p(8, ge=1)
    box_height_px: int = _p(12, ge=1)
    histogram_bin_m: float = _p(0.3, gt=0.0)
    min_foreground_points: int = _p(3, ge=3)
    max_foreground_points: int = _p(10, ge=3)
    min_triangle_area_px2: float = _p(2.0, ge=0.0)
    min_depth_m: float = _p(1.0, gt=0.0)
    max_depth_m: float = _p(30.0, gt=0.0)
    max_ray_plane_angle_deg: float = _p(85.0, gt=0.0, le=90.0)
    surrounded_by_foreground: bool = _p(True)
    deskew: bool = _p(True)
    lidar_time_offset_s: float = _p(0.0, ge=-0.1, le=0.1)

    def _check(self) -> None:
        if self.max_foreground_points < self.min_foreground_points:
            raise ValueError(
                f"depth.min_foreground_points={self.min_foreground_points!r} must be <= "
                f"depth.max_foreground_points={self.max_foreground_points!r}"
            )
        if self.min_depth_m >= self.max_depth_m:
            raise ValueError(f"depth.min_depth_m={self.min_depth_m!r} must be < depth.max_depth_m={self.max_depth_m!r}")


@dataclass(frozen=True, kw_only=True)
class GroundConfig(_Group):
    """
    The RANSAC ground plane and the depth of ground features (``limo_py/ground.py``).

    :param ransac_threshold_m: inlier distance of the RANSAC ground plane
    :param ransac_iterations: RANSAC hypotheses
    :param min_inlier_fraction: a feature is on the ground when at least this fraction of its box points are ground
        inliers (or its label is a ground label)
    :param max_depth_m: ground depths beyond this are rejected
    :param local_height: intersect each ground feature's ray with the plane moved to the median height of the ground
        points in its depth box (when it has at least ``depth.min_foreground_points``); False uses the frame's plane
    """

    group: ClassVar[str] = "ground"

    ransac_threshold_m: float = _p(0.2, gt=0.0)
    ransac_iterations: int = _p(600, ge=1)
    min_inlier_fraction: float = _p(0.6, ge=0.0, le=1.0)
    max_depth_m: float = _p(30.0, gt=0.0)
    local_height: bool = _p(True)


@dataclass(frozen=True, kw_only=True)
class MotionConfig(_Group):
    """
    Frame-to-frame motion (dissertation eq. 2.1-2.4, ``limo_py/motion.py``).

    :param reprojection_cauchy_px: Cauchy scale of the PnP reprojection residuals
    :param epipolar_cauchy_px: Cauchy scale of the epipolar (Sampson) residuals
    :param min_pnp_points: fewest features with depth for the PnP prior
    :param max_iterations: function evaluations of the motion solver (scipy least_squares, trf)
    """

    group: ClassVar[str] = "motion"

    reprojection_cauchy_px: float = _p(1.6, gt=0.0)
    epipolar_cauchy_px: float = _p(1.0, gt=0.0)
    min_pnp_points: int = _p(6, ge=1)
    max_iterations: int = _p(50, ge=1)


@dataclass(frozen=True, kw_only=True)
class KeyframeConfig(_Group):
    """
    Keyframe selection (dissertation section 2.1.4, ``limo_py/keyframes.py``).

    :param interval_s: time between keyframes (0.3 s)
    :param min_translation_m: frames that moved less than this from the last keyframe are rejected
    :param max_rotation_deg: a rotation above this forces a keyframe
    """

    group: ClassVar[str] = "keyframes"

    interval_s: float = _p(0.3, gt=0.0)
    min_translation_m: float = _p(0.1, ge=0.0)
    max_rotation_deg: float = _p(5.0, gt=0.0)


@dataclass(frozen=True, kw_only=True)
class LandmarkConfig(_Group):
    """
    Landmark selection for the bundle adjustment (dissertation section 2.1.4, ``limo_py/landmarks.py``).

    :param near_depth_m: landmarks nearer than this go to the near bin
    :param middle_depth_m: landmarks nearer than this (and not near) go to the middle bin; the rest are far
    :param max_landmarks_near: most landmarks kept in the near bin (GA gene epsilon_near)
    :param max_landmarks_middle: most landmarks in the middle bin (GA gene epsilon_middle)
    :param max_landmarks_far: most landmarks in the far bin (GA gene epsilon_far)
    :param vegetation_weight: weight mu of the costs of landmarks on vegetation (GA gene mu)
    :param min_observations: fewest keyframes of the window that must see a landmark
    :param selection: which landmarks a full bin keeps. ``limo`` (LIMO's code): the near bin those with the largest
        image flow over the window (the widest observation angle), the middle bin a random choice, the far bin the
        longest tracks. ``longest``: the longest tracks in every bin
    """

    group: ClassVar[str] = "landmarks"

    near_depth_m: float = _p(12.0, gt=0.0)
    middle_depth_m: float = _p(25.0, gt=0.0)
    max_landmarks_near: int = _p(400, ge=0)
    max_landmarks_middle: int = _p(400, ge=0)
    max_landmarks_far: int = _p(400, ge=0)
    vegetation_weight: float = _p(0.9, ge=0.0, le=1.0)
    min_observations: int = _p(2, ge=2)
    selection: str = _p("limo", choices=("limo", "longest"))

    def _check(self) -> None:
        if self.middle_depth_m <= self.near_depth_m:
            raise ValueError(
                f"landmarks.middle_depth_m={self.middle_depth_m!r} must be > landmarks.near_depth_m={self.near_depth_m!r}"
            )


@dataclass(frozen=True, kw_only=True)
class BundleAdjustmentConfig(_Group):
    """
    Keyframe bundle adjustment (dissertation eq. 2.5-2.7, ``limo_py/bundle_adjustment.py``).

    :param enabled: run the keyframe bundle adjustment (False gives frame-to-frame odometry only)
    :param window_keyframes: keyframes in the window (LIMO uses about 12; docs/limo.md says why 5 here)
    :param outlier_rejection_quantile: after the first solve, observations whose reprojection error lies above this
        quantile are dropped and the problem re-solved (GA gene delta; 1 keeps everything)
    :param reprojection_cauchy_px: Cauchy scale of the reprojection cost
    :param depth_cauchy_m: Cauchy scale of the depth cost
    :param scale_weight: w0, weight of the scale cost (eq. 2.6)
    :param reprojection_weight: w1, weight of the reprojection cost
    :param depth_weight: w2, weight of the depth cost
    :param depth_to_plane: the depth cost measures a landmark's distance, along its ray, from the plane its depth came
        from (the local plane or the ground), so that drift of the tracked pixel along the surface leaves it unchanged;
        False compares the landmark's camera z with the depth at the tracked pixel (eq. 2.5)
    :param max_iterations: iterations of each of the two solves (function evaluations for the scipy solver)
    :param solver: ``schur`` (Schur-complement Levenberg-Marquardt) or ``scipy`` (least_squares, trf + lsmr)
    :param motion_prior_weight: weight of a cost on each keyframe pair's translation length (the window's, not only
        the newest pair's as in eq. 2.6): its difference from the length of the frame-to-frame motions' chain between
        the two keyframes, in standard deviations of that length (each frame's from the Gauss-Newton covariance of its
        PnP-epipolar solution, variances added up), Cauchy-robustified at ``motion_prior_cauchy`` of them. Multi-frame
        tracks shortened the window's older pairs on the hard synthetic presets, while the frame-to-frame lengths were
        unbiased (docs/limo.md). 0 leaves it out
    :param motion_prior_cauchy: Cauchy scale of that cost, in standard deviations
    :param motion_prior_min_sigma: floor of the standard deviation, as a fraction of the pair's length
    :param threaded: run each keyframe's landmark selection and adjustment on a second thread while the next frames
        are tracked, as LIMO does (the trajectory is the same to the last bit; ``limo_py/pipeline.py`` says why)
    """

    group: ClassVar[str] = "ba"

    enabled: bool = _p(True)
    window_keyframes: int = _p(5, ge=2)
    outlier_rejection_quantile: float = _p(0.95, ge=0.0, le=1.0)
    reprojection_cauchy_px: float = _p(1.6, gt=0.0)
    depth_cauchy_m: float = _p(0.16, gt=0.0)
    scale_weight: float = _p(100.0, ge=0.0)
    reprojection_weight: float = _p(1.0, gt=0.0)
    depth_weight: float = _p(100.0, ge=0.0)
    depth_to_plane: bool = _p(True)
    max_iterations: int = _p(15, ge=1)
    solver: str = _p("schur", choices=("schur", "scipy"))
    motion_prior_weight: float = _p(1.0, ge=0.0)
    motion_prior_cauchy: float = _p(3.0, gt=0.0)
    motion_prior_min_sigma: float = _p(0.002, gt=0.0)
    threaded: bool = _p(True)


#: The groups of :class:`LimoConfig`, by attribute name.
GROUPS: dict[str, type[_Group]] = {
    cls.group: cls
    for cls in (
        TrackingConfig,
        SemanticsConfig,
        DepthConfig,
        GroundConfig,
        MotionConfig,
        KeyframeConfig,
        LandmarkConfig,
        BundleAdjustmentConfig,
    )
}


@dataclass(frozen=True, kw_only=True)
class LimoConfig:
    """
    Parameters of the LIMO pipeline (dissertation sections 2.1-2.3; LIMO's code, github.com/johannes-graeter/limo).
    Defaults follow the dissertation and LIMO's sources; where they differ, docs/limo.md says which one is used.

    :param tracking: feature tracking
    :param semantics: semantic labels and the moving-object judge
    :param depth: depth from the lidar
    :param ground: the ground plane
    :param motion: frame-to-frame motion
    :param keyframes: keyframe selection
    :param landmarks: landmark selection
    :param ba: bundle adjustment
    :param seed: seed of the random generators (RANSAC, the middle landmark bin)
    """

    tracking: TrackingConfig = dataclasses.field(default_factory=TrackingConfig)
    semantics: SemanticsConfig = dataclasses.field(default_factory=SemanticsConfig)
    depth: DepthConfig = dataclasses.field(default_factory=DepthConfig)
    ground: GroundConfig = dataclasses.field(default_factory=GroundConfig)
    motion: MotionConfig = dataclasses.field(default_factory=MotionConfig)
    keyframes: KeyframeConfig = dataclasses.field(default_factory=KeyframeConfig)
    landmarks: LandmarkConfig = dataclasses.field(default_factory=LandmarkConfig)
    ba: BundleAdjustmentConfig = dataclasses.field(default_factory=BundleAdjustmentConfig)
    seed: int = _p(0, ge=0)

    def __post_init__(self) -> None:
        for name, cls in GROUPS.items():
            if not isinstance(getattr(self, name), cls):
                raise ValueError(f"{name}={getattr(self, name)!r} must be a {cls.__name__}")
        object.__setattr__(self, "seed", _check_field("", _SEED_FIELD, self.seed))

    @staticmethod
    def parameter_names(*, short: bool = False) -> tuple[str, ...]:
        """
        :param short: also list the names that are unique across the groups without their group (``vegetation_weight``)
        :return: every parameter's name, ``group.name`` (and ``seed``)
        """
        dotted = [f"{group}.{f.name}" for group, cls in GROUPS.items() for f in dataclasses.fields(cls)]  # type: ignore[arg-type]
        names = [*dotted, "seed"]
        if short:
            names += [name for name, dotted_names in _short_names().items() if len(dotted_names) == 1]
        return tuple(names)

    def get(self, name: str) -> Any:
        """
        :param name: ``group.name``, a name unique across the groups, ``seed``, or a group's name
        :return: the parameter's value
        :raises ValueError: for an unknown or ambiguous name
        """
        group, leaf = _resolve(name)
        return getattr(self, leaf) if group is None else getattr(getattr(self, group), leaf)

    def replace(self, **changes: Any) -> LimoConfig:
        """
        Return a copy with some parameters changed (validated like the constructor), e.g.
        ``config.replace(vegetation_weight=0.5, **{"ba.solver": "scipy"})``.

        :param changes: parameter names (``group.name``, a name unique across the groups, ``seed``, or a whole group)
            and their new values
        :return: the new configuration
        :raises ValueError: for an unknown or ambiguous name, or an invalid value
        """
        top: dict[str, Any] = {}
        per_group: dict[str, dict[str, Any]] = {}
        for name, value in changes.items():
            group, leaf = _resolve(name)
            if group is None:
                top[leaf] = value
            else:
                per_group.setdefault(group, {})[leaf] = value
        for group, group_changes in per_group.items():
            top[group] = dataclasses.replace(top.get(group, getattr(self, group)), **group_changes)
        return dataclasses.replace(self, **top)

    def ga_parameters(self) -> dict[str, float | int]:
        """:return: the five GA-LIMO hyperparameters of this configuration, by name"""
        return {name: self.get(name) for name in GA_PARAMETERS}


_SEED_FIELD = next(f for f in dataclasses.fields(LimoConfig) if f.name == "seed")


def _short_names() -> dict[str, list[str]]:
    """:return: per parameter name without its group, the groups that have it"""
    groups_of: dict[str, list[str]] = {}
    for group, cls in GROUPS.items():
        for f in dataclasses.fields(cls):  # type: ignore[arg-type]
            groups_of.setdefault(f.name, []).append(group)
    return groups_of


def _resolve(name: str) -> tuple[str | None, str]:
    """:return: (group, name in the group) of a parameter name; (None, name) for ``seed`` and the groups themselves"""
    if name == "seed" or name in GROUPS:
        return None, name
    group, dot, leaf = name.rpartition(".")
    if dot:
        if group in GROUPS and leaf in {f.name for f in dataclasses.fields(GROUPS[group])}:  # type: ignore[arg-type]
            return group, leaf
    else:
        groups = _short_names().get(name, [])
        if len(groups) == 1:
            return groups[0], name
        if groups:
            raise ValueError(
                f"LimoConfig parameter {name!r} is ambiguous; say which: {' or '.join(f'{g}.{name}' for g in groups)}"
            )
    close = difflib.get_close_matches(name, LimoConfig.parameter_names(short=True), n=3)
    hint = f"; did you mean {' or '.join(close)}?" if close else "; see LimoConfig.parameter_names() or docs/limo.md"
    raise ValueError(f"unknown LimoConfig parameter {name!r}{hint}")


def parse_overrides(items: list[str], option: str = "--set") -> dict[str, object]:
    """
    :param items: ``NAME=VALUE`` strings (VALUE as a Python literal, e.g. ``0.9``, ``400``, ``False``, ``'scipy'``;
        a bare word such as ``scipy`` is taken as a string)
    :param option: the command-line option they came from (for the error message)
    :return: the overrides by name, for :meth:`LimoConfig.replace`
    :raises ValueError: for an item without ``=``
    """
    overrides: dict[str, object] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"{option} {item!r} must look like NAME=VALUE, e.g. {option} vegetation_weight=0.5")
        try:
            overrides[name.strip()] = ast.literal_eval(value.strip())
        except (ValueError, SyntaxError):
            overrides[name.strip()] = value.strip()  # a bare word: a string (the parameter's check decides)
    return overrides
