"""The sensor rig (KITTI's camera 0, camera 1 and HDL-64-like lidar) and raycast rendering with open3d."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import open3d as o3d

from limo_py import labels
from limo_py.synth import textures
from limo_py.synth.mesh import Mesh

KITTI_WIDTH, KITTI_HEIGHT = 1241, 376
KITTI_FX, KITTI_CX, KITTI_CY = 718.856, 607.1928, 185.2157
KITTI_BASELINE_M = 0.54
#: The lidar's revolution period (s): KITTI's HDL-64 turns at 10 Hz.
SWEEP_PERIOD_S = 0.1
#: Shadow rays start this far off the surface, so that they do not hit it.
SHADOW_OFFSET_M = 0.02

# Camera axes (x right, y down, z forward) in the vehicle body frame (x forward, y left, z up).
BODY_FROM_CAMERA = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


@dataclass(frozen=True, kw_only=True)
class SensorRig:
    """
    Camera and lidar as on the KITTI car. The lidar sits 0.27 m behind and 0.08 m above camera 0.

    :param scale: image resolution relative to KITTI's 1241 x 376 (intrinsics scale with it)
    :param camera_height_m: camera 0 height above the ground
    :param lidar_height_m: lidar height above the ground
    :param lidar_behind_camera_m: lidar distance behind camera 0
    :param beams: lidar beams
    :param azimuth_samples: lidar samples per revolution
    :param elevation_deg: elevation of the top and bottom beams
    :param max_range_m: lidar range
    :param range_noise_m: standard deviation of the lidar range noise
    :param image_noise: standard deviation of the image noise in grey levels
    :param supersampling: rays per pixel side (2 casts 2 x 2 rays per pixel and averages them): a camera
        integrates light over the pixel, and point-sampled edges would jump in whole pixels, costing the tracker
        its sub-pixel accuracy
    """

    scale: float = 1.0
    camera_height_m: float = 1.65
    lidar_height_m: float = 1.73
    lidar_behind_camera_m: float = 0.27
    beams: int = 64
    azimuth_samples: int = 2048
    elevation_deg: tuple[float, float] = (2.0, -24.8)
    max_range_m: float = 120.0
    range_noise_m: float = 0.02
    image_noise: float = 1.5
    supersampling: int = 2

    def __post_init__(self) -> None:
        if not 0.05 <= self.scale <= 2.0:
            raise ValueError(f"scale={self.scale!r} must be in [0.05, 2]")
        if not 1 <= self.supersampling <= 4:
            raise ValueError(f"supersampling={self.supersampling!r} must be in 1..4")
        if self.beams < 2 or self.azimuth_samples < 16:
            raise ValueError(f"beams={self.beams!r} must be >= 2 and azimuth_samples={self.azimuth_samples!r} >= 16")

    @property
    def image_size(self) -> tuple[int, int]:
        """:return: (width, height) in pixels"""
        return round(KITTI_WIDTH * self.scale), round(KITTI_HEIGHT * self.scale)

    @property
    def camera_matrix(self) -> np.ndarray:
        """:return: the 3x3 intrinsics of camera 0 (and camera 1)"""
        # Pixel centres scale about the image origin's corner: u' + 0.5 = s (u + 0.5).
        fx = KITTI_FX * self.scale
        cx = (KITTI_CX + 0.5) * self.scale - 0.5
        cy = (KITTI_CY + 0.5) * self.scale - 0.5
        return np.array([[fx, 0.0, cx], [0.0, fx, cy], [0.0, 0.0, 1.0]])

    @property
    def camera_in_body(self) -> np.ndarray:
        """:return: 4x4 pose of camera 0 in the body frame (origin on the ground below camera 0)"""
        pose = np.eye(4)
        pose[:3, :3] = BODY_FROM_CAMERA
        pose[:3, 3] = [0.0, 0.0, self.camera_height_m]
        return pose

    @property
    def lidar_in_body(self) -> np.ndarray:
        """:return: 4x4 pose of the lidar in the body frame (lidar axes are the body axes)"""
        pose = np.eye(4)
        pose[:3, 3] = [-self.lidar_behind_camera_m, 0.0, self.lidar_height_m]
        return pose

    @property
    def velo_to_cam(self) -> np.ndarray:
        """:return: KITTI's Tr, the 4x4 transform from lidar to camera 0 coordinates"""
        return np.linalg.inv(self.camera_in_body) @ self.lidar_in_body

    def lidar_directions(self) -> np.ndarray:
        """:return: (beams * azimuth_samples, 3) unit ray directions in the lidar frame, beam-major"""
        return _lidar_directions(self)

    def pixel_rays(self) -> np.ndarray:
        """:return: (H * W * supersampling^2, 3) camera-frame ray directions with z = 1 (so the hit distance is the
        depth), the sub-pixel rays of each pixel consecutive"""
        return _pixel_rays(self)


def _tensor(array: np.ndarray) -> o3d.core.Tensor:
    return o3d.core.Tensor.from_numpy(np.ascontiguousarray(array))


# The rays only depend on the (frozen, hashable) rig, so they are computed once per rig.
@lru_cache(maxsize=4)
def _lidar_directions(rig: SensorRig) -> np.ndarray:
    elevation = np.radians(np.linspace(rig.elevation_deg[0], rig.elevation_deg[1], rig.beams))
    azimuth = np.linspace(np.pi, -np.pi, rig.azimuth_samples, endpoint=False)
    el, az = np.meshgrid(elevation, azimuth, indexing="ij")
    return np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=-1).reshape(-1, 3)


@lru_cache(maxsize=4)
def _pixel_rays(rig: SensorRig) -> np.ndarray:
    width, height = rig.image_size
    n = rig.supersampling
    sub = (np.arange(n) + 0.5) / n - 0.5  # sub-pixel offsets around the pixel centre
    v, u, dv, du = np.meshgrid(np.arange(height), np.arange(width), sub, sub, indexing="ij")
    k = rig.camera_matrix
    x, y = (u + du - k[0, 2]) / k[0, 0], (v + dv - k[1, 2]) / k[1, 1]
    return np.stack([x, y, np.ones_like(x)], axis=-1).reshape(-1, 3)


class RaycastFrame:
    """
    One moment of the world, ready for raycasting.

    :param world_mesh: all geometry at this moment
    """

    def __init__(self, world_mesh: Mesh) -> None:
        self.mesh = world_mesh
        self.scene = o3d.t.geometry.RaycastingScene()
        self.scene.add_triangles(
            _tensor(world_mesh.vertices.astype(np.float32)), _tensor(world_mesh.triangles.astype(np.uint32))
        )

    def cast(
        self, origin: np.ndarray, directions: np.ndarray, pixel_angle: float | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """
        :param origin: ray origin in the world
        :param directions: (N, 3) world ray directions
        :param pixel_angle: angular size of a pixel in radians, to band-limit the textures (None: unfiltered)
        :return: hit distance (inf for none, in units of the direction's length), triangle ids, hit points and
            albedo under shading at the hits (zeros where nothing is hit)
        """
        t_hit, triangle, normals = self.hits(origin, directions)
        hit = np.isfinite(t_hit)
        points = origin + directions * np.where(hit, t_hit, 0.0)[:, None]
        brightness = np.zeros(len(directions))
        _, albedo, facing, _ = self.describe(
            points[hit], directions[hit], t_hit[hit], triangle[hit], normals[hit], pixel_angle=pixel_angle, road_contrast=1.0
        )
        brightness[hit] = textures.shade(albedo, facing)
        return t_hit, np.where(hit, triangle, -1), points, brightness

    def hits(self, origins: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        :param origins: (3,) ray origin, or (N, 3) one per ray
        :param directions: (N, 3) world ray directions
        :return: hit distance (inf for none, in units of the direction's length), triangle ids and the triangles'
            normals (as open3d gives them)
        """
        rays = np.empty((len(directions), 6), np.float32)
        rays[:, :3] = origins
        rays[:, 3:] = directions
        result = self.scene.cast_rays(_tensor(rays))
        t_hit = result["t_hit"].numpy().astype(np.float64)
        return t_hit, result["primitive_ids"].numpy().astype(np.int64), result["primitive_normals"].numpy().astype(np.float64)

    def describe(
        self,
        points: np.ndarray,
        directions: np.ndarray,
        t_hit: np.ndarray,
        triangle: np.ndarray,
        normals: np.ndarray,
        *,
        pixel_angle: float | None,
        road_contrast: float,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """
        What rays that hit this frame's triangles see there.

        :param points: (N, 3) hit points
        :param directions: (N, 3) their rays' directions
        :param t_hit: (N,) hit distances
        :param triangle: (N,) triangle ids
        :param normals: (N, 3) the triangles' normals
        :param pixel_angle: angular size of a pixel in radians, to band-limit the textures (None: unfiltered)
        :param road_contrast: contrast of the asphalt's cells (1: the original presets')
        :return: label, albedo, unit normals facing the rays, and whether the hit is glass
        """
        m = self.mesh
        local = np.einsum("nij,nj->ni", m.axes[triangle], points - m.origin[triangle])
        facing = np.sign(np.einsum("ij,ij->i", normals, directions))
        normals = normals * -np.where(facing == 0, 1.0, facing)[:, None]
        footprint = None
        if pixel_angle is not None:
            length = np.linalg.norm(directions, axis=1)
            cos_incidence = np.abs(np.einsum("ij,ij->i", normals, directions)) / length
            footprint = t_hit * length * pixel_angle / np.maximum(cos_incidence, 0.05)
        kind = m.kind[triangle]
        albedo = textures.albedo(kind, local, m.seed[triangle], m.param[triangle], footprint, road_contrast)
        return m.label[triangle], albedo, normals, textures.is_glass(kind, local)

    def occluded(self, origins: np.ndarray, direction: np.ndarray) -> np.ndarray:
        """
        :param origins: (N, 3) ray origins
        :param direction: (3,) the direction of every ray
        :return: (N,) whether something lies along each ray
        """
        rays = np.empty((len(origins), 6), np.float32)
        rays[:, :3] = origins
        rays[:, 3:] = direction
        return self.scene.test_occlusions(_tensor(rays)).numpy().astype(bool)

    def render_camera(
        self, camera_pose: np.ndarray, rig: SensorRig, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        """
        :param camera_pose: 4x4 camera-to-world pose
        :param rig: the sensor rig (intrinsics, resolution, noise)
        :param rng: random generator for the image noise
        :return: the grey image (H, W) uint8 and its per-pixel label image (H, W) uint8
        """
        width, height = rig.image_size
        samples = rig.supersampling**2
        directions = rig.pixel_rays() @ camera_pose[:3, :3].T
        pixel_angle = 1.0 / (rig.camera_matrix[0, 0] * rig.supersampling)
        t_hit, triangle, _, brightness = self.cast(camera_pose[:3, 3], directions, pixel_angle=pixel_angle)
        hit = np.isfinite(t_hit)
        # Sky brightens towards the horizon.
        up = -camera_pose[:3, 1]
        elevation = (directions @ up) / np.linalg.norm(directions, axis=1)
        sky = 0.82 - 0.25 * np.clip(elevation, 0.0, 1.0)
        value = np.where(hit, brightness, sky).reshape(-1, samples).mean(axis=1) * 255.0
        value += rng.normal(0.0, rig.image_noise, len(value))
        image = np.clip(value, 0, 255).astype(np.uint8).reshape(height, width)
        # The label of a pixel is the label of its first sub-pixel ray.
        first = triangle.reshape(-1, samples)[:, 0]
        label_image = (
            np.where(first >= 0, self.mesh.label[np.maximum(first, 0)], labels.SKY).astype(np.uint8).reshape(height, width)
        )
        return image, label_image

    def scan_lidar(self, lidar_pose: np.ndarray, rig: SensorRig, rng: np.random.Generator) -> np.ndarray:
        """
        :param lidar_pose: 4x4 lidar-to-world pose
        :param rig: the sensor rig (beams, range, noise)
        :param rng: random generator for the range noise
        :return: (M, 4) float32 points x, y, z, reflectance in the lidar frame, as in KITTI's .bin files
        """
        local = rig.lidar_directions()
        t_hit, _, _, brightness = self.cast(lidar_pose[:3, 3], local @ lidar_pose[:3, :3].T)
        keep = np.isfinite(t_hit) & (t_hit < rig.max_range_m)
        ranges = t_hit[keep] + rng.normal(0.0, rig.range_noise_m, int(keep.sum()))
        points = local[keep] * ranges[:, None]
        return np.c_[points, np.clip(brightness[keep], 0.0, 1.0)].astype(np.float32)


def trace(
    frames: list[RaycastFrame],
    origins: np.ndarray,
    directions: np.ndarray,
    *,
    pixel_angle: float | None = None,
    road_contrast: float = 1.0,
    shadows: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """
    Cast rays into several layers of the world at once (the static world built once per sequence, the moving things
    per frame) and shade the nearest hits.

    :param frames: the layers
    :param origins: (3,) ray origin, or (N, 3) one per ray
    :param directions: (N, 3) world ray directions
    :param pixel_angle: angular size of a pixel in radians, to band-limit the textures (None: unfiltered)
    :param road_contrast: contrast of the asphalt's cells
    :param shadows: whether the layers cast shadows from the sun onto the hits
    :return: hit distance (inf for none), label (SKY for none), brightness (0 for none) and whether the hit is glass
    """
    n = len(directions)
    cast = [frame.hits(origins, directions) for frame in frames]
    distances = np.stack([t for t, _, _ in cast])
    nearest = np.argmin(distances, axis=0)
    t_hit = distances[nearest, np.arange(n)]
    label, albedo = np.full(n, labels.SKY, np.uint8), np.zeros(n)
    normals, glass = np.zeros((n, 3)), np.zeros(n, bool)
    starts = np.broadcast_to(origins, (n, 3))
    for layer, (frame, (distance, triangle, normal)) in enumerate(zip(frames, cast)):
        # Textures only where this layer is the nearest.
        rays = np.flatnonzero(np.isfinite(t_hit) & (nearest == layer))
        points = starts[rays] + directions[rays] * distance[rays, None]
        label[rays], albedo[rays], normals[rays], glass[rays] = frame.describe(
            points,
            directions[rays],
            distance[rays],
            triangle[rays],
            normal[rays],
            pixel_angle=pixel_angle,
            road_contrast=road_contrast,
        )
    hit = np.isfinite(t_hit)
    lit = None
    if shadows:
        lit = np.ones(len(directions), bool)
        sunward = hit & (normals @ textures.SUN > 0.0)  # the others get no direct sun anyway
        above = starts[sunward] + directions[sunward] * t_hit[sunward, None] + normals[sunward] * SHADOW_OFFSET_M
        lit[sunward] = ~np.any([frame.occluded(above, textures.SUN) for frame in frames], axis=0)
    brightness = np.where(hit, textures.shade(albedo, normals, lit), 0.0)
    return t_hit, label, brightness, glass


def render_radiance(
    frames: list[RaycastFrame], camera_pose: np.ndarray, rig: SensorRig, *, road_contrast: float, shadows: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    :param frames: the world's layers at the frame's time
    :param camera_pose: 4x4 camera-to-world pose
    :param rig: the sensor rig (intrinsics, resolution, supersampling)
    :param road_contrast: contrast of the asphalt's cells
    :param shadows: whether objects cast shadows
    :return: the (H, W) radiance in [0, 1] (before exposure, noise and quantisation), the (H, W) uint8 label image
        and the (H, W) depth (inf for sky)
    """
    width, height = rig.image_size
    samples = rig.supersampling**2
    directions = rig.pixel_rays() @ camera_pose[:3, :3].T
    pixel_angle = 1.0 / (rig.camera_matrix[0, 0] * rig.supersampling)
    t_hit, label, brightness, _ = trace(
        frames, camera_pose[:3, 3], directions, pixel_angle=pixel_angle, road_contrast=road_contrast, shadows=shadows
    )
    up = -camera_pose[:3, 1]
    elevation = (directions @ up) / np.linalg.norm(directions, axis=1)
    sky = 0.82 - 0.25 * np.clip(elevation, 0.0, 1.0)
    radiance = np.where(np.isfinite(t_hit), brightness, sky).reshape(-1, samples).mean(axis=1).reshape(height, width)
    # Label and depth of a pixel are those of its first sub-pixel ray (the rays have z = 1: t_hit is the depth).
    first = np.arange(0, len(directions), samples)
    return radiance, label[first].reshape(height, width), t_hit[first].reshape(height, width)


def sweep_lidar(
    frames: list[RaycastFrame],
    traffic_at: Callable[[float], RaycastFrame | None],
    column_poses: np.ndarray,
    column_times: np.ndarray,
    rig: SensorRig,
    rng: np.random.Generator,
    *,
    dropout: float = 0.0,
    glass_dropout: float = 0.0,
    range_noise_per_m: float = 0.0,
    slices: int = 32,
) -> np.ndarray:
    """
    A lidar scan whose columns (one azimuth, every beam) are each measured at their own time from their own pose,
    each point in the lidar's frame at its time, as a rotating lidar's raw scan is.

    :param frames: the world's layers that do not move during a sweep (the static world, the tree crowns)
    :param traffic_at: the moving cars, pedestrians and cyclists at a time, as a layer (None if there are none); the
        sweep takes them at the middle time of each of ``slices`` slices of it
    :param column_poses: (azimuth_samples, 4, 4) lidar-to-world pose at each column's time
    :param column_times: (azimuth_samples,) each column's time
    :param rig: the sensor rig (beams, range, range noise)
    :param rng: random generator for dropouts and range noise
    :param dropout: fraction of returns lost at random
    :param glass_dropout: fraction of glass hits that return nothing
    :param range_noise_per_m: growth of the range noise's standard deviation with the range
    :param slices: time slices of the sweep for the moving things (1 if every column has the same time)
    :return: (M, 4) float32 points x, y, z, reflectance in the lidar frame, as in KITTI's .bin files
    """
    local = rig.lidar_directions()
    columns = np.arange(len(local)) % rig.azimuth_samples
    slices = 1 if np.ptp(column_times) == 0 else slices
    slice_of_ray = columns * slices // rig.azimuth_samples
    t_hit, brightness, glass = np.empty(len(local)), np.empty(len(local)), np.empty(len(local), bool)
    for k in range(slices):
        rays = np.flatnonzero(slice_of_ray == k)
        poses = column_poses[columns[rays]]
        directions = np.einsum("nij,nj->ni", poses[:, :3, :3], local[rays])
        traffic = traffic_at(float(np.mean(column_times[columns[rays]])))
        layers = frames + ([traffic] if traffic is not None else [])
        t_hit[rays], _, brightness[rays], glass[rays] = trace(layers, poses[:, :3, 3], directions)
    keep = np.isfinite(t_hit) & (t_hit < rig.max_range_m)
    keep &= rng.uniform(size=len(local)) >= dropout
    keep &= ~(glass & (rng.uniform(size=len(local)) < glass_dropout))
    sigma = rig.range_noise_m + range_noise_per_m * t_hit[keep]
    ranges = t_hit[keep] + sigma * rng.standard_normal(int(keep.sum()))
    points = local[keep] * ranges[:, None]
    return np.c_[points, np.clip(brightness[keep], 0.0, 1.0)].astype(np.float32)


def column_times(frame_time_s: float, rig: SensorRig, *, sweep: bool, offset_s: float = 0.0) -> np.ndarray:
    """
    When each column of a scan is measured. The sweep starts behind the car and turns clockwise seen from above
    (azimuth decreasing, as ``lidar_directions``), facing forward at the frame time, as KITTI's HDL-64 does when it
    triggers the camera: a point at azimuth ``atan2(y, x)`` was measured ``-azimuth / (2 pi) * 0.1 s`` after it.

    :param frame_time_s: the frame's (camera's) time
    :param rig: the sensor rig (azimuth samples)
    :param sweep: a rotating sweep (False: every column at once)
    :param offset_s: the lidar clock's offset from the camera's
    :return: (azimuth_samples,) times
    """
    azimuth = np.linspace(np.pi, -np.pi, rig.azimuth_samples, endpoint=False)
    delay = -azimuth / (2.0 * np.pi) * SWEEP_PERIOD_S if sweep else np.zeros(rig.azimuth_samples)
    return frame_time_s + offset_s + delay
