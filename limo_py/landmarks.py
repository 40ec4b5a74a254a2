"""
Landmark selection for the bundle adjustment (dissertation section 2.1.4): landmarks seen in enough keyframes of the
window are initialised (from lidar depth or by triangulation), sorted into near, middle and far bins by depth, and
each bin keeps at most its maximum count. Which ones a full bin keeps follows LIMO's code
(``keyframe_bundle_adjustment/src/landmark_selection_scheme_voxel.cpp``, the scheme its ``mono_lidar`` node runs): the
near bin those with the largest image flow over the window (``chooseNearLmIds``: the widest observation angle, best
for the translation), the middle bin a random choice (``chooseMiddleLmIds``), the far bin the longest tracks
(``chooseFarLmIds``). ``landmarks.selection="longest"`` keeps the longest tracks in every bin. Landmarks on
vegetation get weight mu.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from limo_py.config import LimoConfig
from limo_py.keyframes import Keyframe
from limo_py.se3 import homogeneous

#: Triangulated landmarks need at least this angle between the two viewing rays.
MIN_PARALLAX_DEG = 0.5
#: Triangulated landmarks beyond this depth are dropped as unreliable.
MAX_TRIANGULATED_DEPTH_M = 150.0


@dataclass(frozen=True, kw_only=True)
class LandmarkSet:
    """
    Landmarks and observations for one bundle adjustment.

    :param ids: (L,) track ids
    :param positions: (L, 3) initial world positions
    :param weights: (L,) cost weights (mu for vegetation, 1 otherwise)
    :param bins: (L,) 0 near, 1 middle, 2 far
    :param obs_keyframe: (O,) keyframe index (in the window) of each observation
    :param obs_landmark: (O,) landmark index of each observation
    :param obs_points: (O, 2) observed pixels
    :param obs_depths: (O,) lidar depths (NaN where none)
    :param obs_plane_normals: (O, 3) scaled normals of the planes the depths came from (NaN where there is none): the
        bundle adjustment's depth cost can measure a landmark against its plane rather than along its pixel's ray
    """

    ids: np.ndarray
    positions: np.ndarray
    weights: np.ndarray
    bins: np.ndarray
    obs_keyframe: np.ndarray
    obs_landmark: np.ndarray
    obs_points: np.ndarray
    obs_depths: np.ndarray
    obs_plane_normals: np.ndarray


def _plane_normals(keyframe: Keyframe) -> np.ndarray:
    """A keyframe's scaled plane normals, NaN where it has none (the bundle adjustment then measures along z)."""
    return np.full((len(keyframe.ids), 3), np.nan) if keyframe.plane_normals is None else keyframe.plane_normals


def _back_project(point: np.ndarray, depth: np.ndarray, k_inv: np.ndarray, pose_cw: np.ndarray) -> np.ndarray:
    camera = (homogeneous(point) @ k_inv.T) * depth[:, None]
    rotation, translation = pose_cw[:, :3, :3], pose_cw[:, :3, 3]
    return np.einsum("nji,nj->ni", rotation, camera - translation)


def _triangulate(
    x1: np.ndarray, x2: np.ndarray, pose1: np.ndarray, pose2: np.ndarray, k_inv: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Midpoint triangulation of many point pairs; returns world points and a validity mask."""
    centre1 = -np.einsum("nji,nj->ni", pose1[:, :3, :3], pose1[:, :3, 3])
    centre2 = -np.einsum("nji,nj->ni", pose2[:, :3, :3], pose2[:, :3, 3])
    d1 = np.einsum("nji,nj->ni", pose1[:, :3, :3], homogeneous(x1) @ k_inv.T)
    d2 = np.einsum("nji,nj->ni", pose2[:, :3, :3], homogeneous(x2) @ k_inv.T)
    d1 /= np.linalg.norm(d1, axis=1, keepdims=True)
    d2 /= np.linalg.norm(d2, axis=1, keepdims=True)
    baseline = centre2 - centre1
    b = np.einsum("ij,ij->i", d1, d2)
    e, f = np.einsum("ij,ij->i", d1, baseline), np.einsum("ij,ij->i", d2, baseline)
    denominator = 1.0 - b**2
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (e - b * f) / denominator
        t = (b * e - f) / denominator
    points = 0.5 * (centre1 + s[:, None] * d1 + centre2 + t[:, None] * d2)
    valid = (denominator > np.sin(np.radians(MIN_PARALLAX_DEG)) ** 2) & (s > 0) & (t > 0) & (s < MAX_TRIANGULATED_DEPTH_M)
    return points, valid


def _image_flow(inverse: np.ndarray, points: np.ndarray, n: int) -> np.ndarray:
    """
    :param inverse: (O,) landmark index of each observation, the observations in keyframe order
    :param points: (O, 2) observed pixels
    :param n: number of landmarks
    :return: (n,) each landmark's image flow over the window: the summed pixel distances between its consecutive
        observations (LIMO's ``calcFlow`` without averaging)
    """
    order = np.argsort(inverse, kind="stable")  # per landmark, its observations stay in keyframe order
    landmark, steps = inverse[order], np.linalg.norm(np.diff(points[order], axis=0), axis=1)
    same = landmark[1:] == landmark[:-1]
    return np.bincount(landmark[1:][same], weights=steps[same], minlength=n)


def select_landmarks(
    keyframes: list[Keyframe],
    poses_cw: np.ndarray,
    camera_matrix: np.ndarray,
    config: LimoConfig,
    known_positions: dict[int, np.ndarray],
    rng: np.random.Generator | None = None,
) -> LandmarkSet:
    """
    :param keyframes: the window's keyframes, oldest first
    :param poses_cw: (K, 4, 4) their world-to-camera poses
    :param camera_matrix: 3x3 intrinsics
    :param config: bin limits, maximum counts, selection rule, minimum observations and vegetation weight
    :param known_positions: landmark positions from the previous adjustment, by track id (warm start)
    :param rng: the random choice of the middle bin (``landmarks.selection="limo"``); by default seeded with
        ``config.seed``
    :return: the selected landmarks and their observations
    """
    k_inv = np.linalg.inv(camera_matrix)
    obs_kf = np.concatenate([np.full(len(kf.ids), i) for i, kf in enumerate(keyframes)])
    obs_id = np.concatenate([kf.ids for kf in keyframes])
    obs_pt = np.concatenate([kf.points for kf in keyframes])
    obs_depth = np.concatenate([kf.depths for kf in keyframes])
    obs_label = np.concatenate([kf.labels for kf in keyframes])
    obs_normal = np.concatenate([_plane_normals(kf) for kf in keyframes])
    ids, inverse, counts = np.unique(obs_id, return_inverse=True, return_counts=True)
    empty = LandmarkSet(
        ids=np.zeros(0, np.int64),
        positions=np.zeros((0, 3)),
        weights=np.zeros(0),
        bins=np.zeros(0, np.int64),
        obs_keyframe=np.zeros(0, np.int64),
        obs_landmark=np.zeros(0, np.int64),
        obs_points=np.zeros((0, 2)),
        obs_depths=np.zeros(0),
        obs_plane_normals=np.zeros((0, 3)),
    )
    candidate = counts >= config.landmarks.min_observations
    if not candidate.any():
        return empty

    n = len(ids)
    positions = np.full((n, 3), np.nan)
    # Newest observation with depth per landmark: observations are ordered by keyframe, so the last write wins.
    with_depth = np.isfinite(obs_depth)
    newest_depth_obs = np.full(n, -1)
    newest_depth_obs[inverse[with_depth]] = np.nonzero(with_depth)[0]
    has_depth = newest_depth_obs >= 0
    rows = newest_depth_obs[has_depth]
    positions[has_depth] = _back_project(obs_pt[rows], obs_depth[rows], k_inv, poses_cw[obs_kf[rows]])
    # Without depth: triangulate between the first and the last observation in the window.
    first_obs = np.full(n, -1)
    first_obs[inverse[::-1]] = np.arange(len(obs_id))[::-1]
    last_obs = np.full(n, -1)
    last_obs[inverse] = np.arange(len(obs_id))
    need = candidate & ~has_depth
    if need.any():
        a, b = first_obs[need], last_obs[need]
        points, valid = _triangulate(obs_pt[a], obs_pt[b], poses_cw[obs_kf[a]], poses_cw[obs_kf[b]], k_inv)
        positions[np.nonzero(need)[0][valid]] = points[valid]
    for i in np.nonzero(candidate)[0]:
        known = known_positions.get(int(ids[i]))
        if known is not None:
            positions[i] = known
    usable = candidate & np.all(np.isfinite(positions), axis=1)

    # Depth in the newest keyframe for binning.
    newest = poses_cw[-1]
    depth_now = positions @ newest[2, :3] + newest[2, 3]
    usable &= depth_now > 0
    bins = np.where(depth_now < config.landmarks.near_depth_m, 0, np.where(depth_now < config.landmarks.middle_depth_m, 1, 2))
    limits = (config.landmarks.max_landmarks_near, config.landmarks.max_landmarks_middle, config.landmarks.max_landmarks_far)
    # Ties are broken by track id (older tracks first), so that the choice is deterministic.
    longest_first = np.lexsort((ids, -counts))
    if config.landmarks.selection == "limo":
        rng = np.random.default_rng(config.seed) if rng is None else rng
        orders = (np.lexsort((ids, -_image_flow(inverse, obs_pt, n))), rng.permutation(n), longest_first)
    else:
        orders = (longest_first,) * 3
    keep = np.zeros(n, dtype=bool)
    for bin_index, (limit, order) in enumerate(zip(limits, orders)):
        members = order[(usable & (bins == bin_index))[order]]
        keep[members[:limit]] = True
    if not keep.any():
        return empty

    vegetation = np.bincount(inverse, weights=np.isin(obs_label, config.semantics.vegetation_labels), minlength=n)
    is_vegetation = vegetation / counts > 0.5
    weights = np.where(is_vegetation, config.landmarks.vegetation_weight, 1.0)
    keep &= weights > 0  # a zero weight removes the landmark from the problem
    remap = np.full(n, -1)
    remap[keep] = np.arange(keep.sum())
    obs_keep = keep[inverse]
    return LandmarkSet(
        ids=ids[keep],
        positions=positions[keep],
        weights=weights[keep],
        bins=bins[keep],
        obs_keyframe=obs_kf[obs_keep],
        obs_landmark=remap[inverse[obs_keep]],
        obs_points=obs_pt[obs_keep],
        obs_depths=obs_depth[obs_keep],
        obs_plane_normals=obs_normal[obs_keep],
    )
