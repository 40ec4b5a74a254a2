"""Keyframe selection (dissertation 2.1.4): reject frames while the car stands still, then keep one every ~0.3 s,
and force one when the camera turns fast."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from limo_py.config import LimoConfig
from limo_py.se3 import rotation_angle_deg


@dataclass(frozen=True, kw_only=True)
class Keyframe:
    """
    A keyframe's observations.

    :param frame: frame index in the sequence
    :param ids: (N,) track ids of the features seen
    :param points: (N, 2) their pixels
    :param depths: (N,) their lidar depths (NaN where none)
    :param labels: (N,) semantic labels under them (-1 when unknown)
    :param plane_normals: (N, 3) scaled normals of the planes the depths came from (see
        :class:`limo_py.depth.FeatureDepths`); None measures every depth along the camera's z axis
    """

    frame: int
    ids: np.ndarray
    points: np.ndarray
    depths: np.ndarray
    labels: np.ndarray
    plane_normals: np.ndarray | None = None


class KeyframeSelector:
    """
    Decides which frames become keyframes.

    :param config: keyframe interval, minimum translation and rotation trigger
    """

    def __init__(self, config: LimoConfig) -> None:
        self.config = config
        self._last_time: float | None = None

    def is_keyframe(self, time_s: float, motion_since_keyframe: np.ndarray) -> bool:
        """
        :param time_s: the frame's timestamp
        :param motion_since_keyframe: 4x4 relative pose between the last keyframe and this frame
        :return: whether this frame becomes a keyframe (the selector then counts time from it)
        """
        c = self.config.keyframes
        if self._last_time is None:
            self._last_time = time_s
            return True
        if np.linalg.norm(motion_since_keyframe[:3, 3]) < c.min_translation_m:
            return False  # the car does not move: nothing new to optimise
        due = time_s - self._last_time >= c.interval_s - 1e-6
        if due or rotation_angle_deg(motion_since_keyframe) > c.max_rotation_deg:
            self._last_time = time_s
            return True
        return False
