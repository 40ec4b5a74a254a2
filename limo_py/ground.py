"""The ground plane from the lidar cloud: RANSAC on points below the camera, refined by least squares."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: The ground is searched among points at least this far below the camera (camera y points down).
MIN_DROP_BELOW_CAMERA_M = 0.8
#: A ground plane whose normal is tilted more than this from the camera's vertical is rejected (a wall).
MAX_TILT_DEG = 20.0
#: Points scored per RANSAC hypothesis; a random subset keeps the hypothesis test cheap.
SCORED_POINTS = 1000


@dataclass(frozen=True, kw_only=True)
class GroundPlane:
    """
    A plane ``normal . X + offset = 0`` in camera coordinates, normal pointing up (negative camera y).

    :param normal: unit normal
    :param offset: plane offset (the camera's height above the plane is ``offset``)
    """

    normal: np.ndarray
    offset: float

    def distance(self, points: np.ndarray) -> np.ndarray:
        """
        :param points: (N, 3) camera-frame points
        :return: (N,) signed distances (positive above the plane)
        """
        return points @ self.normal + self.offset

    def ray_depth(self, rays: np.ndarray, shift: np.ndarray | float = 0.0) -> np.ndarray:
        """
        :param rays: (N, 3) camera rays with z = 1
        :param shift: (N,) or scalar height of the ground under each ray above this plane (m)
        :return: (N,) depth (camera z) where each ray meets the plane raised by ``shift``; NaN for rays not hitting
            it ahead
        """
        denominator = rays @ self.normal
        with np.errstate(divide="ignore", invalid="ignore"):
            depth = (shift - self.offset) / denominator
        return np.where((denominator < -1e-6) & (depth > 0), depth, np.nan)


def fit_ground_plane(
    points: np.ndarray, *, threshold_m: float, iterations: int, max_depth_m: float, rng: np.random.Generator
) -> tuple[GroundPlane, np.ndarray] | None:
    """
    RANSAC ground plane with least-squares refinement.

    :param points: (N, 3) lidar points in camera coordinates
    :param threshold_m: inlier distance
    :param iterations: RANSAC hypotheses
    :param max_depth_m: only points up to this depth (camera z) are used
    :param rng: random generator
    :return: the plane and the inlier mask over ``points``, or None when no plausible ground is found
    """
    candidates = np.nonzero((points[:, 1] > MIN_DROP_BELOW_CAMERA_M) & (points[:, 2] > 0) & (points[:, 2] < max_depth_m))[0]
    if len(candidates) < 10:
        return None
    cand = points[candidates]
    samples = cand[rng.integers(0, len(cand), size=(iterations, 3))]
    normals = np.cross(samples[:, 1] - samples[:, 0], samples[:, 2] - samples[:, 0])
    norms = np.linalg.norm(normals, axis=1)
    valid = norms > 1e-9
    normals = normals[valid] / norms[valid, None]
    normals *= -np.sign(normals[:, 1:2] + 1e-12)  # point up: negative camera y
    upright = -normals[:, 1] > np.cos(np.radians(MAX_TILT_DEG))
    normals, anchors = normals[upright], samples[valid][upright, 0]
    if len(normals) == 0:
        return None
    offsets = -np.einsum("ij,ij->i", normals, anchors)
    scored = cand[rng.choice(len(cand), size=min(SCORED_POINTS, len(cand)), replace=False)]
    counts = (np.abs(scored @ normals.T + offsets) < threshold_m).sum(axis=0)
    best = int(np.argmax(counts))
    inliers = np.abs(cand @ normals[best] + offsets[best]) < threshold_m
    if inliers.sum() < 10:
        return None
    # Least-squares refinement: the plane through the inliers' centroid along their smallest principal axis.
    inlier_points = cand[inliers]
    centroid = inlier_points.mean(axis=0)
    normal = np.linalg.svd(inlier_points - centroid, full_matrices=False)[2][-1]
    normal *= -np.sign(normal[1] + 1e-12)
    plane = GroundPlane(normal=normal, offset=float(-normal @ centroid))
    mask = np.zeros(len(points), dtype=bool)
    mask[candidates] = np.abs(plane.distance(cand)) < threshold_m
    return plane, mask
