"""The synthetic world: a road along a path, buildings, vegetation, parked and moving cars, pedestrians and cyclists
(z up, metres)."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from limo_py import labels
from limo_py.synth import actors, mesh
from limo_py.synth.difficulty import CLEAN
from limo_py.synth.motion import SpeedProfile
from limo_py.synth.presets import ScenePreset
from limo_py.synth.terrain import GRASS_BELOW_ROAD_M, Terrain

#: The world is furnished in chunks of this length, each from its own random stream.
CHUNK_M = 100.0
#: On hilly terrain boxes reach this far below the ground under their centre, so that no slope shows under them.
BURY_M = {"building": 2.0, "small": 0.3}
#: Spacing of the terrain's height-field lattice (m).
TERRAIN_STEP_M = 5.0


class RoadPath:
    """
    A planar path integrated from (length, curvature) segments, sampled every ``spacing`` metres. A closed path
    (a loop) wraps around; an open one continues straight beyond its end.

    :param segments: (length in m, curvature in 1/m) pieces
    :param closed: whether the path is a loop
    :param spacing: sampling step along the path
    :param straight_before: an open path also continues straight before its start (else every s < 0 is its start,
        as the original presets have it)
    """

    def __init__(
        self, segments: tuple[tuple[float, float], ...], *, closed: bool, spacing: float = 0.5, straight_before: bool = False
    ) -> None:
        self.closed = closed
        self.straight_before = straight_before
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
        self._ends, self._curvatures = ends, curvatures

    def at(self, s: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """
        :param s: arc length(s)
        :return: positions (..., 2) and headings (...) at ``s`` (interpolated)
        """
        s = np.asarray(s, dtype=np.float64)
        if self.closed:
            s = np.mod(s, self.length)
        outside = np.clip(s - self.length, 0.0, None)  # signed distance past the ends, along the end's heading
        if self.straight_before:
            outside = outside + np.clip(s, None, 0.0)
        inside = np.clip(s, 0.0, self.length)
        x = np.interp(inside, self.s, self.xy[:, 0])
        y = np.interp(inside, self.s, self.xy[:, 1])
        heading = np.interp(inside, self.s, np.unwrap(self.heading))
        return np.stack([x + outside * np.cos(heading), y + outside * np.sin(heading)], axis=-1), heading

    def distance_to(self, points_xy: np.ndarray) -> np.ndarray:
        """
        :param points_xy: (N, 2) points
        :return: distance of each point to the path's samples
        """
        return self._tree.query(points_xy)[0]

    def nearest_s(self, points_xy: np.ndarray) -> np.ndarray:
        """
        :param points_xy: (N, 2) points
        :return: arc length of the path's sample nearest to each point
        """
        return self.s[self._tree.query(points_xy)[1]]

    def curvature_at(self, s: np.ndarray) -> np.ndarray:
        """
        :param s: arc lengths
        :return: the path's curvature there (0 beyond the ends of an open path)
        """
        s = np.mod(s, self.length) if self.closed else np.asarray(s, dtype=np.float64)
        index = np.searchsorted(self._ends, s, side="right")
        inside = (s >= 0.0) & (index < len(self._ends))
        return np.where(inside, self._curvatures[np.minimum(index, len(self._ends) - 1)], 0.0)


@dataclass(kw_only=True)
class Mover:
    """
    A car, cyclist or pedestrian moving along the path.

    :param body: its mesh in its own frame (x forward, z up, origin on the ground below its centre)
    :param s0: arc length at time 0
    :param speed: speed along the path (negative for the other direction)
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
    Static geometry plus moving cars, pedestrians and cyclists and swaying tree crowns, built deterministically from a
    preset and a seed. The preset's difficulty knobs shape the motion (a speed profile with stops), the terrain
    (slopes, crown, curbs) and what populates the world; with every knob off it is the original clean world.

    :param preset: what the scene holds
    :param seed: random seed
    :param extent_m: path length to furnish (the sequence's driven distance plus margins)
    :param duration_s: instead of ``extent_m``: the sequence's duration, from which the driven distance follows
    """

    def __init__(
        self, preset: ScenePreset, *, seed: int, extent_m: float | None = None, duration_s: float | None = None
    ) -> None:
        if (extent_m is None) == (duration_s is None):
            raise ValueError(f"give exactly one of {extent_m=} and {duration_s=}")
        self.preset = preset
        self.difficulty = preset.difficulty
        self.seed = seed
        # The original presets pile what lies before an open road's start onto its start; kept so for them.
        self.path = RoadPath(preset.segments, closed=preset.closed, straight_before=preset.difficulty != CLEAN)
        self.terrain = self._make_terrain()
        self.profile = self._make_profile()
        if extent_m is None:
            assert duration_s is not None
            if self.profile is None:
                extent_m = preset.speed_mps * (1 + preset.speed_variation) * duration_s
            else:
                extent_m = float(self.profile.distance(duration_s))
        # Chunk-aligned, so that a longer sequence only adds chunks and the shared part of the world is the same.
        furnish_to = self.path.length if preset.closed else CHUNK_M * np.ceil((extent_m + 150.0) / CHUNK_M)
        self.furnish_s = (-CHUNK_M if not preset.closed else 0.0, float(furnish_to))
        standing, walking = self._pedestrians()
        static = [self._ground(), *self._road(), *self._buildings(), *self._street_furniture(), *self._parked_cars()]
        static += [*standing, *self._parked_bicycles()]
        self.static = mesh.concatenate(static)
        self.crowns, self.crown_phase = self._trees()
        self.trunks = mesh.concatenate([c[1] for c in self.crowns]) if self.crowns else None
        self.moving_cars = self._traffic(np.random.default_rng([seed, 99]))
        #: pedestrians walking and cyclists riding (after the cars in every mesh)
        self.movers = walking + self._cyclists()

    def _make_terrain(self) -> Terrain | None:
        d, p = self.difficulty, self.preset
        if d.hill_grade == 0 and d.crown_m == 0 and d.curb_m == 0:
            return None
        return Terrain(
            grade=d.hill_grade,
            wavelength_m=d.hill_wavelength_m,
            crown_m=d.crown_m,
            curb_m=d.curb_m if p.sidewalk_width_m > 0 else 0.0,
            half_width_m=p.road_half_width_m,
            sidewalk_width_m=p.sidewalk_width_m,
            length_m=self.path.length,
            closed=p.closed,
            phase=float(np.random.default_rng([self.seed, 8]).uniform(0.0, 2.0 * np.pi)),
        )

    def _make_profile(self) -> SpeedProfile | None:
        d = self.difficulty
        if d.speed_range_kmh is None:
            return None
        low, high = d.speed_range_kmh
        # Laid out over three laps of a loop, or the open road and 2 km beyond, whatever the sequence's length.
        length = 3.0 * self.path.length if self.preset.closed else self.path.length + 2000.0
        return SpeedProfile(
            self.path,
            length_m=length,
            speed_range_mps=(low / 3.6, high / 3.6),
            stop_spacing_m=d.stop_spacing_m,
            stop_duration_s=d.stop_duration_s,
            rng=np.random.default_rng([self.seed, 6]),
        )

    # -- layout ------------------------------------------------------------------------------------------------
    def _chunks(self, kind: int, side: float) -> Iterator[tuple[float, float, np.random.Generator]]:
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

    def _height(self, s: float, lateral: float) -> float:
        """Height of the surface at (s, lateral): 0 in the flat world."""
        return 0.0 if self.terrain is None else float(self.terrain.height(s, lateral))

    def _bury(self, kind: str) -> float:
        return 0.0 if self.terrain is None else BURY_M[kind]

    def _on_road(self, heading: float, s: float, backwards: bool = False) -> np.ndarray:
        """Rotation of something standing on the road at ``s`` facing along it (or against it): yawed, and pitched
        with the slope."""
        yaw = heading + (np.pi if backwards else 0.0)
        if self.terrain is None:
            return _yaw_matrix(yaw)
        slope = float(self.terrain.slope(s))
        return _yaw_matrix(yaw) @ _pitch_matrix(-np.arctan(-slope if backwards else slope))

    def _clear_of_road(self, xy: np.ndarray, clearance: float) -> bool:
        return bool(np.all(self.path.distance_to(np.atleast_2d(xy)) > clearance))

    def _ground(self) -> mesh.Mesh:
        if self.terrain is not None and self.difficulty.hill_grade > 0:
            return self._hilly_ground()
        # Sized from the whole path, not the furnished part, so that it is the same for every sequence length.
        lo, hi = self.path.xy.min(axis=0) - 300.0, self.path.xy.max(axis=0) + 300.0
        corners = np.array([[lo[0], lo[1], -0.03], [hi[0], lo[1], -0.03], [hi[0], hi[1], -0.03], [lo[0], hi[1], -0.03]])
        return mesh.Mesh(
            vertices=corners,
            triangles=np.array([[0, 1, 2], [0, 2, 3]]),
            **mesh.uniform_attributes(2, labels.TERRAIN, mesh.GRASS, 1, np.zeros(3), np.eye(3)),
        )

    def _hilly_ground(self) -> mesh.Mesh:
        """A height field over the furnished road plus 300 m, each lattice vertex at the elevation of the nearest road
        point (the lattice is aligned to multiples of its step, so a longer sequence shares the same vertices)."""
        assert self.terrain is not None
        xy, _ = self._frame(self._samples(TERRAIN_STEP_M), 0.0)
        lo = np.floor((xy.min(axis=0) - 300.0) / TERRAIN_STEP_M) * TERRAIN_STEP_M
        hi = np.ceil((xy.max(axis=0) + 300.0) / TERRAIN_STEP_M) * TERRAIN_STEP_M
        gx, gy = np.arange(lo[0], hi[0] + 1.0, TERRAIN_STEP_M), np.arange(lo[1], hi[1] + 1.0, TERRAIN_STEP_M)
        x, y = np.meshgrid(gx, gy)
        points = np.c_[x.ravel(), y.ravel()]
        z = self.terrain.elevation(self.path.nearest_s(points)) - GRASS_BELOW_ROAD_M
        nx, ny = len(gx), len(gy)
        corner = (np.arange(ny - 1)[:, None] * nx + np.arange(nx - 1)[None, :]).ravel()
        triangles = np.concatenate([np.c_[corner, corner + 1, corner + nx + 1], np.c_[corner, corner + nx + 1, corner + nx]])
        return mesh.Mesh(
            vertices=np.c_[points, z],
            triangles=triangles,
            **mesh.uniform_attributes(len(triangles), labels.TERRAIN, mesh.GRASS, 1, np.zeros(3), np.eye(3)),
        )

    def _strip(
        self,
        laterals: np.ndarray,
        label: int,
        kind: int,
        seed: int,
        param_lane: float,
        z_offsets: np.ndarray | None = None,
    ) -> mesh.Mesh:
        """
        A surface along the road through the lateral offsets ``laterals`` (monotonic, or equal for a curb's face),
        every 2 m; on terrain each column at the elevation plus its surface offset (or ``z_offsets``).
        """
        s = self._samples(2.0)
        n = len(s)
        center, heading = self._frame(s, 0.0)
        columns = [self._frame(s, lateral)[0] for lateral in laterals]
        if self.terrain is None:
            heights = [np.zeros(n) for _ in laterals]
        else:
            offsets = self.terrain.surface_offset(laterals) if z_offsets is None else z_offsets
            heights = [self.terrain.elevation(s) + offset for offset in offsets]
        vertices = np.concatenate([np.c_[xy, z] for xy, z in zip(columns, heights)])
        quads = np.arange(n - 1)
        tris = []
        for j in range(len(laterals) - 1):
            lo, hi = quads + j * n, quads + (j + 1) * n
            if laterals[j + 1] > laterals[j]:  # keep triangles facing up
                tris += [np.c_[lo, lo + 1, hi + 1], np.c_[lo, hi + 1, hi]]
            else:
                tris += [np.c_[lo, hi + 1, lo + 1], np.c_[lo, hi, hi + 1]]
        seg = np.tile(quads, len(tris))
        forward = np.stack([np.cos(heading), np.sin(heading), np.zeros(n)], axis=1)
        left = np.stack([-np.sin(heading), np.cos(heading), np.zeros(n)], axis=1)
        axes = np.stack([forward[seg], left[seg], np.tile([0.0, 0.0, 1.0], (len(seg), 1))], axis=1)
        half = self.preset.road_half_width_m
        return mesh.Mesh(
            vertices=vertices,
            triangles=np.concatenate(tris),
            label=np.full(len(seg), label, np.uint8),
            kind=np.full(len(seg), kind, np.uint8),
            seed=np.full(len(seg), seed, np.int64),
            origin=np.c_[center[seg], np.zeros(len(seg))],
            axes=axes,
            param=np.stack([s[seg], np.full(len(seg), param_lane), np.full(len(seg), half)], axis=1),
        )

    def _road(self) -> list[mesh.Mesh]:
        p = self.preset
        half, walk = p.road_half_width_m, p.sidewalk_width_m
        # A crowned road needs columns across it; a flat one two edges.
        across = np.linspace(-half, half, 9) if self.difficulty.crown_m > 0 else np.array([-half, half])
        parts = [self._strip(across, labels.ROAD, mesh.ASPHALT, 2, p.lane_width_m)]
        if walk > 0:
            curb = 0.0 if self.terrain is None else self.terrain.curb_m
            level = None if self.terrain is None else np.array([curb, curb])
            for edges in ([half, half + walk], [-half - walk, -half]):
                parts.append(
                    self._strip(np.array(edges), labels.SIDEWALK, mesh.SIDEWALK_TILES, 3, p.lane_width_m, z_offsets=level)
                )
            if curb > 0:
                # The curbs' faces: road edge up to the sidewalk, sidewalk down to the grass.
                for lateral, bottom in (
                    (half, 0.0),
                    (-half, 0.0),
                    (half + walk, -GRASS_BELOW_ROAD_M),
                    (-half - walk, -GRASS_BELOW_ROAD_M),
                ):
                    face = self._strip(
                        np.array([lateral, lateral]),
                        labels.SIDEWALK,
                        mesh.SIDEWALK_TILES,
                        3,
                        p.lane_width_m,
                        z_offsets=np.array([bottom, curb]),
                    )
                    parts.append(face)
        return parts

    def _buildings(self) -> list[mesh.Mesh]:
        p = self.preset
        if not p.buildings:
            return []
        out = []
        clearance = p.road_half_width_m + p.sidewalk_width_m + 0.5
        bury = self._bury("building")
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
                        base = self._height(s + length / 2, lateral)
                        out.append(
                            mesh.box(
                                center=np.array([*center_xy, base + (height - bury) / 2]),
                                size=(length, depth, height + bury),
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
        bury = self._bury("small")
        if p.pole_spacing_m > 0:
            for side in (-1.0, 1.0):
                for s in np.arange(self.furnish_s[0] + p.pole_spacing_m / 2, self.furnish_s[1], p.pole_spacing_m):
                    lateral = side * (p.road_half_width_m + 0.6)
                    xy, heading = self._frame(np.array(s), lateral)
                    out.append(
                        mesh.box(
                            center=np.array([*xy, self._height(s, lateral) + (5.0 - bury) / 2]),
                            size=(0.25, 0.25, 5.0 + bury),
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
                            center=np.array([*xy, self._height(s + 4.0, lateral) + (0.9 - bury) / 2]),
                            size=(8.0, 0.3, 0.9 + bury),
                            yaw=float(heading),
                            label=labels.POLE,
                            kind=mesh.STRIPES,
                            seed=int(s * 10 + lateral * 1000),  # each segment its own pattern: no 8 m period
                        )
                    )
        return out

    def _trees(self) -> tuple[list[tuple[mesh.Mesh, mesh.Mesh]], np.ndarray]:
        p = self.preset
        trees: list[tuple[mesh.Mesh, mesh.Mesh]] = []
        if p.tree_spacing_m <= 0:
            return trees, np.zeros(0)
        phases = []
        bury = self._bury("small")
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
                        base = self._height(s, lateral)
                        trunk = mesh.box(
                            center=np.array([*xy, base + (height - bury) / 2]),
                            size=(0.35, 0.35, height + bury),
                            yaw=0.0,
                            label=labels.VEGETATION,
                            kind=mesh.BARK,
                            seed=seed,
                        )
                        crown = mesh.blob(
                            center=np.array([*xy, base + height + radius * 0.7]),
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
        out: list[mesh.Mesh] = []
        if p.parked_car_spacing_m <= 0:
            return out
        for side in (-1.0, 1.0):
            for chunk_start, chunk_end, rng in self._chunks(3, side):
                s = chunk_start + rng.uniform(0, p.parked_car_spacing_m)
                while s < chunk_end - 2.5:
                    lateral = side * (p.road_half_width_m - 1.1)
                    xy, heading = self._frame(np.array(s), lateral)
                    rotation = self._on_road(float(heading), s)
                    body = car_mesh(seed=int(rng.integers(1 << 30)), rng=rng)
                    out.append(body.transformed(rotation, np.array([*xy, self._height(s, lateral)])))
                    s += p.parked_car_spacing_m * rng.uniform(0.6, 1.6)
        return out

    def _pedestrians(self) -> tuple[list[mesh.Mesh], list[Mover]]:
        """Pedestrians along the sidewalks: 40 % standing (in the static mesh), the rest walking either way."""
        p, spacing = self.preset, self.difficulty.pedestrian_spacing_m
        standing: list[mesh.Mesh] = []
        walking: list[Mover] = []
        if spacing <= 0 or p.sidewalk_width_m <= 0:
            return standing, walking
        for side in (-1.0, 1.0):
            for chunk_start, chunk_end, rng in self._chunks(4, side):
                s = chunk_start + rng.uniform(0, spacing)
                while s < chunk_end:
                    lateral = side * (p.road_half_width_m + p.sidewalk_width_m * rng.uniform(0.25, 0.85))
                    body = actors.person_mesh(seed=int(rng.integers(1 << 30)), rng=rng)
                    if rng.uniform() < 0.4:
                        xy, heading = self._frame(np.array(s), lateral)
                        yaw = _yaw_matrix(float(heading) + rng.uniform(0.0, 2.0 * np.pi))
                        standing.append(body.transformed(yaw, np.array([*xy, self._height(s, lateral)])))
                    else:
                        speed = rng.uniform(0.9, 1.6) * rng.choice([-1.0, 1.0])
                        walking.append(Mover(body=body, s0=s, speed=speed, lateral=lateral))
                    s += spacing * rng.uniform(0.5, 1.5)
        return standing, walking

    def _cyclists(self) -> list[Mover]:
        """Cyclists riding with the traffic on each side, between the traffic lanes and the parked cars."""
        p = self.preset
        cyclists: list[Mover] = []
        spacing = self.difficulty.cyclist_spacing_m
        if spacing <= 0 or p.sidewalk_width_m <= 0:
            return cyclists  # no cyclists on a highway
        lane_edge = max(abs(lateral) for lateral, _ in p.traffic_lanes) + 0.95
        parked_edge = p.road_half_width_m - 1.1 - 0.95 if p.parked_car_spacing_m > 0 else p.road_half_width_m - 0.3
        offset = (lane_edge + parked_edge) / 2.0
        for side in (-1.0, 1.0):
            for chunk_start, chunk_end, rng in self._chunks(5, side):
                s = chunk_start + rng.uniform(0, spacing)
                while s < chunk_end:
                    body = actors.cyclist_mesh(seed=int(rng.integers(1 << 30)), rng=rng)
                    # Traffic keeps right: the right-hand side (negative lateral) rides along the road.
                    speed = -side * rng.uniform(3.5, 6.5)
                    cyclists.append(Mover(body=body, s0=s, speed=speed, lateral=side * offset))
                    s += spacing * rng.uniform(0.5, 1.5)
        return cyclists

    def _parked_bicycles(self) -> list[mesh.Mesh]:
        p, spacing = self.preset, self.difficulty.bicycle_spacing_m
        out: list[mesh.Mesh] = []
        if spacing <= 0 or p.sidewalk_width_m <= 0:
            return out
        for side in (-1.0, 1.0):
            for chunk_start, chunk_end, rng in self._chunks(6, side):
                s = chunk_start + rng.uniform(0, spacing)
                while s < chunk_end:
                    # In a rack at the sidewalk's outer edge, across it: seen from the road over the parked cars.
                    lateral = side * (p.road_half_width_m + p.sidewalk_width_m - 0.9)
                    xy, heading = self._frame(np.array(s), lateral)
                    body = actors.bicycle_mesh(seed=int(rng.integers(1 << 30)))
                    yaw = _yaw_matrix(float(heading) + np.pi / 2)
                    out.append(body.transformed(yaw, np.array([*xy, self._height(s, lateral)])))
                    s += spacing * rng.uniform(0.5, 1.5)
        return out

    def _traffic(self, rng: np.random.Generator) -> list[Mover]:
        p = self.preset
        cars = []
        lanes = p.traffic_lanes
        top = None if self.difficulty.speed_range_kmh is None else self.difficulty.speed_range_kmh[1] / 3.6
        for k in range(p.moving_cars):
            lateral, direction = lanes[k % len(lanes)]
            # Cars ahead in the ego lane drive faster than the ego car can, so that it never runs into them.
            in_ego_lane = direction > 0 and abs(lateral - p.ego_lateral_m) < 1.0
            if top is None:
                factor = rng.uniform(1.0 + p.speed_variation + 0.1, 1.6) if in_ego_lane else rng.uniform(0.7, 1.25)
                speed = direction * p.speed_mps * factor
            else:
                speed = direction * (top * rng.uniform(1.1, 1.4) if in_ego_lane else p.speed_mps * rng.uniform(0.7, 1.25))
            s0 = rng.uniform(8.0, 90.0) if direction > 0 else rng.uniform(40.0, 40.0 + 40.0 * p.speed_mps)
            cars.append(Mover(body=car_mesh(seed=int(rng.integers(1 << 30)), rng=rng), s0=s0, speed=speed, lateral=lateral))
        return cars

    # -- per frame ---------------------------------------------------------------------------------------------
    def distance_driven(self, time_s: float | np.ndarray) -> float | np.ndarray:
        """
        :param time_s: time(s) since the start
        :return: arc length driven: the speed profile's, or a slow speed oscillation (period 20 s) around the preset's
            speed
        """
        if self.profile is not None:
            return self.profile.distance(time_s)
        p = self.preset
        omega = 2.0 * np.pi / 20.0
        if np.ndim(time_s):
            return p.speed_mps * (time_s + p.speed_variation * (1.0 - np.cos(omega * time_s)) / omega)
        return float(p.speed_mps * (time_s + p.speed_variation * (1.0 - np.cos(omega * time_s)) / omega))

    def body_pose(self, time_s: float) -> np.ndarray:
        """
        :param time_s: time since the start
        :return: 4x4 pose of the car's body frame (x forward, y left, z up, on the ground) in the world,
            with a little pitch and roll from the suspension (and, on terrain, the road's slope and crown)
        """
        if self.terrain is not None or self.profile is not None:
            return self.body_poses(np.array([time_s]))[0]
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

    def body_poses(self, times_s: np.ndarray) -> np.ndarray:
        """
        :param times_s: (N,) times since the start
        :return: (N, 4, 4) body poses as :meth:`body_pose`'s, for many times at once (a lidar sweep's columns)
        """
        t = np.asarray(times_s, dtype=np.float64)
        s = np.asarray(self.distance_driven(t), dtype=np.float64)
        lateral = self.preset.ego_lateral_m
        xy, heading = self._frame(s, lateral)
        pitch = np.radians(0.3) * np.sin(2.0 * np.pi * t / 2.3)
        roll = np.radians(0.2) * np.sin(2.0 * np.pi * t / 3.1 + 1.0)
        z = np.zeros(len(t))
        if self.terrain is not None:
            z = self.terrain.height(s, lateral)
            # Nose up uphill (a negative pitch about y); the left side up where the crown falls to the right.
            pitch = pitch - np.arctan(self.terrain.slope(s))
            roll = roll + np.arctan(self.terrain.cross_slope(lateral))
        cy, sy, cp, sp, cr, sr = np.cos(heading), np.sin(heading), np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
        poses = np.tile(np.eye(4), (len(t), 1, 1))
        # yaw @ pitch @ roll, written out
        poses[:, 0, :3] = np.stack([cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr], axis=1)
        poses[:, 1, :3] = np.stack([sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr], axis=1)
        poses[:, 2, :3] = np.stack([-sp, cp * sr, cp * cr], axis=1)
        poses[:, :3, 3] = np.c_[xy, z]
        return poses

    def crowns_at(self, time_s: float) -> mesh.Mesh | None:
        """
        :param time_s: time since the start
        :return: the tree crowns swayed by the wind (None without trees)
        """
        if not self.crowns:
            return None
        sway = self.preset.vegetation_sway_m * np.sin(2.0 * np.pi * 0.4 * time_s + self.crown_phase)
        parts = []
        for (crown, _), offset, phase in zip(self.crowns, sway, self.crown_phase):
            parts.append(crown.transformed(np.eye(3), np.array([offset * np.cos(phase), offset * np.sin(phase), 0.0])))
        return mesh.concatenate(parts)

    def traffic_at(self, time_s: float) -> mesh.Mesh | None:
        """
        :param time_s: time since the start
        :return: the moving cars, pedestrians and cyclists where they are then (None if there are none)
        """
        movers = self.moving_cars + self.movers
        if not movers:
            return None
        s = np.array([m.s0 + m.speed * time_s for m in movers])
        lateral = np.array([m.lateral for m in movers])
        xy, heading = self._frame(s, lateral)
        parts = []
        for k, mover in enumerate(movers):
            rotation = self._on_road(float(heading[k]), float(s[k]), backwards=mover.speed < 0)
            parts.append(mover.body.transformed(rotation, np.array([*xy[k], self._height(float(s[k]), mover.lateral)])))
        return mesh.concatenate(parts)

    @property
    def static_mesh(self) -> mesh.Mesh:
        """:return: everything that never moves (tree trunks included)"""
        return self.static if self.trunks is None else mesh.concatenate([self.static, self.trunks])

    def mesh_at(self, time_s: float) -> mesh.Mesh:
        """
        :param time_s: time since the start of the sequence
        :return: all geometry at that time (moving cars, pedestrians and cyclists moved, crowns swayed by the wind)
        """
        parts = [self.static_mesh, self.crowns_at(time_s), self.traffic_at(time_s)]
        return mesh.concatenate([part for part in parts if part is not None])


def _yaw_matrix(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _pitch_matrix(pitch: float) -> np.ndarray:
    # As the body's suspension pitch: positive pitch turns the nose (x) down.
    c, s = np.cos(pitch), np.sin(pitch)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
