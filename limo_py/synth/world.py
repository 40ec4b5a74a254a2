"""The synthetic world: a road along a path, buildings, vegetation, parked and moving cars (z up, metres)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from limo_py import labels
from limo_py.synth import mesh
from limo_py.synth.presets import ScenePreset

#: The world is furnished in chunks of this length, each from its own random stream.
CHUNK_M = 100.0


class RoadPath:
    """
    A planar path integrated from (length, curvature) segments, sampled every ``spacing`` metres. A closed path
    (a loop) wraps around; an open one continues straight beyond its end.

    :param segments: (length in m, curvature in 1/m) pieces
    :param closed: whether the path is a loop
    :param spacing: sampling step along the path
    """

    def __init__(self, segments: tuple[tuple[float, float], ...], *, closed: bool, spacing: float = 0.5) -> None:
        self.closed = closed
        lengths = np.array([length for length, _ in segments])
        curvatures = np.array([curvature for _, curvature in segments])
        self.length = float(lengths.sum())
        self.s = np.arange(0.0, self.length + spacing, spacing)
        ends = np.cumsum(lengths)
        index = np.minimum(np.searchsorted(ends, self.s, side="right"), len(segments) - 1)
        kappa = curvatures[index]
        self.heading = np.concatenate([[0.0], np.cumsum(kappa[:-1] * spacing)])
        step = np.stack([np.cos(self.heading[:-1]), np.sin(self.heading[:-1])], axis=1) * spacing
        self.xy = np.concatenate([[[0.0, 0.0]], np.cumsum(step, axis=0)])
        self._tree = cKDTree(self.xy)

    def at(self, s: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """
        :param s: arc length(s)
        :return: positions (..., 2) and headings (...) at ``s`` (interpolated)
        """
        s = np.asarray(s, dtype=np.float64)
        if self.closed:
            s = np.mod(s, self.length)
        beyond = np.clip(s - self.length, 0.0, None)
        inside = np.clip(s, 0.0, self.length)
        x = np.interp(inside, self.s, self.xy[:, 0])
        y = np.interp(inside, self.s, self.xy[:, 1])
        heading = np.interp(inside, self.s, np.unwrap(self.heading))
        return np.stack([x + beyond * np.cos(heading), y + beyond * np.sin(heading)], axis=-1), heading

    def distance_to(self, points_xy: np.ndarray) -> np.ndarray:
        """
        :param points_xy: (N, 2) points
        :return: distance of each point to the path's samples
        """
        return self._tree.query(points_xy)[0]


@dataclass(kw_only=True)
class MovingCar:
    """
    A car driving along the path.

    :param body: its mesh in the car frame (x forward, z up, origin on the ground below its centre)
    :param s0: arc length at time 0
    :param speed: speed along the path (negative for oncoming traffic)
    :param lateral: lateral offset from the centreline (positive to the left)
    """

    body: mesh.Mesh
    s0: float
    speed: float
    lateral: float


def car_mesh(*, seed: int, rng: np.random.Generator) -> mesh.Mesh:
    """
    :param seed: texture seed (its paint colour)
    :param rng: random generator for its dimensions
    :return: a car (body and glass cabin) in its own frame
    """
    length, width = rng.uniform(3.9, 4.8), rng.uniform(1.7, 1.9)
    body = mesh.box(
        center=np.array([0.0, 0.0, 0.25 + 0.4]),
        size=(length, width, 0.8),
        yaw=0.0,
        label=labels.CAR,
        kind=mesh.CAR_BODY,
        seed=seed,
    )
    cabin = mesh.box(
        center=np.array([-0.2, 0.0, 1.05 + 0.25]),
        size=(length * 0.55, width * 0.9, 0.5),
        yaw=0.0,
        label=labels.CAR,
        kind=mesh.CAR_GLASS,
        seed=seed,
        top_kind=mesh.CAR_BODY,
    )
    return mesh.concatenate([body, cabin])


class World:
    """
    Static geometry plus moving cars and swaying tree crowns, built deterministically from a preset and a seed.

    :param preset: what the scene holds
    :param seed: random seed
    :param extent_m: path length to furnish (the sequence's driven distance plus margins)
    """

    def __init__(self, preset: ScenePreset, *, seed: int, extent_m: float) -> None:
        self.preset = preset
        self.seed = seed
        self.path = RoadPath(preset.segments, closed=preset.closed)
        # Chunk-aligned, so that a longer sequence only adds chunks and the shared part of the world is the same.
        furnish_to = self.path.length if preset.closed else CHUNK_M * np.ceil((extent_m + 150.0) / CHUNK_M)
        self.furnish_s = (-CHUNK_M if not preset.closed else 0.0, float(furnish_to))
        static = [self._ground(), *self._road(), *self._buildings(), *self._street_furniture(), *self._parked_cars()]
        self.static = mesh.concatenate(static)
        self.crowns, self.crown_phase = self._trees()
        self.trunks = mesh.concatenate([c[1] for c in self.crowns]) if self.crowns else None
        self.moving_cars = self._traffic(np.random.default_rng([seed, 99]))

    # -- layout ------------------------------------------------------------------------------------------------
    def _chunks(self, kind: int, side: float):
        """Chunks of the furnished path, each with its own generator seeded by (seed, kind, side, chunk)."""
        for index, start in enumerate(np.arange(self.furnish_s[0], self.furnish_s[1], CHUNK_M)):
            key = [self.seed, kind, int(side > 0), index + 1000]
            yield float(start), float(min(start + CHUNK_M, self.furnish_s[1])), np.random.default_rng(key)

    def _samples(self, spacing: float) -> np.ndarray:
        return np.arange(self.furnish_s[0], self.furnish_s[1], spacing)

    def _frame(self, s: np.ndarray, lateral: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        xy, heading = self.path.at(s)
        left = np.stack([-np.sin(heading), np.cos(heading)], axis=-1)
        return xy + left * np.asarray(lateral)[..., None], heading

    def _clear_of_road(self, xy: np.ndarray, clearance: float) -> bool:
        return bool(np.all(self.path.distance_to(np.atleast_2d(xy)) > clearance))

    def _ground(self) -> mesh.Mesh:
        # Sized from the whole path, not the furnished part, so that it is the same for every sequence length.
        lo, hi = self.path.xy.min(axis=0) - 300.0, self.path.xy.max(axis=0) + 300.0
        corners = np.array([[lo[0], lo[1], -0.03], [hi[0], lo[1], -0.03], [hi[0], hi[1], -0.03], [lo[0], hi[1], -0.03]])
        return mesh.Mesh(
            vertices=corners,
            triangles=np.array([[0, 1, 2], [0, 2, 3]]),
            **mesh.uniform_attributes(2, labels.TERRAIN, mesh.GRASS, 1, np.zeros(3), np.eye(3)),
        )

    def _strip(self, inner: float, outer: float, label: int, kind: int, seed: int, param_lane: float) -> mesh.Mesh:
        s = self._samples(2.0)
        a, heading = self._frame(s, inner)
        b, _ = self._frame(s, outer)
        center, _ = self._frame(s, 0.0)
        n = len(s)
        vertices = np.concatenate([np.c_[a, np.zeros(n)], np.c_[b, np.zeros(n)]])
        quads = np.arange(n - 1)
        if outer > inner:  # keep triangles facing up
            tris = np.concatenate([np.c_[quads, quads + 1, quads + n + 1], np.c_[quads, quads + n + 1, quads + n]])
        else:
            tris = np.concatenate([np.c_[quads, quads + n + 1, quads + 1], np.c_[quads, quads + n, quads + n + 1]])
        seg = np.concatenate([quads, quads])
        forward = np.stack([np.cos(heading), np.sin(heading), np.zeros(n)], axis=1)
        left = np.stack([-np.sin(heading), np.cos(heading), np.zeros(n)], axis=1)
        axes = np.stack([forward[seg], left[seg], np.tile([0.0, 0.0, 1.0], (len(seg), 1))], axis=1)
        half = self.preset.road_half_width_m
        return mesh.Mesh(
            vertices=vertices,
            triangles=tris,
            label=np.full(len(tris), label, np.uint8),
            kind=np.full(len(tris), kind, np.uint8),
            seed=np.full(len(tris), seed, np.int64),
            origin=np.c_[center[seg], np.zeros(len(seg))],
            axes=axes,
            param=np.stack([s[seg], np.full(len(seg), param_lane), np.full(len(seg), half)], axis=1),
        )

    def _road(self) -> list[mesh.Mesh]:
        p = self.preset
        half, walk = p.road_half_width_m, p.sidewalk_width_m
        parts = [self._strip(-half, half, labels.ROAD, mesh.ASPHALT, 2, p.lane_width_m)]
        if walk > 0:
            parts.append(self._strip(half, half + walk, labels.SIDEWALK, mesh.SIDEWALK_TILES, 3, p.lane_width_m))
            parts.append(self._strip(-half - walk, -half, labels.SIDEWALK, mesh.SIDEWALK_TILES, 3, p.lane_width_m))
        return parts

    def _buildings(self) -> list[mesh.Mesh]:
        p = self.preset
        if not p.buildings:
            return []
        out = []
        clearance = p.road_half_width_m + p.sidewalk_width_m + 0.5
        for side in (-1.0, 1.0):
            for chunk_start, chunk_end, rng in self._chunks(1, side):
                s = chunk_start
                while True:
                    length = rng.uniform(*p.building_length_m)
                    if s + length > chunk_end:
                        break
                    depth = rng.uniform(8.0, 14.0)
                    height = rng.uniform(*p.building_height_m)
                    setback = rng.uniform(*p.building_setback_m)
                    lateral = side * (p.road_half_width_m + p.sidewalk_width_m + setback + depth / 2)
                    center_xy, heading = self._frame(np.array(s + length / 2), lateral)
                    c, sn = np.cos(heading), np.sin(heading)
                    corners = np.array([[a * length / 2, b * depth / 2] for a in (-1, 1) for b in (-1, 1)])
                    corners_xy = corners @ np.array([[c, sn], [-sn, c]]) + center_xy
                    if self._clear_of_road(np.vstack([corners_xy, center_xy]), clearance):
                        out.append(
                            mesh.box(
                                center=np.array([*center_xy, height / 2]),
                                size=(length, depth, height),
                                yaw=float(heading),
                                label=labels.BUILDING,
                                kind=mesh.FACADE,
                                seed=int(rng.integers(1 << 30)),
                            )
                        )
                    s += length + rng.uniform(*p.building_gap_range_m)
        return out

    def _street_furniture(self) -> list[mesh.Mesh]:
        """Poles along the sidewalks and, on highways, guard rails and a median barrier."""
        p = self.preset
        out = []
        if p.pole_spacing_m > 0:
            for side in (-1.0, 1.0):
                for s in np.arange(self.furnish_s[0] + p.pole_spacing_m / 2, self.furnish_s[1], p.pole_spacing_m):
                    xy, heading = self._frame(np.array(s), side * (p.road_half_width_m + 0.6))
                    out.append(
                        mesh.box(
                            center=np.array([*xy, 2.5]),
                            size=(0.25, 0.25, 5.0),
                            yaw=float(heading),
                            label=labels.POLE,
                            kind=mesh.STRIPES,
                            seed=5,
                        )
                    )
        if p.guard_rails:
            for lateral in (-p.road_half_width_m - 0.5, 0.0, p.road_half_width_m + 0.5):
                for s in np.arange(self.furnish_s[0], self.furnish_s[1], 8.0):
                    xy, heading = self._frame(np.array(s + 4.0), lateral)
                    out.append(
                        mesh.box(
                            center=np.array([*xy, 0.45]),
                            size=(8.0, 0.3, 0.9),
                            yaw=float(heading),
                            label=labels.POLE,
                            kind=mesh.STRIPES,
                            seed=int(s * 10 + lateral * 1000),  # each segment its own pattern: no 8 m period
                        )
                    )
        return out

    def _trees(self) -> tuple[list[tuple[mesh.Mesh, mesh.Mesh]], np.ndarray]:
        p = self.preset
        trees = []
        if p.tree_spacing_m <= 0:
            return trees, np.zeros(0)
        phases = []
        for side in (-1.0, 1.0):
            for chunk_start, chunk_end, rng in self._chunks(2, side):
                s = chunk_start + rng.uniform(0, p.tree_spacing_m)
                while s < chunk_end:
                    lateral = side * (p.road_half_width_m + rng.uniform(*p.tree_offset_m))
                    xy, _ = self._frame(np.array(s), lateral)
                    if self._clear_of_road(xy, p.road_half_width_m + 0.8):
                        height = rng.uniform(2.0, 3.5)
                        radius = rng.uniform(1.3, 2.8)
                        seed = int(rng.integers(1 << 30))
                        trunk = mesh.box(
                            center=np.array([*xy, height / 2]),
                            size=(0.35, 0.35, height),
                            yaw=0.0,
                            label=labels.VEGETATION,
                            kind=mesh.BARK,
                            seed=seed,
                        )
                        crown = mesh.blob(
                            center=np.array([*xy, height + radius * 0.7]),
                            radius=radius,
                            label=labels.VEGETATION,
                            kind=mesh.FOLIAGE,
                            seed=seed,
                            rng=rng,
                        )
                        trees.append((crown, trunk))
                        phases.append(rng.uniform(0, 2 * np.pi))
                    s += p.tree_spacing_m * rng.uniform(0.5, 1.5)
        return trees, np.asarray(phases)

    def _parked_cars(self) -> list[mesh.Mesh]:
        p = self.preset
        out = []
        if p.parked_car_spacing_m <= 0:
            return out
        for side in (-1.0, 1.0):
            for chunk_start, chunk_end, rng in self._chunks(3, side):
                s = chunk_start + rng.uniform(0, p.parked_car_spacing_m)
                while s < chunk_end - 2.5:
                    xy, heading = self._frame(np.array(s), side * (p.road_half_width_m - 1.1))
                    rotation = _yaw_matrix(float(heading))
                    out.append(car_mesh(seed=int(rng.integers(1 << 30)), rng=rng).transformed(rotation, np.array([*xy, 0.0])))
                    s += p.parked_car_spacing_m * rng.uniform(0.6, 1.6)
        return out

    def _traffic(self, rng: np.random.Generator) -> list[MovingCar]:
        p = self.preset
        cars = []
        lanes = p.traffic_lanes
        for k in range(p.moving_cars):
            lateral, direction = lanes[k % len(lanes)]
            # Cars ahead in the ego lane drive faster than the ego car can, so that it never runs into them.
            in_ego_lane = direction > 0 and abs(lateral - p.ego_lateral_m) < 1.0
            factor = rng.uniform(1.0 + p.speed_variation + 0.1, 1.6) if in_ego_lane else rng.uniform(0.7, 1.25)
            speed = direction * p.speed_mps * factor
            s0 = rng.uniform(8.0, 90.0) if direction > 0 else rng.uniform(40.0, 40.0 + 40.0 * p.speed_mps)
            cars.append(
                MovingCar(body=car_mesh(seed=int(rng.integers(1 << 30)), rng=rng), s0=s0, speed=speed, lateral=lateral)
            )
        return cars

    # -- per frame ---------------------------------------------------------------------------------------------
    def distance_driven(self, time_s: float) -> float:
        """
        :param time_s: time since the start
        :return: arc length driven, with a slow speed oscillation (period 20 s) around the preset's speed
        """
        p = self.preset
        omega = 2.0 * np.pi / 20.0
        return float(p.speed_mps * (time_s + p.speed_variation * (1.0 - np.cos(omega * time_s)) / omega))

    def body_pose(self, time_s: float) -> np.ndarray:
        """
        :param time_s: time since the start
        :return: 4x4 pose of the car's body frame (x forward, y left, z up, on the ground) in the world,
            with a little pitch and roll from the suspension
        """
        s = self.distance_driven(time_s)
        xy, heading = self._frame(np.array(s), self.preset.ego_lateral_m)
        pitch = np.radians(0.3) * np.sin(2.0 * np.pi * time_s / 2.3)
        roll = np.radians(0.2) * np.sin(2.0 * np.pi * time_s / 3.1 + 1.0)
        cp, sp, cr, sr = np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
        pitch_matrix = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
        roll_matrix = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
        pose = np.eye(4)
        pose[:3, :3] = _yaw_matrix(float(heading)) @ pitch_matrix @ roll_matrix
        pose[:3, 3] = [xy[0], xy[1], 0.0]
        return pose

    def mesh_at(self, time_s: float) -> mesh.Mesh:
        """
        :param time_s: time since the start of the sequence
        :return: all geometry at that time (moving cars moved, crowns swayed by the wind)
        """
        parts = [self.static]
        if self.trunks is not None:
            parts.append(self.trunks)
        sway = self.preset.vegetation_sway_m * np.sin(2.0 * np.pi * 0.4 * time_s + self.crown_phase)
        for (crown, _), offset, phase in zip(self.crowns, sway, self.crown_phase):
            parts.append(crown.transformed(np.eye(3), np.array([offset * np.cos(phase), offset * np.sin(phase), 0.0])))
        for car in self.moving_cars:
            s = car.s0 + car.speed * time_s
            xy, heading = self._frame(np.array(s), car.lateral)
            yaw = float(heading) + (0.0 if car.speed >= 0 else np.pi)
            parts.append(car.body.transformed(_yaw_matrix(yaw), np.array([*xy, 0.0])))
        return mesh.concatenate(parts)


def _yaw_matrix(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
