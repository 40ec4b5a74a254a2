"""
The difficulty knobs of a synthetic sequence: what makes it look like a real KITTI drive rather than a clean render.

The field defaults are the settings of the hard presets (``00h``, ``01h``, ``04h``, ``05h``); :data:`CLEAN` turns
every knob off, which is the world of the original presets (``00``, ``01``, ``04``), written by the original code path
byte for byte.
"""

from __future__ import annotations

import ast
import dataclasses
from dataclasses import dataclass


@dataclass(frozen=True, kw_only=True)
class Difficulty:
    """
    Difficulty knobs, grouped as motion, terrain, lidar, calibration, camera and world. Every knob is off at its
    "off" value (0, False, None or, for ``road_contrast``, 1).

    Motion:

    :param speed_range_kmh: cruise speeds are drawn in this range (km/h) and change every 80-250 m; the car slows for
        curves (at most 2 m/s^2 sideways), accelerates at up to 1.5 m/s^2 and brakes at up to 2.5 m/s^2 (None: the
        preset's smooth sinusoid around its mean speed)
    :param stop_spacing_m: mean distance between stops (traffic lights, give-ways), 0 for none
    :param stop_duration_s: range of the time stood still at a stop

    Terrain:

    :param hill_grade: steepest slope of the road's rolling elevation profile (0.05 is 5 %), 0 for a flat world
    :param hill_wavelength_m: distance from crest to crest
    :param crown_m: how much higher the road's centreline is than its edges (a parabolic crown)
    :param curb_m: height of the curb between road and sidewalk (sidewalks are raised by it)

    Lidar:

    :param lidar_sweep: a rotating 10 Hz sweep: each column of the scan is measured at its own time, from where the
        car is then, so the car's motion skews the scan (the time is implicit in the azimuth, as in KITTI); False: an
        instantaneous scan at the frame time
    :param lidar_dropout: fraction of returns lost at random
    :param glass_dropout: fraction of rays hitting glass (car windows, facade windows) that return nothing (the sky
        never returns)
    :param range_noise_per_m: growth of the range noise's standard deviation with the range (added to the rig's
        ``range_noise_m``)

    Calibration (the truth goes to ``truth.json`` beside ``calib.txt``, which keeps the nominal values):

    :param extrinsic_rotation_deg: angle of the error of the lidar's mounting rotation (random axis)
    :param extrinsic_translation_m: length of the error of the lidar's mounting position (random direction)
    :param lidar_time_offset_s: the lidar's sweep is centred this much after the camera's frame time

    Camera:

    :param auto_exposure: the exposure follows the scene's mean brightness towards mid-grey, with a lag of a few
        frames, as a camera's auto-exposure does
    :param exposure_variation: amplitude of a slow drift of the log exposure (light changes the auto-exposure
        chases: clouds, shade), 0 for none
    :param vignetting: fraction of light lost in the image corners (falling off with the squared distance from
        the principal point)
    :param exposure_time_s: exposure time; the camera's motion during it blurs the image
    :param shot_noise: photon noise: the noise variance grows by this many grey levels squared per grey level (the
        rig's ``image_noise`` stays the read noise)
    :param road_contrast: contrast of the asphalt's texture relative to the original presets' (1)
    :param shadows: objects cast shadows from the sun

    World:

    :param pedestrian_spacing_m: mean spacing of pedestrians along each sidewalk (0 for none); 40 % of them stand
    :param cyclist_spacing_m: mean spacing of cyclists riding along each side of the road (0 for none)
    :param bicycle_spacing_m: mean spacing of bicycles parked across each sidewalk at its outer edge (0 for none)
    :param label_boundary_px: per frame and class, the class's boundaries in the label image are eroded or dilated
        by up to this many pixels, as a segmentation network's are
    :param mislabel_fraction: fraction of the label image's pixels, in blobs, given a wrong (confusable) class
    """

    speed_range_kmh: tuple[float, float] | None = (10.0, 50.0)
    stop_spacing_m: float = 300.0
    stop_duration_s: tuple[float, float] = (3.0, 12.0)
    hill_grade: float = 0.04
    hill_wavelength_m: float = 300.0
    crown_m: float = 0.1
    curb_m: float = 0.12
    lidar_sweep: bool = True
    lidar_dropout: float = 0.05
    glass_dropout: float = 0.9
    range_noise_per_m: float = 0.0005
    extrinsic_rotation_deg: float = 0.2
    extrinsic_translation_m: float = 0.02
    lidar_time_offset_s: float = 0.005
    auto_exposure: bool = True
    exposure_variation: float = 0.15
    vignetting: float = 0.3
    exposure_time_s: float = 0.004
    shot_noise: float = 0.08
    road_contrast: float = 0.3
    shadows: bool = True
    pedestrian_spacing_m: float = 25.0
    cyclist_spacing_m: float = 150.0
    bicycle_spacing_m: float = 40.0
    label_boundary_px: int = 2
    mislabel_fraction: float = 0.03

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            _check_type(field.name, getattr(self, field.name), field.type)
        if self.speed_range_kmh is not None:
            low, high = self.speed_range_kmh
            if not 5.0 <= low <= high <= 150.0:
                raise ValueError(f"speed_range_kmh={self.speed_range_kmh!r} must be (low, high) with 5 <= low <= high <= 150")
        low, high = self.stop_duration_s
        if not 0.0 < low <= high <= 120.0:
            raise ValueError(f"stop_duration_s={self.stop_duration_s!r} must be (low, high) with 0 < low <= high <= 120")
        _in_range("stop_spacing_m", self.stop_spacing_m, 50.0, 100_000.0, allow_zero=True)
        _in_range("hill_grade", self.hill_grade, 0.0, 0.15)
        _in_range("hill_wavelength_m", self.hill_wavelength_m, 50.0, 5000.0)
        _in_range("crown_m", self.crown_m, 0.0, 0.3)
        _in_range("curb_m", self.curb_m, 0.0, 0.3)
        _in_range("lidar_dropout", self.lidar_dropout, 0.0, 1.0, high_open=True)
        _in_range("glass_dropout", self.glass_dropout, 0.0, 1.0)
        _in_range("range_noise_per_m", self.range_noise_per_m, 0.0, 0.01)
        _in_range("extrinsic_rotation_deg", self.extrinsic_rotation_deg, 0.0, 5.0)
        _in_range("extrinsic_translation_m", self.extrinsic_translation_m, 0.0, 0.5)
        _in_range("lidar_time_offset_s", self.lidar_time_offset_s, -0.1, 0.1)
        _in_range("exposure_variation", self.exposure_variation, 0.0, 1.0)
        _in_range("vignetting", self.vignetting, 0.0, 0.9)
        _in_range("exposure_time_s", self.exposure_time_s, 0.0, 0.05)
        _in_range("shot_noise", self.shot_noise, 0.0, 2.0)
        _in_range("road_contrast", self.road_contrast, 0.0, 2.0)
        for name in ("pedestrian_spacing_m", "cyclist_spacing_m", "bicycle_spacing_m"):
            _in_range(name, getattr(self, name), 2.0, 100_000.0, allow_zero=True)
        _in_range("label_boundary_px", self.label_boundary_px, 0, 10)
        _in_range("mislabel_fraction", self.mislabel_fraction, 0.0, 0.5, high_open=True)

    @classmethod
    def knob_names(cls) -> list[str]:
        """:return: every knob's name, in the order of the fields"""
        return [field.name for field in dataclasses.fields(cls)]

    def replace(self, **changes: object) -> Difficulty:
        """
        :param changes: knob values by name
        :return: a copy with those knobs changed (validated)
        :raises ValueError: for an unknown knob or a value out of range
        """
        unknown = sorted(set(changes) - set(self.knob_names()))
        if unknown:
            raise ValueError(f"{unknown[0]!r} is not a difficulty knob; choose from {', '.join(self.knob_names())}")
        return dataclasses.replace(self, **changes)  # type: ignore[arg-type]  # checked by __post_init__

    def changed(self) -> dict[str, object]:
        """:return: the knobs that differ from :data:`CLEAN`, with their values"""
        return {name: getattr(self, name) for name in self.knob_names() if getattr(self, name) != getattr(CLEAN, name)}


def _check_type(name: str, value: object, annotation: object) -> None:
    # Values arrive from the command line as Python literals: catch a string, a float count or a 3-tuple early.
    text = str(annotation)
    if value is None and "None" in text:
        return
    if text.startswith("tuple"):
        if not (isinstance(value, tuple) and len(value) == 2 and all(_is_number(v) for v in value)):
            raise ValueError(f"{name}={value!r} must be a (low, high) pair of numbers")
    elif text == "bool":
        if not isinstance(value, bool):
            raise ValueError(f"{name}={value!r} must be True or False")
    elif text == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{name}={value!r} must be a whole number")
    elif not _is_number(value):
        raise ValueError(f"{name}={value!r} must be a number")


def _is_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _in_range(
    name: str,
    value: float,
    low: float,
    high: float,
    *,
    allow_zero: bool = False,
    high_open: bool = False,
) -> None:
    """Raise unless ``low <= value <= high`` (``< high`` where ``high_open``), or the value is 0 where ``allow_zero``
    (the knob is off)."""
    if allow_zero and value == 0:
        return
    if not (value >= low and (value < high if high_open else value <= high)):
        interval = f"[{low:g}, {high:g}{')' if high_open else ']'}"
        raise ValueError(f"{name}={value!r} must be in {interval}" + (" or 0 (off)" if allow_zero else ""))


def parse_knobs(items: list[str]) -> dict[str, object]:
    """
    :param items: ``NAME=VALUE`` strings from ``limo-synth --knob`` (VALUE a Python literal: ``0.1``, ``False``,
        ``(20, 40)``, ``None``)
    :return: the knob values by name (checked by :meth:`Difficulty.replace`)
    """
    knobs: dict[str, object] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"--knob {item!r} must look like NAME=VALUE, e.g. --knob lidar_dropout=0.1")
        try:
            knobs[name.strip()] = ast.literal_eval(value.strip())
        except (ValueError, SyntaxError):
            raise ValueError(f"--knob {item!r}: {value!r} is not a number, boolean, pair or None") from None
    return knobs


#: Every knob off: the original presets' clean world.
CLEAN = Difficulty(
    speed_range_kmh=None,
    stop_spacing_m=0.0,
    hill_grade=0.0,
    crown_m=0.0,
    curb_m=0.0,
    lidar_sweep=False,
    lidar_dropout=0.0,
    glass_dropout=0.0,
    range_noise_per_m=0.0,
    extrinsic_rotation_deg=0.0,
    extrinsic_translation_m=0.0,
    lidar_time_offset_s=0.0,
    auto_exposure=False,
    exposure_variation=0.0,
    vignetting=0.0,
    exposure_time_s=0.0,
    shot_noise=0.0,
    road_contrast=1.0,
    shadows=False,
    pedestrian_spacing_m=0.0,
    cyclist_spacing_m=0.0,
    bicycle_spacing_m=0.0,
    label_boundary_px=0,
    mislabel_fraction=0.0,
)
