"""
Scene presets that differ like KITTI 00 (urban loop), 01 (highway, little structure), 04 (straight street) and
05 (residential streets with turns). The original presets (``00``, ``01``, ``04``) are clean renders; the hard ones
(``00h``, ``01h``, ``04h``, ``05h``) turn every difficulty knob on (:mod:`limo_py.synth.difficulty`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from limo_py.synth.difficulty import CLEAN, Difficulty


@dataclass(frozen=True, kw_only=True)
class ScenePreset:
    """
    What a synthetic sequence's world holds and how the car drives through it.

    :param name: preset name (the KITTI sequence it imitates)
    :param segments: the road's (length in m, curvature in 1/m) pieces
    :param closed: whether the road is a loop
    :param speed_mps: mean driving speed
    :param speed_variation: relative amplitude of a slow speed oscillation
    :param road_half_width_m: half width of the asphalt
    :param lane_width_m: lane width (lane markings)
    :param ego_lateral_m: the car's lateral offset from the centreline (positive left)
    :param sidewalk_width_m: sidewalk width on each side (0 for none)
    :param buildings: whether buildings line the road
    :param building_gap_range_m: range of gaps between buildings
    :param building_length_m: range of building lengths along the road
    :param building_height_m: range of building heights
    :param building_setback_m: range of distances from the sidewalk to the facade
    :param tree_spacing_m: mean spacing of trees on each side (0 for none)
    :param tree_offset_m: range of tree distances from the road edge
    :param vegetation_sway_m: amplitude of the wind sway of tree crowns
    :param parked_car_spacing_m: mean spacing of parked cars on each side (0 for none)
    :param moving_cars: number of moving cars
    :param traffic_lanes: (lateral offset, direction +1 or -1) of the traffic lanes
    :param pole_spacing_m: spacing of poles along the sidewalks (0 for none)
    :param guard_rails: highway guard rails and median barrier
    :param kind: the kind of sequence, for reporting: "urban", "street" or "highway"
    :param difficulty: the difficulty knobs (default: all off, a clean render)
    """

    name: str
    segments: tuple[tuple[float, float], ...]
    closed: bool
    speed_mps: float
    speed_variation: float
    road_half_width_m: float
    lane_width_m: float
    ego_lateral_m: float
    sidewalk_width_m: float
    buildings: bool
    building_gap_range_m: tuple[float, float]
    building_length_m: tuple[float, float]
    building_height_m: tuple[float, float]
    building_setback_m: tuple[float, float]
    tree_spacing_m: float
    tree_offset_m: tuple[float, float]
    vegetation_sway_m: float
    parked_car_spacing_m: float
    moving_cars: int
    traffic_lanes: tuple[tuple[float, float], ...]
    pole_spacing_m: float
    guard_rails: bool
    kind: str
    difficulty: Difficulty = CLEAN


def _rounded_rectangle(long_m: float, short_m: float, radius_m: float) -> tuple[tuple[float, float], ...]:
    quarter = (np.pi / 2.0 * radius_m, 1.0 / radius_m)
    return ((long_m, 0.0), quarter, (short_m, 0.0), quarter, (long_m, 0.0), quarter, (short_m, 0.0), quarter)


def _right_angles(legs: tuple[tuple[float, int], ...], radius_m: float, *, closed: bool) -> tuple[tuple[float, float], ...]:
    """
    A road of straight legs joined by 90-degree turns, as through a street grid.

    :param legs: (length between the corners in m, then the turn at its end: +1 left, -1 right, 0 none)
    :param radius_m: radius of the turns
    :param closed: whether the last turn leads back into the first leg (a loop)
    :return: the (length, curvature) segments; each turn takes ``radius_m`` off the legs on either side of it. A
        turn's length is rounded to the road's 0.5 m sampling (``RoadPath``) so that it turns by exactly 90 degrees;
        with a radius of 7 or 14 m that moves its end by less than 1 cm, so a loop closes.
    """
    arc = round(np.pi * radius_m) / 2.0
    segments: list[tuple[float, float]] = []
    previous_turn = legs[-1][1] if closed else 0
    for length, turn in legs:
        segments.append((length - radius_m * (abs(previous_turn) + abs(turn)), 0.0))
        if turn:
            segments.append((arc, turn * np.pi / 2.0 / arc))
        previous_turn = turn
    return tuple(segments)


PRESETS: dict[str, ScenePreset] = {
    # Urban loop with four left turns, buildings, trees, parked cars and traffic both ways.
    "00": ScenePreset(
        name="00",
        segments=_rounded_rectangle(180.0, 110.0, 18.0),
        closed=True,
        speed_mps=8.0,
        speed_variation=0.25,
        road_half_width_m=5.5,
        lane_width_m=3.5,
        ego_lateral_m=-1.75,
        sidewalk_width_m=2.5,
        buildings=True,
        building_gap_range_m=(1.0, 12.0),
        building_length_m=(8.0, 22.0),
        building_height_m=(6.0, 18.0),
        building_setback_m=(0.5, 4.0),
        tree_spacing_m=14.0,
        tree_offset_m=(1.2, 2.2),
        vegetation_sway_m=0.08,
        parked_car_spacing_m=16.0,
        moving_cars=6,
        traffic_lanes=((-1.75, 1.0), (1.75, -1.0)),
        pole_spacing_m=25.0,
        guard_rails=False,
        kind="urban",
    ),
    # Highway: fast, wide, little structure besides rails and sparse trees; depth mostly from the road.
    "01": ScenePreset(
        name="01",
        segments=((300.0, 0.0), (400.0, 1.0 / 900.0), (400.0, 0.0), (600.0, -1.0 / 1200.0), (2000.0, 0.0)),
        closed=False,
        speed_mps=22.0,
        speed_variation=0.1,
        road_half_width_m=11.0,
        lane_width_m=3.6,
        ego_lateral_m=-5.4,
        sidewalk_width_m=0.0,
        buildings=False,
        building_gap_range_m=(0.0, 0.0),
        building_length_m=(0.0, 0.0),
        building_height_m=(0.0, 0.0),
        building_setback_m=(0.0, 0.0),
        tree_spacing_m=30.0,
        tree_offset_m=(6.0, 30.0),
        vegetation_sway_m=0.1,
        parked_car_spacing_m=0.0,
        moving_cars=8,
        traffic_lanes=((-1.8, 1.0), (-9.0, 1.0), (5.4, -1.0), (1.8, -1.0)),
        pole_spacing_m=50.0,
        guard_rails=True,
        kind="highway",
    ),
    # Straight city street lined with buildings, trees and parked cars, with oncoming traffic.
    "04": ScenePreset(
        name="04",
        segments=((3000.0, 0.0),),
        closed=False,
        speed_mps=12.0,
        speed_variation=0.1,
        road_half_width_m=5.5,
        lane_width_m=3.5,
        ego_lateral_m=-1.75,
        sidewalk_width_m=3.0,
        buildings=True,
        building_gap_range_m=(0.5, 6.0),
        building_length_m=(10.0, 25.0),
        building_height_m=(8.0, 22.0),
        building_setback_m=(0.5, 3.0),
        tree_spacing_m=12.0,
        tree_offset_m=(1.5, 2.5),
        vegetation_sway_m=0.08,
        parked_car_spacing_m=14.0,
        moving_cars=6,
        traffic_lanes=((1.75, -1.0), (-1.75, 1.0)),
        pole_spacing_m=30.0,
        guard_rails=False,
        kind="street",
    ),
}

# The hard presets: every difficulty knob on, and roads long enough (at least 800 m) for every devkit segment length.
PRESETS["00h"] = dataclasses.replace(
    PRESETS["00"],
    name="00h",
    # A loop around an L-shaped block: five left turns and one right turn, 1.1 km.
    segments=_right_angles(((300.0, 1), (200.0, 1), (150.0, -1), (150.0, 1), (150.0, 1), (350.0, 1)), 14.0, closed=True),
    difficulty=Difficulty(),
)
PRESETS["01h"] = dataclasses.replace(
    PRESETS["01"],
    name="01h",
    # Highway speeds, no stops; no sidewalks, so neither pedestrians nor cyclists nor curbs.
    difficulty=Difficulty(speed_range_kmh=(60.0, 90.0), stop_spacing_m=0.0, hill_wavelength_m=600.0),
)
PRESETS["04h"] = dataclasses.replace(PRESETS["04"], name="04h", difficulty=Difficulty())
PRESETS["05h"] = dataclasses.replace(
    PRESETS["04"],
    name="05h",
    # Residential streets with left and right turns, narrower sidewalks, more parked cars, 2.2 km.
    segments=_right_angles(
        ((250.0, -1), (180.0, 1), (300.0, 1), (220.0, -1), (260.0, -1), (200.0, 1), (600.0, 0)),
        7.0,
        closed=False,
    ),
    sidewalk_width_m=2.2,
    building_height_m=(6.0, 14.0),
    building_setback_m=(1.0, 5.0),
    tree_spacing_m=10.0,
    parked_car_spacing_m=9.0,
    moving_cars=5,
    kind="urban",
    difficulty=Difficulty(),
)
