"""
Feature detection and tracking (viso2-style): images normalised against exposure changes, Shi-Tomasi corners with
non-maximum suppression and sub-pixel refinement, pyramidal KLT tracking with a forward-backward check, optional
re-localisation of the tracked corners, flow-based outlier rejection against the neighbours' flow, and rejection of
features on dynamic semantic classes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from scipy.spatial import cKDTree

from limo_py.config import LimoConfig

#: Stopping rule of OpenCV's sub-pixel corner refinement (20 iterations or a step below 0.01 px).
SUBPIXEL_CRITERIA = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 20, 0.01)
#: Mean and standard deviation (grey levels) of an image after ``normalise_images="gain"``.
NORMALISED_MEAN, NORMALISED_STD = 128.0, 48.0


def normalise_image(image: np.ndarray, method: str) -> np.ndarray:
    """
    :param image: (H, W) grey image, 8 bit
    :param method: ``gain`` (to a mean of 128 and a standard deviation of 48: a global gain and bias cancel), ``clahe``
        (the same, then contrast-limited adaptive histogram equalisation) or ``none``
    :return: the 8-bit image KLT and the corner detector see
    :raises ValueError: for an unknown method
    """
    if method not in ("none", "gain", "clahe"):
        raise ValueError(f"{method=} must be 'none', 'gain' or 'clahe'")
    if method == "none":
        return image
    mean, std = cv2.meanStdDev(image)
    alpha = NORMALISED_STD / max(float(std[0, 0]), 1e-3)
    levels = np.arange(256) * alpha + (NORMALISED_MEAN - alpha * float(mean[0, 0]))
    image = cv2.LUT(image, np.clip(np.round(levels), 0, 255).astype(np.uint8))
    # CLAHE's clip limit makes it depend on the exposure (a 20 % gain change cost half the tracks of a textured pair):
    # equalised after the gain normalisation, it sees the same histogram whatever the exposure.
    return image if method == "gain" else cv2.createCLAHE(clipLimit=2.0, tileGridSize=(8, 8)).apply(image)


@dataclass(frozen=True, kw_only=True)
class TrackedFeatures:
    """
    The features of one frame.

    :param ids: (N,) track ids (a track keeps its id while it is tracked)
    :param points: (N, 2) pixel positions in this frame
    :param previous_points: (N, 2) positions in the previous frame (NaN for features detected in this frame)
    :param labels: (N,) semantic label under each feature (-1 without labels)
    """

    ids: np.ndarray
    points: np.ndarray
    previous_points: np.ndarray
    labels: np.ndarray

    @property
    def tracked(self) -> np.ndarray:
        """:return: boolean mask of features that were also in the previous frame"""
        return ~np.isnan(self.previous_points[:, 0])


def dynamic_fraction(
    label_image: np.ndarray, points: np.ndarray, dynamic_labels: tuple[int, ...], half_window: int
) -> np.ndarray:
    """
    Fraction of dynamic-class pixels in the (2 half_window + 1)^2 neighbourhood of each point.

    :param label_image: (H, W) label ids
    :param points: (N, 2) pixel positions
    :param dynamic_labels: label ids of moving classes
    :param half_window: half side of the neighbourhood
    :return: (N,) fractions in [0, 1]
    """
    mask = np.isin(label_image, dynamic_labels).astype(np.float32)
    size = 2 * half_window + 1
    fraction = cv2.boxFilter(mask, -1, (size, size), normalize=True, borderType=cv2.BORDER_REPLICATE)
    x = np.clip(np.round(points[:, 0]).astype(int), 0, label_image.shape[1] - 1)
    y = np.clip(np.round(points[:, 1]).astype(int), 0, label_image.shape[0] - 1)
    return fraction[y, x]


def flow_outliers(
    previous: np.ndarray, current: np.ndarray, *, neighbours: int, threshold_px: float, max_angle_deg: float
) -> np.ndarray:
    """
    Flow-based outlier rejection against the nearest neighbours (in the previous image): a feature is an outlier
    when its flow differs from their median flow by more than ``threshold_px`` and points in another direction
    (by more than ``max_angle_deg``). Only the direction is compared because the flow's length legitimately
    changes with depth between neighbours at a depth edge (a near road point beside a far tree); a feature that
    barely moves while its neighbours move by more than the threshold is an outlier too (a stuck track).

    :param previous: (N, 2) positions in the previous frame
    :param current: (N, 2) positions in the current frame
    :param neighbours: neighbours compared with
    :param threshold_px: smallest flow difference counted as an outlier
    :param max_angle_deg: largest angle between a feature's flow and its neighbours' median flow
    :return: (N,) boolean outlier mask
    """
    n = len(previous)
    if n <= neighbours:
        return np.zeros(n, dtype=bool)
    flow = current - previous
    _, index = cKDTree(previous).query(previous, k=neighbours + 1)
    median = np.median(flow[index[:, 1:]], axis=1)
    deviation = np.linalg.norm(flow - median, axis=1)
    length, median_length = np.linalg.norm(flow, axis=1), np.linalg.norm(median, axis=1)
    cos_angle = np.einsum("ij,ij->i", flow, median) / np.maximum(length * median_length, 1e-9)
    turned = cos_angle < np.cos(np.radians(max_angle_deg))
    stuck = (length < 0.5) & (median_length > threshold_px)
    return (deviation > threshold_px) & (turned | stuck)


#: An affine refinement that moves a track further than this from the KLT result, or deforms the window by more than
#: ``AFFINE_MAX_DEFORMATION`` (any entry of the 2 x 2 deformation), failed and keeps the KLT result.
AFFINE_MAX_SHIFT_PX, AFFINE_MAX_DEFORMATION = 1.5, 0.5


def within_margin(points: np.ndarray, image_size: tuple[int, int], margin_px: float) -> np.ndarray:
    """
    :param points: (N, 2) pixel positions
    :param image_size: (width, height)
    :param margin_px: distance kept from the image's edge (0: anywhere in the image)
    :return: (N,) whether each point lies at least ``margin_px`` inside the image (pixel centres 0 .. size - 1)
    """
    width, height = image_size
    x, y = points[:, 0], points[:, 1]
    return (x >= margin_px) & (x <= width - 1 - margin_px) & (y >= margin_px) & (y <= height - 1 - margin_px)


def affine_refine(
    previous_image: np.ndarray,
    image: np.ndarray,
    previous: np.ndarray,
    points: np.ndarray,
    *,
    half_window: int,
    iterations: int,
) -> np.ndarray:
    """
    Affine Lucas-Kanade refinement of tracks: for each track, the position ``q`` and 2 x 2 deformation ``D`` that
    minimise ``sum_w (I(q + (1 + D) w) - I_prev(p + w) - mean)^2`` over the (2 half_window + 1)^2 window offsets w
    (Gauss-Newton from the KLT position, D = 0; the mean difference is removed, so a brightness offset cancels).
    A translation-only window matched across a stretching, shearing image (the ground ahead of a forward-moving car)
    is biased; with the deformation estimated, the window's centre maps to the centre.

    :param previous_image: the previous (normalised) image
    :param image: the current (normalised) image
    :param previous: (N, 2) positions in the previous image
    :param points: (N, 2) their KLT positions in the current image
    :param half_window: half side of the window
    :param iterations: Gauss-Newton iterations
    :return: (N, 2) refined positions (the KLT positions where the refinement failed)
    """
    if not len(points) or iterations == 0:
        return points
    image_f = image.astype(np.float32)
    # The image and its gradients as one 3-channel image: one remap samples all three.
    gradient_x = cv2.Scharr(image, cv2.CV_32F, 1, 0, scale=1 / 32)
    stacked = cv2.merge([image_f, gradient_x, cv2.Scharr(image, cv2.CV_32F, 0, 1, scale=1 / 32)])
    offsets = np.arange(-half_window, half_window + 1, dtype=np.float64)
    oy, ox = np.meshgrid(offsets, offsets, indexing="ij")
    wx, wy = ox.ravel(), oy.ravel()
    # J = [gx, gy, gx wx, gx wy, gy wx, gy wy] per window pixel, so J^T J and J^T r are window sums of the gradient
    # products against the monomials of (1, wx, wy): (N, K) x (K, 9) products instead of an (N, K, 6, 6) one.
    basis = np.stack([np.ones_like(wx), wx, wy], axis=1)  # (K, 3)
    monomials = np.stack([basis[:, i] * basis[:, j] for i in range(3) for j in range(3)], axis=1)  # (K, 9)
    # Parameter i of J is (gradient component, basis entry): (x, 1), (y, 1), (x, wx), (x, wy), (y, wx), (y, wy).
    component = np.array([0, 1, 0, 0, 1, 1])
    entry = np.array([0, 0, 1, 2, 1, 2])
    # H[i, j] is the window sum of the gradient product (component i, component j) against monomial (entry i, entry j)
    product = np.array([[0, 1], [1, 2]])[component[:, None], component[None, :]]  # gx gx, gx gy, gy gy
    monomial = 3 * entry[:, None] + entry[None, :]

    def sample(source: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        out = cv2.remap(source, x.astype(np.float32), y.astype(np.float32), cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return out.astype(np.float64)

    previous = previous.astype(np.float64)
    template = sample(previous_image.astype(np.float32), previous[:, 0, None] + wx, previous[:, 1, None] + wy)
    q = points.astype(np.float64).copy()
    d = np.zeros((len(q), 4))  # D = [[d0, d1], [d2, d3]]
    for _ in range(iterations):
        x = q[:, 0, None] + (1.0 + d[:, 0, None]) * wx + d[:, 1, None] * wy
        y = q[:, 1, None] + d[:, 2, None] * wx + (1.0 + d[:, 3, None]) * wy
        values = sample(stacked, x, y)  # (N, K, 3)
        residual = values[:, :, 0] - template
        residual -= residual.mean(axis=1, keepdims=True)
        gx, gy = values[:, :, 1], values[:, :, 2]
        sums = np.stack([gx * gx, gx * gy, gy * gy]) @ monomials  # (3, N, 9)
        hessian = sums[product, :, monomial].transpose(2, 0, 1) + 1e-6 * np.eye(6)  # (N, 6, 6)
        gradient = (np.stack([gx * residual, gy * residual]) @ basis)[component, :, entry].T  # (N, 6)
        step = -np.linalg.solve(hessian, gradient[..., None])[..., 0]
        q += step[:, :2]
        d += step[:, 2:]
    failed = (
        ~np.all(np.isfinite(q), axis=1)
        | (np.linalg.norm(q - points, axis=1) > AFFINE_MAX_SHIFT_PX)
        | (np.abs(d).max(axis=1) > AFFINE_MAX_DEFORMATION)
    )
    return np.where(failed[:, None], points, q).astype(points.dtype)


class FeatureTracker:
    """
    Tracks corners from frame to frame and tops them up with new detections in empty image regions.

    :param config: the pipeline configuration
    """

    def __init__(self, config: LimoConfig) -> None:
        self.config = config
        self._previous_image: np.ndarray | None = None
        self._ids = np.zeros(0, dtype=np.int64)
        self._points = np.zeros((0, 2), dtype=np.float32)
        self._next_id = 0
        self._lk: dict[str, Any] = dict(
            winSize=(config.tracking.klt_window_px, config.tracking.klt_window_px),
            maxLevel=config.tracking.klt_pyramid_levels,
            criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 20, 0.03),
        )

    def track(
        self, image: np.ndarray, label_image: np.ndarray | None = None, predicted: np.ndarray | None = None
    ) -> TrackedFeatures:
        """
        :param image: the new grey frame (8 bit; normalised as ``tracking.normalise_images`` says)
        :param label_image: its per-pixel labels, or None
        :param predicted: (N, 2) predicted positions in the new frame of the previous frame's features (in the
            order of the previous :class:`TrackedFeatures`), the KLT's starting guess; None starts at zero flow
        :return: the features of the new frame
        """
        t, s = self.config.tracking, self.config.semantics
        image = normalise_image(image, t.normalise_images)
        ids = np.zeros(0, dtype=np.int64)
        points = np.zeros((0, 2), dtype=np.float32)
        previous = np.zeros((0, 2), dtype=np.float32)
        if self._previous_image is not None and len(self._points):
            # Start from the motion prior's prediction (zero flow without one): at highway speed the flow near the
            # car exceeds what the pyramid finds from zero, and a tracker started at zero locks onto a wrong match.
            predicts = predicted is not None and len(predicted) == len(self._points) and bool(np.all(np.isfinite(predicted)))
            guess = predicted.astype(np.float32) if predicted is not None and predicts else self._points.copy()
            forward, status, _ = cv2.calcOpticalFlowPyrLK(
                self._previous_image,
                image,
                self._points,
                guess.reshape(-1, 1, 2),
                flags=cv2.OPTFLOW_USE_INITIAL_FLOW,
                **self._lk,
            )
            forward = forward.reshape(-1, 2)
            # Track back from the same guess of the flow: started at zero, the backward pass fails on exactly the
            # large flows the prediction made trackable, and the forward-backward check would drop them.
            back_guess = (forward - (guess - self._points)).reshape(-1, 1, 2)
            backward, status_back, _ = cv2.calcOpticalFlowPyrLK(
                image, self._previous_image, forward, back_guess, flags=cv2.OPTFLOW_USE_INITIAL_FLOW, **self._lk
            )
            backward = backward.reshape(-1, 2)
            height, width = image.shape
            inside = within_margin(forward, (width, height), 0.0)
            round_trip = np.linalg.norm(backward - self._points, axis=1)
            good = (status[:, 0] == 1) & (status_back[:, 0] == 1) & inside & (round_trip < t.max_forward_backward_px)
            ids, points, previous = self._ids[good], forward[good], self._points[good]
            outliers = flow_outliers(
                previous,
                points,
                neighbours=t.flow_neighbours,
                threshold_px=t.flow_outlier_px,
                max_angle_deg=t.flow_outlier_angle_deg,
            )
            ids, points, previous = ids[~outliers], points[~outliers], previous[~outliers]
            points = affine_refine(
                self._previous_image,
                image,
                previous,
                points,
                half_window=t.klt_window_px // 2,
                iterations=t.klt_affine_iterations,
            )
            points = self._relocalise(image, points)
            if t.border_margin_px:  # where the refined track ends
                keep = within_margin(points, (width, height), t.border_margin_px)
                ids, points, previous = ids[keep], points[keep], previous[keep]
        new_points = self._detect(image, points)
        new_ids = np.arange(self._next_id, self._next_id + len(new_points))
        self._next_id += len(new_points)
        ids = np.concatenate([ids, new_ids])
        previous = np.concatenate([previous, np.full((len(new_points), 2), np.nan, np.float32)])
        points = np.concatenate([points, new_points]).astype(np.float32)
        feature_labels = np.full(len(points), -1, dtype=np.int64)
        if label_image is not None and len(points):
            keep = dynamic_fraction(label_image, points, s.dynamic_labels, s.dynamic_window_px) <= s.dynamic_fraction
            ids, points, previous = ids[keep], points[keep], previous[keep]
            x = np.clip(np.round(points[:, 0]).astype(int), 0, image.shape[1] - 1)
            y = np.clip(np.round(points[:, 1]).astype(int), 0, image.shape[0] - 1)
            feature_labels = label_image[y, x].astype(np.int64)
        self._previous_image, self._ids, self._points = image, ids, points
        return TrackedFeatures(
            ids=ids, points=points.astype(np.float64), previous_points=previous.astype(np.float64), labels=feature_labels
        )

    def _relocalise(self, image: np.ndarray, points: np.ndarray) -> np.ndarray:
        """Move each tracked point onto the corner's sub-pixel position in the new image. KLT only adds up
        frame-to-frame shifts, so its error accumulates along a track (viso2 re-detects its corners every frame);
        a refinement that moves further than ``klt_subpixel_max_shift_px`` jumped to another corner and is ignored."""
        t = self.config.tracking
        if t.klt_subpixel_window_px == 0 or not len(points):
            return points
        window = (t.klt_subpixel_window_px, t.klt_subpixel_window_px)
        refined = cv2.cornerSubPix(image, points.reshape(-1, 1, 2).copy(), window, (-1, -1), SUBPIXEL_CRITERIA)
        refined = refined.reshape(-1, 2)
        close = np.linalg.norm(refined - points, axis=1) < t.klt_subpixel_max_shift_px
        return np.where(close[:, None], refined, points).astype(np.float32)

    def _detect(self, image: np.ndarray, existing: np.ndarray) -> np.ndarray:
        t = self.config.tracking
        wanted = t.max_features - len(existing)
        if wanted < t.max_features // 10:  # top up only when a tenth of the budget is free
            return np.zeros((0, 2), np.float32)
        mask = np.zeros(image.shape, np.uint8)
        margin = int(np.ceil(t.border_margin_px))
        mask[margin : image.shape[0] - margin, margin : image.shape[1] - margin] = 255
        for x, y in np.round(existing).astype(int):
            cv2.circle(mask, (int(x), int(y)), t.feature_min_distance_px, 0, -1)
        corners = cv2.goodFeaturesToTrack(
            image,
            maxCorners=wanted,
            qualityLevel=t.feature_quality,
            minDistance=t.feature_min_distance_px,
            mask=mask,
            blockSize=5,
        )
        if corners is None:
            return np.zeros((0, 2), np.float32)
        corners = cv2.cornerSubPix(image, corners, (4, 4), (-1, -1), SUBPIXEL_CRITERIA).reshape(-1, 2)
        if t.border_margin_px:  # the sub-pixel step may move a corner back into the margin
            corners = corners[within_margin(corners, (image.shape[1], image.shape[0]), t.border_margin_px)]
        return corners.astype(np.float32)
