"""
Depth for image features from the lidar cloud (dissertation 2.1.2): points in a box around each feature,
foreground segmentation with a depth histogram, a plane through the foreground points spanning the largest
triangle, ray-plane intersection and tests on area, angle and depth. Ground features use the ground plane.
Everything is vectorised over all features of a frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

import numpy as np

from limo_py.config import LimoConfig
from limo_py.ground import GroundPlane
from limo_py.se3 import homogeneous, left_jacobians, rotation_vector, skew

_HISTOGRAM_BINS = 48
#: Time of one turn of the lidar (a 10 Hz Velodyne, as KITTI's HDL-64).
SWEEP_PERIOD_S = 0.1


@dataclass(frozen=True, kw_only=True)
class LidarImage:
    """
    The lidar cloud in camera coordinates and a pixel index of it: for each pixel the nearest point projecting
    into it (-1 for none), so that the points in a box around a feature are one array lookup.

    :param points: (M, 3) points in camera coordinates
    :param index: (H, W) index into ``points``
    :param ground: (M,) mask of ground-plane inliers
    """

    points: np.ndarray
    index: np.ndarray
    ground: np.ndarray


def deskew_scan(
    scan: np.ndarray,
    motion: np.ndarray,
    velo_to_cam: np.ndarray,
    *,
    frame_interval_s: float,
    sweep_period_s: float = SWEEP_PERIOD_S,
    time_offset_s: float = 0.0,
) -> np.ndarray:
    """
    Motion-compensate a rotating lidar's scan: move each point from the lidar's pose when it was measured to its pose
    at the camera's frame time. The time is implicit in the azimuth, as in KITTI's velodyne files: the sweep starts
    behind the car, turns clockwise seen from above and faces forward (lidar +x) at the frame time, so a point at
    azimuth ``a = atan2(y, x)`` was measured ``-a / (2 pi) * sweep_period_s`` after it (KISS-ICP's KITTI loader gives
    the same times as fractions of the sweep), plus ``time_offset_s`` where the lidar's clock is off the camera's.
    The lidar moves at constant velocity along the screw of ``motion`` (interpolated in SE(3)), before and after the
    frame time alike.

    :param scan: (M, >=3) points in the lidar frame (further columns, such as the reflectance, are kept)
    :param motion: 4x4 camera motion over the last frame interval: it maps points of the previous camera frame into
        the current one (as ``estimate_motion`` gives it)
    :param velo_to_cam: 4x4 lidar-to-camera transform
    :param frame_interval_s: time between the two frames ``motion`` spans
    :param sweep_period_s: time of one turn of the lidar
    :param time_offset_s: the sweep faces forward this long after the frame time
    :return: (M, same columns) the points in the lidar frame at the frame time
    :raises ValueError: for a frame interval that is not positive
    """
    if not frame_interval_s > 0:
        raise ValueError(f"{frame_interval_s=} must be > 0 (the time between the frames the motion spans)")
    # The lidar's pose increment over one frame interval, in its own frame: (P_prev^-1 P_cur) seen through Tr.
    increment = np.linalg.inv(velo_to_cam) @ np.linalg.inv(motion) @ velo_to_cam
    omega = rotation_vector(increment[:3, :3])
    v = np.linalg.solve(left_jacobians(omega[None])[0], increment[:3, 3])  # the SE(3) log's translation part
    xyz = scan[:, :3].astype(np.float64)
    # Each point's time as a fraction of the frame interval: exp(s xi) takes it to the frame time.
    s = (time_offset_s - np.arctan2(xyz[:, 1], xyz[:, 0]) / (2.0 * np.pi) * sweep_period_s) / frame_interval_s
    theta = float(np.linalg.norm(omega))
    if theta < 1e-9:  # the series of the coefficients below
        a, b, c = s, s**2 / 2.0, s**3 / 6.0
    else:
        a = np.sin(s * theta) / theta
        b = (1.0 - np.cos(s * theta)) / theta**2
        c = (s * theta - np.sin(s * theta)) / theta**3
    # exp(s xi) X = R(s w) X + V(s w) s v with R(s w) = I + a K + b K^2 and V(s w) s v = s v + b K v + c K^2 v, K = [w]x:
    # one (M, 3) x (3, 3) product per term rather than a 4x4 per point (einsum: see project_lidar).
    k = skew(omega)
    k2 = k @ k
    moved = (
        xyz
        + a[:, None] * np.einsum("ij,nj->ni", k, xyz)
        + b[:, None] * (np.einsum("ij,nj->ni", k2, xyz) + k @ v)
        + s[:, None] * v
        + c[:, None] * (k2 @ v)
    )
    out = scan.copy()
    out[:, :3] = moved.astype(scan.dtype)
    return out


def project_lidar(
    scan: np.ndarray, velo_to_cam: np.ndarray, camera_matrix: np.ndarray, image_size: tuple[int, int], *, min_depth_m: float
) -> np.ndarray:
    """
    :param scan: (M, >=3) lidar points in the lidar frame
    :param velo_to_cam: 4x4 lidar-to-camera transform
    :param camera_matrix: 3x3 intrinsics
    :param image_size: (width, height)
    :param min_depth_m: points nearer than this are dropped
    :return: (K, 3) points in camera coordinates that project into the image
    """
    # einsum rather than a BLAS matmul: multi-threaded BLAS is slower than one core for (M, 3) x (3, 3) products
    # when the cores are busy, and this runs on every scan.
    xyz = scan[:, :3].astype(np.float64)
    depth = np.einsum("nj,j->n", xyz, velo_to_cam[2, :3]) + velo_to_cam[2, 3]
    xyz = xyz[depth > min_depth_m]
    points = np.einsum("ij,nj->ni", velo_to_cam[:3, :3], xyz) + velo_to_cam[:3, 3]
    u = camera_matrix[0, 0] * points[:, 0] / points[:, 2] + camera_matrix[0, 2]
    v = camera_matrix[1, 1] * points[:, 1] / points[:, 2] + camera_matrix[1, 2]
    width, height = image_size
    inside = (u > -0.5) & (u < width - 0.5) & (v > -0.5) & (v < height - 0.5)
    return points[inside]


def index_lidar(points: np.ndarray, camera_matrix: np.ndarray, image_size: tuple[int, int], ground: np.ndarray) -> LidarImage:
    """
    :param points: (M, 3) camera-frame points
    :param camera_matrix: 3x3 intrinsics
    :param image_size: (width, height)
    :param ground: (M,) ground-inlier mask
    :return: the pixel index of the points in front of the camera that fall into the image (nearest point
        wins a pixel)
    """
    width, height = image_size
    ahead = points[:, 2] > 1e-3
    points, ground = points[ahead], ground[ahead]
    u = np.round(camera_matrix[0, 0] * points[:, 0] / points[:, 2] + camera_matrix[0, 2]).astype(np.int64)
    v = np.round(camera_matrix[1, 1] * points[:, 1] / points[:, 2] + camera_matrix[1, 2]).astype(np.int64)
    inside = (u >= 0) & (u < width) & (v >= 0) & (v < height)
    points, ground, u, v = points[inside], ground[inside], u[inside], v[inside]
    index = np.full((height, width), -1, dtype=np.int64)
    # Write far points first so that the nearest point of a pixel is written last and kept.
    order = np.argsort(-points[:, 2])
    index[v[order], u[order]] = order
    return LidarImage(points=points, index=index, ground=ground)


_TRIPLETS_CACHE: dict[int, np.ndarray] = {}


def _triplets(k: int) -> np.ndarray:
    if k not in _TRIPLETS_CACHE:
        _TRIPLETS_CACHE[k] = np.array(list(combinations(range(k), 3)), dtype=np.int64)
    return _TRIPLETS_CACHE[k]


@dataclass(frozen=True, kw_only=True)
class FeatureDepths:
    """
    :param depth: (N,) depth (camera z) per feature, NaN where none was accepted
    :param on_ground: (N,) whether the depth came from the ground plane
    :param plane_normal: (N, 3) normal of the plane the depth came from, scaled so that its dot product with the
        feature's ray (z = 1) is 1; NaN where there is no depth. Then ``depth - plane_normal . X`` is the distance of
        a camera-frame point X from that plane, measured along the ray: zero anywhere on the plane, and the depth
        error for a point on the ray.
    """

    depth: np.ndarray
    on_ground: np.ndarray
    plane_normal: np.ndarray


def _median_height(plane: GroundPlane, points: np.ndarray, ground: np.ndarray) -> np.ndarray:
    """
    The height of the ground around each feature above the frame's plane: the median signed distance of the ground
    points in its box. One plane for the whole frame puts grass a few centimetres below the road, and a ray at a
    grazing angle turns that into a depth error of percents (about 2 % on the synthetic verges, 3 cm low, at 10-30 m).

    :param points: (N, B, 3) the lidar points of each feature's box
    :param ground: (N, B) those that are ground inliers (at least one per row)
    """
    distance = plane.distance(points.reshape(-1, 3)).reshape(ground.shape)
    return np.nanmedian(np.where(ground, distance, np.nan), axis=1)


def _surrounded(features: np.ndarray, points: np.ndarray, foreground: np.ndarray, camera_matrix: np.ndarray) -> np.ndarray:
    """
    Whether each feature lies inside the image hull of its foreground points: either one of them projects within
    half a pixel of it, or the largest angular gap between them, seen from the feature, is below 180 degrees.

    :param features: (N, 2) pixel positions
    :param points: (N, B, 3) camera-frame lidar points of each feature's box
    :param foreground: (N, B) the foreground ones
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        du = camera_matrix[0, 0] * points[:, :, 0] / points[:, :, 2] + camera_matrix[0, 2] - features[:, 0:1]
        dv = camera_matrix[1, 1] * points[:, :, 1] / points[:, :, 2] + camera_matrix[1, 2] - features[:, 1:2]
    covered = (foreground & (du**2 + dv**2 <= 0.25)).any(axis=1)
    angle = np.where(foreground, np.arctan2(dv, du), np.inf)
    first = np.min(angle, axis=1, keepdims=True)
    first = np.where(np.isfinite(first), first, 0.0)
    # The first angle again, one turn on, closes the circle; it also pads the rows' background entries, which then
    # sort last and add gaps of zero.
    turn = first + 2 * np.pi
    angle = np.sort(np.concatenate([np.where(foreground, angle, turn), turn], axis=1), axis=1)
    return covered | (foreground.any(axis=1) & (np.diff(angle, axis=1).max(axis=1) < np.pi))


def estimate_depths(
    features: np.ndarray,
    lidar: LidarImage,
    camera_matrix: np.ndarray,
    config: LimoConfig,
    *,
    ground_plane: GroundPlane | None = None,
    feature_labels: np.ndarray | None = None,
) -> FeatureDepths:
    """
    :param features: (N, 2) pixel positions
    :param lidar: the indexed lidar cloud of the frame
    :param camera_matrix: 3x3 intrinsics
    :param config: box size, histogram, triangle, angle and depth limits
    :param ground_plane: the frame's ground plane, if found
    :param feature_labels: (N,) semantic labels (-1 for unknown), used to recognise ground features
    :return: depths and ground flags
    """
    n = len(features)
    depth = np.full(n, np.nan)
    on_ground = np.zeros(n, dtype=bool)
    plane_normal = np.full((n, 3), np.nan)
    if n == 0:
        return FeatureDepths(depth=depth, on_ground=on_ground, plane_normal=plane_normal)
    height, width = lidar.index.shape
    k_inv = np.linalg.inv(camera_matrix)
    rays = homogeneous(features) @ k_inv.T

    # Points in the box around each feature: (N, B) indices into lidar.points.
    ox, oy = np.meshgrid(
        np.arange(config.depth.box_width_px) - config.depth.box_width_px // 2,
        np.arange(config.depth.box_height_px) - config.depth.box_height_px // 2,
    )
    centre = np.round(features).astype(np.int64)
    xs = np.clip(centre[:, 0:1] + ox.ravel(), 0, width - 1)
    ys = np.clip(centre[:, 1:2] + oy.ravel(), 0, height - 1)
    box = lidar.index[ys, xs]
    present = box >= 0
    safe = np.where(present, box, 0)
    points = lidar.points[safe]
    z = np.where(present, points[:, :, 2], np.inf)

    # Ground features: a ground label, or mostly ground-inlier points in the box.
    count = present.sum(axis=1)
    if ground_plane is not None:
        ground_in_box = present & lidar.ground[safe]
        ground_count = ground_in_box.sum(axis=1)
        ground_fraction = np.where(count > 0, ground_count / np.maximum(count, 1), 0.0)
        is_ground = ground_fraction >= config.ground.min_inlier_fraction
        if feature_labels is not None:
            is_ground |= np.isin(feature_labels, config.semantics.ground_labels)
        height = np.zeros(n)
        if config.ground.local_height:
            shifted = is_ground & (ground_count >= config.depth.min_foreground_points)
            height[shifted] = _median_height(ground_plane, points[shifted], ground_in_box[shifted])
        ground_depth = ground_plane.ray_depth(rays, height)
        ok = is_ground & (ground_depth >= config.depth.min_depth_m) & (ground_depth <= config.ground.max_depth_m)
        depth[ok] = ground_depth[ok]
        plane_normal[ok] = ground_plane.normal / (rays[ok] @ ground_plane.normal)[:, None]
        on_ground = is_ground
    local = ~on_ground & (count >= config.depth.min_foreground_points)
    if not local.any():
        return FeatureDepths(depth=depth, on_ground=on_ground, plane_normal=plane_normal)

    rows = np.nonzero(local)[0]
    z_local, points_local = z[rows], points[rows]
    # Foreground segmentation: histogram of depths relative to the nearest point; the foreground is the first
    # pair of adjacent bins holding enough points for a plane.
    nearest = z_local.min(axis=1, keepdims=True)
    bins = np.floor((z_local - nearest) / config.depth.histogram_bin_m)
    bins = np.where(np.isfinite(bins), np.minimum(bins, _HISTOGRAM_BINS - 1), _HISTOGRAM_BINS - 1).astype(np.int64)
    counts = np.zeros((len(rows), _HISTOGRAM_BINS), dtype=np.int64)
    finite = np.isfinite(z_local)
    np.add.at(counts, (np.repeat(np.arange(len(rows)), z_local.shape[1])[finite.ravel()], bins[finite]), 1)
    pairs = counts[:, :-1] + counts[:, 1:]
    enough = pairs >= config.depth.min_foreground_points
    has_foreground = np.asarray(enough.any(axis=1))
    first = np.argmax(enough, axis=1)
    foreground = finite & ((bins == first[:, None]) | (bins == first[:, None] + 1)) & has_foreground[:, None]

    # Up to K foreground points, nearest first.
    k = config.depth.max_foreground_points
    order = np.argsort(np.where(foreground, z_local, np.inf), axis=1)[:, :k]
    chosen = np.take_along_axis(points_local, order[:, :, None], axis=1)
    chosen_valid = np.take_along_axis(foreground, order, axis=1)
    if chosen.shape[1] < 3:
        return FeatureDepths(depth=depth, on_ground=on_ground, plane_normal=plane_normal)

    # Largest triangle among the chosen points.
    triplets = _triplets(chosen.shape[1])
    a, b, c = chosen[:, triplets[:, 0]], chosen[:, triplets[:, 1]], chosen[:, triplets[:, 2]]
    cross = np.cross(b - a, c - a)
    area = 0.5 * np.linalg.norm(cross, axis=2)
    triplet_valid = chosen_valid[:, triplets].all(axis=2)
    area = np.where(triplet_valid, area, -1.0)
    best = np.argmax(area, axis=1)
    pick = np.arange(len(rows))
    a_best, normal = a[pick, best], cross[pick, best]
    # The triangle's area in the image, in px^2: the scale-free test against degenerate (collinear) triangles.
    tri = chosen[pick[:, None], triplets[best]]
    uv = tri[:, :, :2] / tri[:, :, 2:3] * camera_matrix[0, 0]
    e1, e2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
    image_area = 0.5 * np.abs(e1[..., 0] * e2[..., 1] - e1[..., 1] * e2[..., 0])

    # Ray-plane intersection; rays have z = 1, so the parameter is the depth.
    ray = rays[rows]
    normal_dot_ray = np.einsum("ij,ij->i", normal, ray)
    with np.errstate(divide="ignore", invalid="ignore"):
        plane_depth = np.einsum("ij,ij->i", normal, a_best) / normal_dot_ray
        cos_angle = np.abs(normal_dot_ray) / (np.linalg.norm(normal, axis=1) * np.linalg.norm(ray, axis=1))
    fg_min = np.min(np.where(foreground, z_local, np.inf), axis=1)
    fg_max = np.max(np.where(foreground, z_local, -np.inf), axis=1)
    margin = config.depth.histogram_bin_m
    surrounded: np.ndarray | bool = True
    if config.depth.surrounded_by_foreground:
        surrounded = _surrounded(features[rows], points_local, foreground, camera_matrix)
    accept = (
        has_foreground
        & surrounded
        & (area[pick, best] > 0)
        & (image_area >= config.depth.min_triangle_area_px2)
        & (cos_angle >= np.cos(np.radians(config.depth.max_ray_plane_angle_deg)))
        & (plane_depth >= np.maximum(config.depth.min_depth_m, fg_min - margin))
        & (plane_depth <= np.minimum(config.depth.max_depth_m, fg_max + margin))
    )
    depth[rows[accept]] = plane_depth[accept]
    plane_normal[rows[accept]] = normal[accept] / normal_dot_ray[accept, None]
    return FeatureDepths(depth=depth, on_ground=on_ground, plane_normal=plane_normal)
