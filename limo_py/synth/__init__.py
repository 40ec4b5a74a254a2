"""Synthetic KITTI-layout sequences rendered with open3d raycasting, standing in for KITTI (the dissertation, section 2.4)."""

from limo_py.synth.presets import PRESETS, ScenePreset
from limo_py.synth.render import SensorRig
from limo_py.synth.writer import write_sequence

__all__ = ["PRESETS", "ScenePreset", "SensorRig", "write_sequence"]
