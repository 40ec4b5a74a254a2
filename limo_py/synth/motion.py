"""A KITTI-like drive along the road: cruise speeds that change, slowing for curves, stops and starts."""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

#: Largest sideways acceleration in curves (m/s^2): a 12 m radius is taken at about 18 km/h.
LATERAL_ACCEL_MPS2 = 2.0
#: Largest acceleration and braking (m/s^2), as in calm city driving.
ACCEL_MPS2, BRAKE_MPS2 = 1.5, 2.5
#: Range of the distance between changes of the cruise speed (m).
CRUISE_STRETCH_M = (80.0, 250.0)


class CurvedPath(Protocol):
    def curvature_at(self, s: np.ndarray) -> np.ndarray: ...


class SpeedProfile:
    """
    Where the car is along the road at each time, from a speed limit along the road: a cruise speed drawn in
    ``speed_range_mps`` for stretches of 80-250 m, at most ``sqrt(2 m/s^2 / curvature)`` in curves and 0 at stops;
    the car accelerates at up to 1.5 m/s^2, brakes at up to 2.5 m/s^2 and stands still at each stop for a drawn time.
    The profile is laid out along ``length_m`` of road whatever the sequence's length, so a longer sequence extends
    the same drive; beyond it the car keeps its last speed.

    :param path: the road (its curvature)
    :param length_m: road length to lay the profile out on
    :param speed_range_mps: range of the cruise speeds
    :param stop_spacing_m: mean distance between stops (0 for none)
    :param stop_duration_s: range of the time stood still at a stop
    :param rng: random generator for the cruise speeds, stops and their durations
    :param step_m: resolution along the road
    """

    def __init__(
        self,
        path: CurvedPath,
        *,
        length_m: float,
        speed_range_mps: tuple[float, float],
        stop_spacing_m: float,
        stop_duration_s: tuple[float, float],
        rng: np.random.Generator,
        step_m: float = 0.1,
    ) -> None:
        s = np.arange(0.0, length_m + step_m, step_m)
        limit = np.empty_like(s)
        start = 0.0
        while start <= s[-1]:
            end = start + rng.uniform(*CRUISE_STRETCH_M)
            limit[(s >= start) & (s < end)] = rng.uniform(*speed_range_mps)
            start = end
        curvature = np.abs(path.curvature_at(s))
        limit = np.minimum(limit, np.sqrt(LATERAL_ACCEL_MPS2 / np.maximum(curvature, 1e-9)))
        stops: list[tuple[int, float]] = []
        if stop_spacing_m > 0:
            position = stop_spacing_m * rng.uniform(0.5, 1.5)
            while position < s[-1]:
                stops.append((int(round(position / step_m)), float(rng.uniform(*stop_duration_s))))
                position += stop_spacing_m * rng.uniform(0.5, 1.5)
        for index, _ in stops:
            limit[index] = 0.0
        speed = limit.copy()
        # v^2 grows by at most 2 a ds per step forwards (acceleration) and backwards (braking).
        for i in range(1, len(s)):
            speed[i] = min(speed[i], math.sqrt(speed[i - 1] ** 2 + 2.0 * ACCEL_MPS2 * step_m))
        for i in range(len(s) - 2, -1, -1):
            speed[i] = min(speed[i], math.sqrt(speed[i + 1] ** 2 + 2.0 * BRAKE_MPS2 * step_m))
        # Constant acceleration within a step: dt = 2 ds / (v0 + v1), finite next to a stop.
        times = np.concatenate([[0.0], np.cumsum(2.0 * step_m / (speed[:-1] + speed[1:]))])
        # A stop is a second knot at the same place, the dwell later; every later knot is later by the dwell.
        at = np.array([index for index, _ in stops], dtype=np.int64)
        dwell = np.zeros(len(s))
        dwell[at] = [d for _, d in stops]
        arrive = times + np.concatenate([[0.0], np.cumsum(dwell)[:-1]])
        self.knot_s = np.insert(s, at + 1, s[at])
        self.knot_t = np.insert(arrive, at + 1, arrive[at] + dwell[at])
        self.knot_v = np.insert(speed, at + 1, 0.0)
        #: (arc length, duration) of each stop
        self.stops = [(float(s[index]), duration) for index, duration in stops]

    def distance(self, time_s: np.ndarray | float) -> np.ndarray:
        """
        :param time_s: time(s) since the start
        :return: arc length driven at those times
        """
        t = np.asarray(time_s, dtype=np.float64)
        beyond = np.clip(t - self.knot_t[-1], 0.0, None) * self.knot_v[-1]
        return np.interp(t, self.knot_t, self.knot_s) + beyond

    def speed(self, time_s: np.ndarray | float) -> np.ndarray:
        """
        :param time_s: time(s) since the start
        :return: speed (m/s) at those times
        """
        return np.interp(np.asarray(time_s, dtype=np.float64), self.knot_t, self.knot_v)
