"""The road's third dimension: a rolling elevation profile (slopes and crests), a crowned road and curbs."""

from __future__ import annotations

import numpy as np

#: The grass lies this far below the road's edge, as in the flat world.
GRASS_BELOW_ROAD_M = 0.03


class Terrain:
    """
    Heights along the road. The elevation is a sinusoid of the arc length (steepest slope ``grade``, crests
    ``wavelength_m`` apart; on a loop the wavelength is rounded so that the loop closes); across the road the surface
    is a parabolic crown ``crown_m`` high at the centreline, and the sidewalks are ``curb_m`` above the road's edge.

    :param grade: steepest slope of the elevation profile
    :param wavelength_m: distance from crest to crest
    :param crown_m: height of the centreline above the road's edges
    :param curb_m: height of the sidewalks above the road's edges
    :param half_width_m: half width of the asphalt
    :param sidewalk_width_m: sidewalk width (0 for none)
    :param length_m: the road's length
    :param closed: whether the road is a loop (else it is level before its start and beyond its end, where
        ``RoadPath`` continues it straight)
    :param phase: phase of the elevation profile (radians)
    """

    def __init__(
        self,
        *,
        grade: float,
        wavelength_m: float,
        crown_m: float,
        curb_m: float,
        half_width_m: float,
        sidewalk_width_m: float,
        length_m: float,
        closed: bool,
        phase: float,
    ) -> None:
        if closed:
            wavelength_m = length_m / max(1.0, round(length_m / wavelength_m))
        self.wavenumber = 2.0 * np.pi / wavelength_m
        self.amplitude = grade / self.wavenumber
        self.phase = phase
        self.length_m, self.closed = length_m, closed
        self.crown_m, self.curb_m = crown_m, curb_m
        self.half_width_m, self.sidewalk_width_m = half_width_m, sidewalk_width_m

    def _arc(self, s: np.ndarray | float) -> np.ndarray:
        s = np.asarray(s, dtype=np.float64)
        return s if self.closed else np.clip(s, 0.0, self.length_m)

    def elevation(self, s: np.ndarray | float) -> np.ndarray:
        """
        :param s: arc length(s)
        :return: height of the road's edge there
        """
        return self.amplitude * np.sin(self.wavenumber * self._arc(s) + self.phase)

    def slope(self, s: np.ndarray | float) -> np.ndarray:
        """
        :param s: arc length(s)
        :return: d elevation / d s there
        """
        slope = self.amplitude * self.wavenumber * np.cos(self.wavenumber * self._arc(s) + self.phase)
        if self.closed:
            return slope
        s = np.asarray(s)
        return np.where((s < 0.0) | (s > self.length_m), 0.0, slope)

    def surface_offset(self, lateral: np.ndarray | float) -> np.ndarray:
        """
        :param lateral: offset(s) from the centreline (positive to the left)
        :return: height of the surface there above the road's edge: the crown on the road, the curb on the
            sidewalks, 0 beyond them
        """
        lateral = np.abs(np.asarray(lateral, dtype=np.float64))
        crown = self.crown_m * (1.0 - (np.minimum(lateral, self.half_width_m) / self.half_width_m) ** 2)
        on_sidewalk = (lateral > self.half_width_m) & (lateral <= self.half_width_m + self.sidewalk_width_m)
        return np.where(lateral <= self.half_width_m, crown, np.where(on_sidewalk, self.curb_m, 0.0))

    def cross_slope(self, lateral: np.ndarray | float) -> np.ndarray:
        """
        :param lateral: offset(s) from the centreline on the road
        :return: d height / d lateral there (the crown's slope)
        """
        lateral = np.asarray(lateral, dtype=np.float64)
        return -2.0 * self.crown_m * lateral / self.half_width_m**2

    def height(self, s: np.ndarray | float, lateral: np.ndarray | float) -> np.ndarray:
        """
        :param s: arc length(s)
        :param lateral: offset(s) from the centreline
        :return: height of the surface at (s, lateral)
        """
        return self.elevation(s) + self.surface_offset(lateral)
