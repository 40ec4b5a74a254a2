"""Procedural textures with strong corners (bricks, windows, tiles, lane dashes, mottled leaves)."""

from __future__ import annotations

import numpy as np

from limo_py.synth import mesh

#: Direction towards the sun (world frame, z up).
SUN = np.array([0.35, 0.45, 0.82]) / np.linalg.norm([0.35, 0.45, 0.82])


def cell_hash(i: np.ndarray, j: np.ndarray, k: np.ndarray, seed: np.ndarray) -> np.ndarray:
    """
    A deterministic pseudo-random value in [0, 1) per integer cell.

    :param i: cell index along u
    :param j: cell index along v
    :param k: cell index along w
    :param seed: per-object seed
    :return: values in [0, 1)
    """
    h = (
        i.astype(np.int64) * 73856093
        ^ j.astype(np.int64) * 19349663
        ^ k.astype(np.int64) * 83492791
        ^ seed.astype(np.int64) * 2654435761
    ) & 0xFFFFFFFF
    h = (h ^ (h >> 16)) * 0x45D9F3B & 0xFFFFFFFF
    h = (h ^ (h >> 16)) * 0x45D9F3B & 0xFFFFFFFF
    h = h ^ (h >> 16)
    return (h & 0xFFFFFF).astype(np.float64) / float(0x1000000)


def _cells(u: np.ndarray, v: np.ndarray, w: np.ndarray, size: float, seed: np.ndarray) -> np.ndarray:
    return cell_hash(np.floor(u / size), np.floor(v / size), np.floor(w / size), seed)


def _fade(size_m: float | np.ndarray, footprint: np.ndarray) -> np.ndarray:
    """Contrast kept for a texture detail of ``size_m`` seen through pixels of ``footprint`` metres: details under
    one pixel average out to their mean (no aliasing), details over three pixels keep full contrast."""
    return np.clip(size_m / (2.0 * footprint) - 0.5, 0.0, 1.0)


def _facade_window(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Whether facade points (u along the face, v up, metres) lie in a window pane: 1.4 x 1.7 m every 2.6 x 3.2 m."""
    return (np.mod(u, 2.6) > 0.6) & (np.mod(u, 2.6) < 2.0) & (np.mod(v, 3.2) > 0.9) & (np.mod(v, 3.2) < 2.6)


def _car_pillar(u: np.ndarray) -> np.ndarray:
    """Whether points of a car's glass cabin (u along the face) lie on a pillar between the windows."""
    return np.mod(u, 1.1) < 0.15


def is_glass(kind: np.ndarray, uvw: np.ndarray) -> np.ndarray:
    """
    :param kind: (N,) texture kind
    :param uvw: (N, 3) coordinates in each triangle's texture frame (metres)
    :return: (N,) whether the points are glass (car windows, facade windows), which a lidar's pulse mostly passes
    """
    glass = (kind == mesh.CAR_GLASS) & ~_car_pillar(uvw[:, 0])
    return glass | ((kind == mesh.FACADE) & _facade_window(uvw[:, 0], uvw[:, 1]))


def albedo(
    kind: np.ndarray,
    uvw: np.ndarray,
    seed: np.ndarray,
    param: np.ndarray,
    footprint: np.ndarray | None = None,
    road_contrast: float = 1.0,
) -> np.ndarray:
    """
    Grey albedo in [0, 1] of surface points, band-limited to the pixel footprint (a cheap mip-map): without it,
    sub-pixel texture details alias into corners that do not move with the surface and bias the tracking.

    :param kind: (N,) texture kind (mesh.ASPHALT, ...)
    :param uvw: (N, 3) coordinates in each triangle's texture frame (metres)
    :param seed: (N,) per-object seed
    :param param: (N, 3) texture parameters (road: along-track offset, lane width, half width)
    :param footprint: (N,) size of the pixel on the surface in metres (None: no filtering, e.g. for the lidar)
    :param road_contrast: contrast of the asphalt's cells relative to the original presets' (lane markings keep theirs)
    :return: (N,) albedo
    """
    u, v, w = uvw[:, 0], uvw[:, 1], uvw[:, 2]
    out = np.zeros(len(kind))
    zero = np.zeros_like(u)
    footprint = np.full(len(kind), 1e-6) if footprint is None else footprint

    sel = kind == mesh.ASPHALT
    if sel.any():
        s, lat, fp = u[sel] + param[sel, 0], v[sel], footprint[sel]
        lane, half = param[sel, 1], param[sel, 2]
        value = 0.32 + 0.3 * road_contrast * _fade(0.45, fp) * (_cells(s, lat, zero[sel], 0.45, seed[sel]) - 0.5)
        # Dashed lane lines (3 m of every 9 m) and solid edge lines.
        offset = (lat / lane) - np.round(lat / lane)
        dashed = (np.abs(offset * lane) < 0.08) & (np.mod(s, 9.0) < 3.0) & (np.abs(lat) < half - 0.6)
        edge = np.abs(np.abs(lat) - (half - 0.35)) < 0.1
        out[sel] = value + np.where(dashed | edge, 0.92 - value, 0.0) * _fade(0.16, fp)

    sel = kind == mesh.SIDEWALK_TILES
    if sel.any():
        fp = footprint[sel]
        fu, fv = np.mod(u[sel], 0.6) / 0.6, np.mod(v[sel], 0.6) / 0.6
        joint = (fu < 0.07) | (fv < 0.07)
        tile = 0.62 + 0.25 * _fade(0.6, fp) * (_cells(u[sel], v[sel], zero[sel], 0.6, seed[sel]) - 0.5)
        out[sel] = tile + np.where(joint, 0.25 - tile, 0.0) * _fade(0.04, fp)

    sel = kind == mesh.GRASS
    if sel.any():
        fp = footprint[sel]
        coarse = _cells(u[sel], v[sel], zero[sel], 0.5, seed[sel]) - 0.5
        fine = _cells(u[sel], v[sel], zero[sel] + 1, 0.17, seed[sel]) - 0.5
        out[sel] = 0.4 + 0.25 * _fade(0.5, fp) * coarse + 0.15 * _fade(0.17, fp) * fine

    sel = kind == mesh.FACADE
    if sel.any():
        fu, fv, fp = u[sel], v[sel], footprint[sel]
        column, floor_ = np.floor(fu / 2.6), np.floor(fv / 3.2)
        in_window = _facade_window(fu, fv)
        window = 0.06 + 0.2 * cell_hash(column, floor_, zero[sel], seed[sel])
        row = np.floor(fv / 0.25)
        brick = cell_hash(np.floor(fu / 0.55 + 0.5 * np.mod(row, 2)), row, zero[sel] + 3, seed[sel])
        mortar = (np.mod(fv, 0.25) < 0.035) | (np.mod(fu / 0.55 + 0.5 * np.mod(row, 2), 1.0) < 0.06)
        base = 0.45 + 0.3 * cell_hash(zero[sel], zero[sel], zero[sel] + 7, seed[sel])
        wall = base - 0.03 + 0.18 * _fade(0.25, fp) * (brick - 0.5) + np.where(mortar, -0.17, 0.03) * _fade(0.035, fp)
        out[sel] = wall + np.where(in_window, window - wall, 0.0) * _fade(1.4, fp)

    sel = kind == mesh.FOLIAGE
    if sel.any():
        fp = footprint[sel]
        big = _cells(u[sel], v[sel], w[sel], 0.35, seed[sel]) - 0.5
        small = _cells(u[sel], v[sel], w[sel] + 0.11, 0.12, seed[sel]) - 0.5
        out[sel] = 0.405 + 0.35 * _fade(0.35, fp) * big + 0.3 * _fade(0.12, fp) * small

    sel = kind == mesh.BARK
    if sel.any():
        out[sel] = 0.305 + 0.25 * _fade(0.075, footprint[sel]) * (
            _cells(u[sel] * 4.0, v[sel], zero[sel], 0.3, seed[sel]) - 0.5
        )

    sel = kind == mesh.CAR_BODY
    if sel.any():
        paint = 0.2 + 0.65 * cell_hash(zero[sel], zero[sel], zero[sel] + 11, seed[sel])
        fu, fv = u[sel], v[sel]
        trim = (np.mod(fu, 1.4) < 0.06) | (np.abs(fv - 0.45) < 0.04)  # door seams and a trim line
        out[sel] = paint + np.where(trim, 0.05 - paint, 0.0) * _fade(0.06, footprint[sel])

    sel = kind == mesh.CAR_GLASS
    if sel.any():
        pillar = _car_pillar(u[sel])
        glass = 0.125 + 0.05 * _fade(0.3, footprint[sel]) * (_cells(u[sel], v[sel], zero[sel], 0.3, seed[sel]) - 0.5)
        out[sel] = glass + np.where(pillar, 0.55 - glass, 0.0) * _fade(0.15, footprint[sel])

    sel = kind == mesh.STRIPES
    if sel.any():
        # Random rather than alternating cells: a periodic pattern along a guard rail lets the tracker lock onto
        # the copy one period away when the car moves about a period per frame (as on the highway).
        bright = cell_hash(np.floor(u[sel] / 0.5), np.floor(v[sel] / 0.4), zero[sel] + 5, seed[sel]) > 0.5
        stripes = np.where(bright, 0.9, 0.15)
        out[sel] = 0.525 + (stripes - 0.525) * _fade(0.4, footprint[sel])

    sel = kind == mesh.CLOTH
    if sel.any():
        # One colour per person or bicycle, a faint weave.
        paint = 0.12 + 0.7 * cell_hash(zero[sel], zero[sel], zero[sel] + 13, seed[sel])
        weave = _cells(u[sel], v[sel], zero[sel], 0.08, seed[sel]) - 0.5
        out[sel] = paint + 0.08 * _fade(0.08, footprint[sel]) * weave
    return out


def shade(albedo_value: np.ndarray, normals: np.ndarray, lit: np.ndarray | None = None) -> np.ndarray:
    """
    Lambertian shading under a fixed sun plus ambient light.

    :param albedo_value: (N,) albedo
    :param normals: (N, 3) surface normals facing the viewer
    :param lit: (N,) whether the sun reaches each point (None: everywhere, no cast shadows)
    :return: (N,) brightness in [0, 1]
    """
    sun = np.clip(normals @ SUN, 0.0, 1.0)
    return albedo_value * (0.5 + 0.5 * (sun if lit is None else np.where(lit, sun, 0.0)))
