"""End to end: limo-synth, limo-run and limo-eval on a short synthetic sequence, CLI errors, and a tiny GA-LIMO run."""

import json
import shutil
import threading

import numpy as np
import pytest

from limo_py.cli import eval_main, run_main, synth_main
from limo_py.config import LimoConfig
from limo_py.kitti import KittiSequence, read_poses
from limo_py.metrics import ape_rmse, kitti_errors
from limo_py.pipeline import TrackingLostError, run_sequence

FRAMES = 40  # 4 s of the straight street at ~12 m/s: about 48 m
# The segment lengths are scaled down from KITTI's 100..800 m to fit the short sequence.
LENGTHS = ["10", "20", "40"]
# Thresholds for this sequence (measured: t_err ~0.3-0.6 %, APE ~0.05 m); generous against platform noise.
MAX_T_ERR_PERCENT = 2.0
MAX_APE_M = 0.3


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("kitti")
    code = synth_main([str(root), "--preset", "04", "--frames", str(FRAMES), "--seed", "2", "--scale", "0.5", "--no-progress"])
    assert code == 0
    return root


@pytest.fixture(scope="module")
def run_output(dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "04.txt"
    assert run_main([str(dataset / "sequences" / "04"), "--out", str(out), "--no-progress"]) == 0
    return out


def test_limo_run_stays_below_the_stated_translation_error(dataset, run_output):
    estimate = read_poses(run_output)
    truth = read_poses(dataset / "poses" / "04.txt")
    assert len(estimate) == FRAMES
    t_err, r_err = kitti_errors([(truth, estimate)], lengths=[float(x) for x in LENGTHS])
    assert t_err < MAX_T_ERR_PERCENT
    assert ape_rmse(truth, estimate) < MAX_APE_M
    # The trajectory really moved: not a trivial all-identity answer.
    assert np.linalg.norm(estimate[-1, :3, 3]) > 40.0


def test_bundle_adjustment_and_labels_are_used(dataset):
    sequence = KittiSequence(dataset / "sequences" / "04")
    _, stats = run_sequence(sequence, LimoConfig(), max_frames=20, progress=False)
    assert stats.ba_runs > 0 and stats.ba_resolves > 0
    assert np.mean(stats.with_depth) > 50
    assert stats.keyframes[:3] == [0, 3, 6]  # one keyframe every 0.3 s at 10 Hz


def test_objects_are_judged_moving_or_parked_and_the_check_can_be_turned_off(dataset):
    sequence = KittiSequence(dataset / "sequences" / "04")
    _, stats = run_sequence(sequence, LimoConfig(), max_frames=20, progress=False)
    # The street has parked cars along both kerbs and oncoming traffic.
    assert sum(stats.moving_objects) > 0 and sum(stats.parked_objects) > 0
    _, off = run_sequence(sequence, LimoConfig().replace(moving_object_window_px=0), max_frames=20, progress=False)
    assert sum(off.moving_objects) == sum(off.parked_objects) == 0


def test_limo_eval_prints_the_errors_and_writes_the_plots(dataset, run_output, tmp_path, capsys):
    code = eval_main(
        ["--gt", str(dataset / "poses" / "04.txt"), "--est", str(run_output), "--plots", str(tmp_path), "--lengths", *LENGTHS]
    )
    assert code == 0
    printed = capsys.readouterr().out
    assert "t_err" in printed and "deg/100m" in printed and "APE RMSE" in printed
    t_err = float(printed.split("t_err")[1].split("%")[0])
    truth, estimate = read_poses(dataset / "poses" / "04.txt"), read_poses(run_output)
    assert t_err == pytest.approx(kitti_errors([(truth, estimate)], lengths=[10.0, 20.0, 40.0])[0], abs=1e-3)
    assert (tmp_path / "04_trajectory.png").stat().st_size > 1000
    assert (tmp_path / "04_errors.png").stat().st_size > 1000


def test_clis_exit_2_with_one_line_naming_the_problem(dataset, tmp_path, capsys):
    broken = tmp_path / "sequences" / "04"
    shutil.copytree(dataset / "sequences" / "04", broken)
    (broken / "calib.txt").write_text("P0: 1 2\n")
    with pytest.raises(SystemExit) as error:
        run_main([str(broken), "--out", str(tmp_path / "x.txt")])
    assert error.value.code == 2
    message = capsys.readouterr().err.strip()
    assert message.count("\n") == 0 and "calib.txt:1: P0 needs 12 numbers (a 3x4 matrix), got 2" in message
    with pytest.raises(SystemExit) as error:
        run_main([str(dataset / "sequences" / "04"), "--out", str(tmp_path / "x.txt"), "--set", "vegetation_weight=2"])
    assert error.value.code == 2 and "landmarks.vegetation_weight=2 must be in [0, 1]" in capsys.readouterr().err
    short = tmp_path / "short.txt"
    short.write_text("1 0 0 0 0 1 0 0 0 0 1 0\n" * 3)
    with pytest.raises(SystemExit) as error:
        eval_main(["--gt", str(dataset / "poses" / "04.txt"), "--est", str(short)])
    assert error.value.code == 2 and "has 3 poses but" in capsys.readouterr().err
    with pytest.raises(SystemExit) as error:
        synth_main([str(tmp_path / "s"), "--frames", "1"])
    assert error.value.code == 2 and "frames=1 must be >= 2" in capsys.readouterr().err


@pytest.mark.parametrize("frames", ["0", "-3"])
def test_limo_run_refuses_no_frames(dataset, tmp_path, capsys, frames):
    with pytest.raises(SystemExit) as error:
        run_main([str(dataset / "sequences" / "04"), "--out", str(tmp_path / "x.txt"), "--max-frames", frames])
    assert error.value.code == 2
    assert (
        capsys.readouterr().err.strip()
        == f"limo-run: error: --max-frames {frames} must be >= 1 (leave it out to process every frame)"
    )
    with pytest.raises(ValueError, match=r"max_frames=0 must be >= 1"):
        run_sequence(KittiSequence(dataset / "sequences" / "04"), max_frames=0)


def test_limo_run_refuses_a_folder_as_out(dataset, tmp_path, capsys):
    with pytest.raises(SystemExit) as error:
        run_main([str(dataset / "sequences" / "04"), "--out", str(tmp_path)])
    assert error.value.code == 2
    message = capsys.readouterr().err.strip()
    assert message.count("\n") == 0 and f"--out {tmp_path} is a folder; name the poses file to write" in message


def test_limo_run_warns_about_a_bad_poses_file_and_goes_on(dataset, tmp_path, capsys):
    root = tmp_path / "data"
    shutil.copytree(dataset / "sequences" / "04", root / "sequences" / "04")
    (root / "poses").mkdir()
    (root / "poses" / "04.txt").write_text("1 0 0 0 0 1 0 0 0 0 1 0\n" * 3)
    out = tmp_path / "04.txt"
    assert run_main([str(root / "sequences" / "04"), "--out", str(out), "--max-frames", "4", "--no-progress"]) == 0
    captured = capsys.readouterr()
    assert f"limo-run: warning: {root / 'poses' / '04.txt'}: 3 poses but {FRAMES} frames" in captured.err
    assert "going on without ground truth" in captured.err and "APE" not in captured.out
    assert len(read_poses(out)) == 4


def test_lost_tracking_raises(dataset):
    sequence = KittiSequence(dataset / "sequences" / "04")
    with pytest.raises(TrackingLostError, match="features tracked"):
        run_sequence(sequence, LimoConfig().replace(min_tracked_features=100000), max_frames=3, progress=False)


def test_ga_target_fitness_is_one_over_the_mean_error(dataset):
    from limo_py.ga_target import TARGET, LimoFitness

    space = TARGET.default_space()
    assert space.names == (
        "outlier_rejection_quantile",
        "max_landmarks_near",
        "max_landmarks_middle",
        "max_landmarks_far",
        "vegetation_weight",
    )
    fitness = LimoFitness(sequences=[str(dataset / "04")], metric="ape", max_frames=12)
    params = {
        "outlier_rejection_quantile": 0.95,
        "max_landmarks_near": 400,
        "max_landmarks_middle": 400,
        "max_landmarks_far": 400,
        "vegetation_weight": 0.9,
    }
    value, metrics = fitness(params, seed=0)
    assert value == pytest.approx(1.0 / metrics["04"]["ape_rmse_m"])
    with pytest.raises(ValueError, match="genes must be LimoConfig parameters: unknown LimoConfig parameter 'delta'"):
        fitness({"delta": 0.5}, seed=0)
    from ga_tune.errors import ConfigError
    from ga_tune.space import FloatGene, SearchSpace

    TARGET.check_space(space)  # its own space passes; a misspelt gene is refused before the GA starts
    with pytest.raises(ConfigError, match=r"genes \['delta'\] are not hyperparameters of target 'limo'"):
        TARGET.check_space(SearchSpace([FloatGene("delta", 0.0, 1.0, 0.5)]))


def test_a_sequence_too_short_for_the_segments_is_refused_before_the_ga_starts(dataset, tmp_path, capsys):
    from ga_tune.cli import main as ga_main
    from limo_py.ga_target import LimoFitness

    with pytest.raises(ValueError, match=r"over its first 12 frames is 1\d\.\d m, shorter than .* 100 m; give shorter"):
        LimoFitness(sequences=[str(dataset / "04")], max_frames=12)
    LimoFitness(sequences=[str(dataset / "04")], max_frames=12, metric="ape")  # the APE needs no segments
    argv = ["--target", "limo", "--sequences", str(dataset / "04"), "--max-frames", "12", "--out", str(tmp_path / "ga")]
    assert ga_main(argv) == 2
    assert "--metric ape" in capsys.readouterr().err and not (tmp_path / "ga").exists()


def test_tiny_ga_tune_run_completes(dataset, tmp_path):
    from ga_tune.cli import main as ga_main

    out = tmp_path / "ga"
    argv = [
        "--target", "limo", "--sequences", str(dataset / "04"), "--max-frames", "12", "--lengths", "5", "10",
        "--mode", "generational", "--population", "2", "--generations", "1", "--executor", "serial",
        "--out", str(out), "--no-progress", "--no-report",
    ]  # fmt: skip
    assert ga_main(argv) == 0
    records = [json.loads(line) for line in (out / "journal.jsonl").read_text().splitlines()]
    assert len(records) >= 2
    ok = [r for r in records if r["status"] == "ok"]
    assert ok, [r.get("error") for r in records]
    assert all(r["fitness"] > 0 for r in ok)
    assert (out / "best.yaml").exists()


def test_the_threaded_bundle_adjustment_gives_the_same_trajectory_to_the_last_bit(dataset):
    sequence = KittiSequence(dataset / "sequences" / "04")
    threads_before = threading.active_count()
    threaded, on_thread = run_sequence(sequence, LimoConfig().replace(threaded=True), max_frames=20, progress=False)
    inline, in_line = run_sequence(sequence, LimoConfig().replace(threaded=False), max_frames=20, progress=False)
    assert on_thread.ba_runs > 0 and on_thread.ba_runs == in_line.ba_runs and on_thread.ba_resolves == in_line.ba_resolves
    assert on_thread.keyframes == in_line.keyframes
    np.testing.assert_array_equal(threaded, inline)
    assert threading.active_count() == threads_before  # run_sequence leaves no backend thread behind


@pytest.mark.parametrize("threaded", [True, False])
def test_an_error_in_the_bundle_adjustment_reaches_the_caller(dataset, monkeypatch, threaded):
    def broken(*args, **kwargs):
        raise FloatingPointError("the adjustment failed")

    monkeypatch.setattr("limo_py.pipeline.bundle_adjust", broken)
    sequence = KittiSequence(dataset / "sequences" / "04")
    with pytest.raises(FloatingPointError, match="the adjustment failed"):
        run_sequence(sequence, LimoConfig().replace(threaded=threaded), max_frames=10, progress=False)


def test_the_affine_track_refinement_is_off_by_default_and_used_when_asked(dataset, monkeypatch):
    import limo_py.features as features

    calls = []
    refine = features.affine_refine

    def counting(*args, **kwargs):
        calls.append(kwargs["iterations"])
        return refine(*args, **kwargs)

    monkeypatch.setattr(features, "affine_refine", counting)
    sequence = KittiSequence(dataset / "sequences" / "04")
    plain, _ = run_sequence(sequence, LimoConfig(), max_frames=8, progress=False)
    assert set(calls) == {0}  # called with 0 iterations: the KLT positions are kept
    calls.clear()
    refined, _ = run_sequence(sequence, LimoConfig().replace(klt_affine_iterations=6), max_frames=8, progress=False)
    assert set(calls) == {6} and len(calls) == 7  # every frame after the first
    assert not np.array_equal(plain, refined)
    np.testing.assert_allclose(refined[-1, :3, 3], plain[-1, :3, 3], atol=0.05)  # the same drive, to a few cm


def test_a_threaded_run_holds_blas_to_one_thread_and_gives_it_back(dataset, monkeypatch):
    from threadpoolctl import threadpool_info, threadpool_limits

    import limo_py.pipeline as pipeline

    def blas_threads() -> list[int]:
        return [info["num_threads"] for info in threadpool_info() if info["user_api"] == "blas"]

    during: list[list[int]] = []
    adjust = pipeline.bundle_adjust

    def watching(*args, **kwargs):
        during.append(blas_threads())
        return adjust(*args, **kwargs)

    monkeypatch.setattr(pipeline, "bundle_adjust", watching)
    with threadpool_limits(limits=2, user_api="blas"):  # as OpenBLAS starts on a 2-core machine
        before = blas_threads()
        run_sequence(KittiSequence(dataset / "sequences" / "04"), LimoConfig(), max_frames=10, progress=False)
        after = blas_threads()
    assert before and all(threads == 2 for threads in before)
    assert during and all(threads == [1] * len(before) for threads in during)  # on the backend thread, too
    assert after == before
