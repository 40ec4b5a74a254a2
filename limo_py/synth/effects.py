"""What a real camera and a segmentation network add to a clean render: exposure, vignetting, motion blur, sensor
noise, and label errors."""

from __future__ import annotations

import cv2
import numpy as np

from limo_py import labels

#: Auto-exposure: the mean radiance it aims at, the share of the gap to its target it closes per frame (a lag of a
#: few frames) and the range of its gain.
EXPOSURE_TARGET, EXPOSURE_LAG, EXPOSURE_GAIN_RANGE = 0.45, 0.35, (0.5, 2.0)
#: Depth given to sky pixels for the motion blur's flow (rotation only).
SKY_DEPTH_M = 1e4
#: Two confusable classes per class, as a segmentation network confuses them; a mislabelled blob takes one of them.
CONFUSIONS: dict[int, tuple[int, int]] = {
    labels.ROAD: (labels.SIDEWALK, labels.TERRAIN),
    labels.SIDEWALK: (labels.ROAD, labels.TERRAIN),
    labels.TERRAIN: (labels.VEGETATION, labels.SIDEWALK),
    labels.VEGETATION: (labels.TERRAIN, labels.BUILDING),
    labels.BUILDING: (labels.POLE, labels.VEGETATION),
    labels.POLE: (labels.BUILDING, labels.VEGETATION),
    labels.SKY: (labels.BUILDING, labels.VEGETATION),
    labels.PERSON: (labels.RIDER, labels.POLE),
    labels.RIDER: (labels.PERSON, labels.BICYCLE),
    labels.CAR: (labels.TRUCK, labels.BUILDING),
    labels.TRUCK: (labels.CAR, labels.BUS),
    labels.BUS: (labels.TRUCK, labels.CAR),
    labels.BICYCLE: (labels.RIDER, labels.SIDEWALK),
}


class Exposure:
    """
    A camera's exposure gain over a sequence: auto-exposure towards mid-grey with a lag, times a slow drift of the
    log gain (three sinusoids of 0.03-0.15 Hz, within +-``variation``).

    :param auto: follow the scene's mean radiance (False: gain 1 before the drift)
    :param variation: amplitude of the log gain's drift
    :param rng: random generator for the drift's frequencies and phases
    """

    def __init__(self, *, auto: bool, variation: float, rng: np.random.Generator) -> None:
        self.auto, self.variation = auto, variation
        self.frequencies = rng.uniform(0.03, 0.15, 3)
        self.phases = rng.uniform(0.0, 2.0 * np.pi, 3)
        self.gain = 1.0
        self._started = False

    def drift(self, time_s: float) -> float:
        """:return: the drift factor at ``time_s``"""
        return float(np.exp(self.variation * np.mean(np.sin(2.0 * np.pi * self.frequencies * time_s + self.phases))))

    def __call__(self, time_s: float, mean_radiance: float) -> float:
        """
        Advance by one frame.

        :param time_s: the frame's time
        :param mean_radiance: the frame's mean radiance before exposure
        :return: the frame's gain
        """
        if self.auto:
            target = float(np.clip(EXPOSURE_TARGET / max(mean_radiance, 1e-3), *EXPOSURE_GAIN_RANGE))
            self.gain = target if not self._started else self.gain + EXPOSURE_LAG * (target - self.gain)
            self._started = True
        return self.gain * self.drift(time_s)


def vignetting(shape: tuple[int, int], camera_matrix: np.ndarray, strength: float) -> np.ndarray:
    """
    :param shape: (H, W) of the image
    :param camera_matrix: 3x3 intrinsics (the principal point is the centre of the fall-off)
    :param strength: fraction of light lost in the farthest corner
    :return: (H, W) factor, 1 at the principal point, ``1 - strength`` in the farthest corner
    """
    height, width = shape
    cx, cy = camera_matrix[0, 2], camera_matrix[1, 2]
    v, u = np.mgrid[0:height, 0:width]
    r2 = (u - cx) ** 2 + (v - cy) ** 2
    corner2 = max((x - cx) ** 2 + (y - cy) ** 2 for x in (0, width - 1) for y in (0, height - 1))
    return 1.0 - strength * r2 / corner2


def motion_blur(radiance: np.ndarray, depth: np.ndarray, camera_matrix: np.ndarray, motions: np.ndarray) -> np.ndarray:
    """
    Blur by the camera's motion during the exposure: the mean of the image as seen from each instant, each warped
    from the frame by the flow the pixel's depth and the motion give (moving objects' own motion is left out).

    :param radiance: (H, W) image
    :param depth: (H, W) depth of each pixel (inf for sky)
    :param camera_matrix: 3x3 intrinsics
    :param motions: (S, 4, 4) camera poses at S instants of the exposure relative to the frame's pose
        (``inverse(frame pose) @ pose at the instant``)
    :return: (H, W) blurred image
    """
    height, width = radiance.shape
    fx, fy, cx, cy = camera_matrix[0, 0], camera_matrix[1, 1], camera_matrix[0, 2], camera_matrix[1, 2]
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    z = np.where(np.isfinite(depth), depth, SKY_DEPTH_M)
    points = np.stack([(u - cx) / fx * z, (v - cy) / fy * z, z, np.ones_like(z)]).reshape(4, -1)
    source = radiance.astype(np.float32)
    out = np.zeros_like(source)
    for motion in motions:
        seen = (np.linalg.inv(motion) @ points)[:3]
        du = (fx * seen[0] / seen[2] + cx).reshape(height, width) - u
        dv = (fy * seen[1] / seen[2] + cy).reshape(height, width) - v
        # The point at u moves to u + du at that instant: that instant's image at u shows the frame's at u - du.
        out += cv2.remap(
            source, (u - du).astype(np.float32), (v - dv).astype(np.float32), cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        )
    return (out / len(motions)).astype(np.float64)


def sensor_noise(value: np.ndarray, *, read_noise: float, shot_noise: float, rng: np.random.Generator) -> np.ndarray:
    """
    :param value: image in grey levels
    :param read_noise: standard deviation of the noise at black (grey levels)
    :param shot_noise: growth of the noise variance per grey level (photon noise)
    :param rng: random generator
    :return: the image with noise of variance ``read_noise^2 + shot_noise * value``
    """
    sigma = np.sqrt(read_noise**2 + shot_noise * np.clip(value, 0.0, None))
    return value + sigma * rng.standard_normal(value.shape)


def label_errors(
    label_image: np.ndarray, *, boundary_px: int, mislabel_fraction: float, rng: np.random.Generator
) -> np.ndarray:
    """
    Label errors as a segmentation network makes them: each class's boundary, per frame, dilated, eroded (a third of
    the classes each) or kept, by 1..``boundary_px`` pixels; then blobs (ellipses of 2-7 % of the image height) given a
    confusable class (:data:`CONFUSIONS`) until they cover ``mislabel_fraction`` of the image.

    :param label_image: (H, W) uint8 clean labels
    :param boundary_px: largest boundary shift in pixels (0: none)
    :param mislabel_fraction: fraction of the pixels to mislabel (0: none)
    :param rng: random generator
    :return: (H, W) uint8 labels with errors
    """
    out = label_image.copy()
    if boundary_px > 0:
        for label in rng.permutation(np.unique(label_image)):
            action = rng.integers(3)  # 0 keep, 1 dilate, 2 erode
            radius = int(rng.integers(1, boundary_px + 1))
            kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
            mask = (out == label).astype(np.uint8)
            if action == 1:
                out[cv2.dilate(mask, kernel) > 0] = label
            elif action == 2:
                ring = (mask > 0) & (cv2.erode(mask, kernel) == 0)
                # The eroded ring takes a neighbouring class (the largest id within reach).
                others = np.where(mask > 0, 0, out).astype(np.uint8)
                neighbour = cv2.dilate(others, kernel)
                ring &= neighbour > 0
                out[ring] = neighbour[ring]
    if mislabel_fraction > 0:
        height, width = out.shape
        blobs = np.zeros(out.shape, np.uint8)
        lookup = [np.arange(256, dtype=np.uint8) for _ in range(2)]
        for label, options in CONFUSIONS.items():
            for k in range(2):
                lookup[k][label] = options[k]
        target = mislabel_fraction * height * width
        while np.count_nonzero(blobs) < target:
            blob = np.zeros_like(blobs)
            semi_major = height * rng.uniform(0.02, 0.07)
            axes = (max(1, round(semi_major)), max(1, round(semi_major * rng.uniform(0.4, 1.0))))
            center = (int(rng.integers(width)), int(rng.integers(height)))
            cv2.ellipse(blob, center, axes, float(rng.uniform(0.0, 180.0)), 0.0, 360.0, 1, thickness=-1)
            blob &= blobs == 0
            chosen = blob > 0
            out[chosen] = lookup[int(rng.integers(2))][out[chosen]]
            blobs |= blob
    return out
