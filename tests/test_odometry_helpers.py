"""The limo benchmarks' measurements: the true calibration of a hard render (``benchmarks/_odometry.py``), a track's
error along its true flow (``benchmarks/limo_tracks.py``), the true depths and weighted track errors of
``benchmarks/limo_shortfall.py``, the parts of the mounting error of ``benchmarks/limo_mounting.py``, and the journal of
finished runs that limo_knobs and limo_mounting resume from."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from limo_py.config import LimoConfig
from limo_py.kitti import KittiSequence

pytest.importorskip("open3d")

from benchmarks._odometry import RunJournal, with_true_calibration  # noqa: E402
from benchmarks.limo_mounting import MOUNTINGS, mounting_error, mounting_variants  # noqa: E402
from benchmarks.limo_shortfall import TrueDepths, flow_weighted_error  # noqa: E402
from benchmarks.limo_tracks import along_flow_errors  # noqa: E402
from ga_tune.errors import ConfigError  # noqa: E402
from limo_py.synth import SensorRig, write_sequence  # noqa: E402
from limo_py.synth.render import RaycastFrame, render_radiance  # noqa: E402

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


def test_flow_weighted_error_weighs_by_the_squared_flow_and_leaves_out_far_tracks():
    start = np.zeros((3, 2))
    true_end = np.array([[10.0, 0.0], [0.0, 20.0], [5.0, 0.0]])
    # 1 % short on 10 px, 0.5 % long on 20 px, and 30 % short (left out, as the motion's robust loss leaves it)
    tracked = np.array([[9.9, 0.0], [0.0, 20.1], [3.5, 0.0]])
    assert flow_weighted_error(start, tracked, true_end) == pytest.approx((-0.1 * 10 + 0.1 * 20) / (100 + 400), abs=1e-12)
    assert np.isnan(flow_weighted_error(start[2:], tracked[2:], true_end[2:]))


def test_true_depths_are_the_depths_the_renderer_saw(tmp_path):
    frames = 3
    true_depth = TrueDepths("04h", seed=3, frames=frames, rig=TINY, knobs={})
    world = true_depth.world
    time_s = 0.2  # frame 2
    layers = [RaycastFrame(world.static_mesh)] + [
        RaycastFrame(mesh) for mesh in (world.crowns_at(time_s), world.traffic_at(time_s)) if mesh is not None
    ]
    pose = world.body_poses(np.array([time_s]))[0] @ TINY.camera_in_body
    _, _, rendered = render_radiance(layers, pose, TINY, road_contrast=1.0, shadows=False)
    width, height = TINY.image_size
    v, u = np.mgrid[0:height:3, 0:width:5]
    cast = true_depth(2, np.c_[u.ravel(), v.ravel()].astype(float))
    seen = rendered[v.ravel(), u.ravel()]
    assert np.isfinite(seen).sum() > 0.5 * len(seen)  # the ground and the street fill most of the view
    np.testing.assert_allclose(cast, seen, rtol=1e-5)
    assert not np.allclose(true_depth(0, np.c_[u.ravel(), v.ravel()].astype(float)), cast)  # the car moved


def _mounting(rotvec_deg: list[float], translation: list[float]) -> np.ndarray:
    made = np.eye(4)
    axes = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])  # lidar x forward -> camera z
    made[:3, :3] = Rotation.from_rotvec(np.radians(rotvec_deg)).as_matrix() @ axes
    made[:3, 3] = translation
    return made


def test_mounting_error_is_in_camera_axes():
    nominal = _mounting([0.0, 0.0, 0.0], [0.0, -0.08, -0.27])
    true = _mounting([0.04, -0.19, 0.03], [0.013, -0.095, -0.266])

    rotation, translation = mounting_error(nominal, true)

    np.testing.assert_allclose(rotation, [0.04, -0.19, 0.03], atol=1e-9)
    np.testing.assert_allclose(translation, [0.013, -0.015, 0.004], atol=1e-12)


def test_each_mounting_variant_takes_only_its_part_from_the_truth():
    nominal = _mounting([0.0, 0.0, 0.0], [0.0, -0.08, -0.27])
    true = _mounting([0.04, -0.19, 0.03], [0.013, -0.095, -0.266])

    variants = mounting_variants(nominal, true, 0.005)

    assert list(variants) == list(MOUNTINGS)
    given, clock = variants["calib.txt"]
    np.testing.assert_array_equal(given, nominal)
    assert clock == 0.0
    given, clock = variants["true (and true clock)"]
    np.testing.assert_array_equal(given, true)
    assert clock == 0.005
    given, clock = variants["true rotation only"]
    np.testing.assert_array_equal(given[:3, :3], true[:3, :3])
    np.testing.assert_array_equal(given[:3, 3], nominal[:3, 3])
    given, clock = variants["true translation only"]
    np.testing.assert_array_equal(given[:3, :3], nominal[:3, :3])
    np.testing.assert_array_equal(given[:3, 3], true[:3, 3])
    given, clock = variants["true height only"]
    np.testing.assert_array_equal(given[:3, :3], nominal[:3, :3])
    np.testing.assert_array_equal(given[:3, 3], [0.0, -0.095, -0.27])
    for name in MOUNTINGS[2:]:
        assert variants[name][1] == 0.0
        np.testing.assert_array_equal(variants[name][0][3], [0.0, 0.0, 0.0, 1.0])
    assert not np.shares_memory(variants["calib.txt"][0], nominal)


def test_run_journal_runs_each_key_once_across_calls_and_refuses_a_foreign_line(tmp_path):
    calls = []

    def run():
        calls.append(1)
        return {"t_err": 0.5}

    journal = RunJournal(tmp_path, "bench", key_fields="sequence|seed")
    assert journal.result("00h|0", run) == {"t_err": 0.5}
    assert journal.result("00h|1", lambda: None) is None  # tracking lost is a result too
    again = RunJournal(tmp_path, "bench", key_fields="sequence|seed")
    assert again.result("00h|0", run) == {"t_err": 0.5}
    assert again.result("00h|1", run) is None
    assert calls == [1]

    with open(tmp_path / "bench.jsonl", "a") as log:
        log.write('{"key": "00h|2", "result"')  # torn by a kill: cut, and that run runs again
    assert RunJournal(tmp_path, "bench", key_fields="sequence|seed").result("00h|2", run) == {"t_err": 0.5}
    assert calls == [1, 1]

    with open(tmp_path / "bench.jsonl", "a") as log:
        log.write('{"key": "00h", "result": null}\n')
    with pytest.raises(ConfigError, match=r"line 4 is a record whose key is '00h', not a 'sequence\|seed' string"):
        RunJournal(tmp_path, "bench", key_fields="sequence|seed")
