"""The limo benchmarks' measurements: the true calibration of a hard render (``benchmarks/_odometry.py``) and a track's
error along its true flow (``benchmarks/limo_tracks.py``)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from limo_py.config import LimoConfig
from limo_py.kitti import KittiSequence

pytest.importorskip("open3d")

from benchmarks._odometry import with_true_calibration  # noqa: E402
from benchmarks.limo_tracks import along_flow_errors  # noqa: E402
from limo_py.synth import SensorRig, write_sequence  # noqa: E402

TINY = SensorRig(scale=0.1, azimuth_samples=128, supersampling=1)


def test_true_calibration_replaces_only_the_mounting_and_sets_the_clock(tmp_path):
    write_sequence(tmp_path, preset="04h", frames=2, seed=3, sequence="04h", rig=TINY, progress=False)
    sequence = KittiSequence(tmp_path / "sequences" / "04h")
    nominal = sequence.calibration.velo_to_cam.copy()
    truth = json.loads((sequence.sequence_dir / "truth.json").read_text())

    corrected, overrides = with_true_calibration(sequence)

    np.testing.assert_array_equal(corrected.calibration.velo_to_cam, np.array(truth["velo_to_cam"]))
    assert not np.allclose(corrected.calibration.velo_to_cam, nominal)  # the hard preset's mounting error
    np.testing.assert_array_equal(sequence.calibration.velo_to_cam, nominal)  # the sequence itself is left alone
    np.testing.assert_array_equal(corrected.calibration.projections["P0"], sequence.calibration.projections["P0"])
    assert overrides == {"depth.lidar_time_offset_s": truth["lidar_time_offset_s"]} and truth["lidar_time_offset_s"] > 0
    assert LimoConfig().replace(**overrides).depth.lidar_time_offset_s == truth["lidar_time_offset_s"]
    np.testing.assert_array_equal(corrected.read_lidar(1), sequence.read_lidar(1))


def test_a_clean_render_has_no_true_calibration(tmp_path):
    write_sequence(tmp_path, preset="04", frames=2, seed=3, sequence="04", rig=TINY, progress=False)
    with pytest.raises(FileNotFoundError, match="no true calibration"):
        with_true_calibration(KittiSequence(tmp_path / "sequences" / "04"))


def test_along_flow_error_is_the_signed_fraction_of_the_true_flow():
    start = np.array([[10.0, 10.0], [0.0, 0.0], [5.0, 5.0]])
    true_end = np.array([[20.0, 10.0], [0.0, -4.0], [8.0, 9.0]])  # flows of 10, 4 and 5 px
    # 1 % short; 25 % long; and 1 px across the flow, which is not along it
    tracked = np.array([[19.9, 10.0], [0.0, -5.0], [8.0 + 0.8, 9.0 - 0.6]])
    np.testing.assert_allclose(along_flow_errors(start, tracked, true_end), [-0.01, 0.25, 0.0], atol=1e-12)
