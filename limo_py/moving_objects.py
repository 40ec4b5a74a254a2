"""
Moving objects: dynamic-class pixels grouped into objects, and each object judged parked or moving by whether the
features at its edge follow the ego motion.

LIMO rejects features whose label neighbourhood is mostly dynamic. Corners where a car's outline meets the road
keep the road label, pass that check, and move with the car; rejecting every feature near a car instead loses the
good corners of parked cars. Judging each car by its edge features keeps the second and drops the first.
"""

from __future__ import annotations

import cv2
import numpy as np


def object_map(label_image: np.ndarray, dynamic_labels: tuple[int, ...]) -> np.ndarray:
    """
    :param label_image: (H, W) per-pixel labels
    :param dynamic_labels: label ids of moving classes
    :return: (H, W) int32 object ids: 0 off dynamic classes, 1.. per 8-connected dynamic region
    """
    mask = np.isin(label_image, dynamic_labels).astype(np.uint8)
    _, objects = cv2.connectedComponents(mask, connectivity=8)
    return objects.astype(np.int32)


def touching_object(objects: np.ndarray, points: np.ndarray, half_window: int) -> np.ndarray:
    """
    :param objects: (H, W) object ids from :func:`object_map`
    :param points: (N, 2) pixel positions
    :param half_window: half side of the square scanned around each point
    :return: (N,) the id of an object inside each point's window (the largest id where several are), 0 for none
    """
    if not len(points):
        return np.zeros(0, dtype=np.int32)
    offsets = np.arange(-half_window, half_window + 1)
    height, width = objects.shape
    x = np.clip(np.round(points[:, 0]).astype(int)[:, None, None] + offsets[None, None, :], 0, width - 1)
    y = np.clip(np.round(points[:, 1]).astype(int)[:, None, None] + offsets[None, :, None], 0, height - 1)
    return objects[y, x].reshape(len(points), -1).max(axis=1)


def moving_object_ids(object_ids: np.ndarray, residuals_px: np.ndarray, *, threshold_px: float, min_features: int) -> set[int]:
    """
    The objects whose edge features do not follow the ego motion.

    :param object_ids: (N,) object touched by each feature (0 for none)
    :param residuals_px: (N,) each feature's reprojection error under the motion estimated without object features
        (NaN where there is none: a new feature, or one without depth)
    :param threshold_px: an object whose median residual exceeds this is moving
    :param min_features: an object with fewer residuals than this cannot be judged, and counts as moving
    :return: the ids of the moving objects among those in ``object_ids``
    """
    moving = set()
    for object_id in np.unique(object_ids[object_ids > 0]):
        errors = residuals_px[object_ids == object_id]
        errors = errors[np.isfinite(errors)]
        if len(errors) < min_features or np.median(errors) > threshold_px:
            moving.add(int(object_id))
    return moving
