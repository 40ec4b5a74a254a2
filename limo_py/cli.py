"""Command-line tools: ``limo-run``, ``limo-eval`` and ``limo-synth``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from limo_py.config import LimoConfig, parse_overrides
from limo_py.kitti import KittiFormatError, KittiSequence, read_poses, write_poses
from limo_py.metrics import KITTI_LENGTHS, ape_rmse, kitti_errors


def _fail(prog: str, message: str) -> None:
    print(f"{prog}: error: {message}", file=sys.stderr)
    raise SystemExit(2)


def run_main(argv: list[str] | None = None) -> int:
    """``limo-run SEQ_DIR --out poses.txt``: run the odometry on a KITTI-layout sequence."""
    from limo_py.pipeline import TrackingLostError, run_sequence

    parser = argparse.ArgumentParser(
        prog="limo-run", description="LIMO lidar-monocular odometry on a KITTI odometry sequence folder."
    )
    parser.add_argument("sequence", help="the sequences/NN folder (image_0, velodyne, calib.txt, times.txt)")
    parser.add_argument("--out", required=True, help="poses file to write (KITTI format, 12 floats a line)")
    parser.add_argument("--labels", help="per-pixel label folder (default: labels_0 inside the sequence, when present)")
    parser.add_argument(
        "--set", action="append", default=[], metavar="NAME=VALUE", help="override a LimoConfig parameter (repeatable)"
    )
    parser.add_argument("--max-frames", type=int, help="process only the first frames")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    args = parser.parse_args(argv)
    if args.max_frames is not None and args.max_frames < 1:
        _fail(parser.prog, f"--max-frames {args.max_frames} must be >= 1 (leave it out to process every frame)")
    if Path(args.out).is_dir():
        _fail(parser.prog, f"--out {args.out} is a folder; name the poses file to write, e.g. {Path(args.out) / 'NN.txt'}")
    try:
        config = LimoConfig().replace(**parse_overrides(args.set))
        sequence = KittiSequence(args.sequence, label_dir=args.labels, poses_optional=True)
    except (KittiFormatError, ValueError, TypeError) as error:
        _fail(parser.prog, str(error))
    if sequence.poses_warning is not None:
        # The odometry does not need the ground truth: say why it is left out, and go on.
        print(f"{parser.prog}: warning: {sequence.poses_warning}; going on without ground truth", file=sys.stderr)
    try:
        poses, stats = run_sequence(sequence, config, max_frames=args.max_frames, progress=not args.no_progress)
    except KittiFormatError as error:
        _fail(parser.prog, str(error))
    except TrackingLostError as error:
        print(f"{parser.prog}: tracking lost: {error}", file=sys.stderr)
        return 1
    try:
        write_poses(args.out, poses)
    except OSError as error:
        _fail(parser.prog, f"cannot write --out {args.out}: {error.strerror or error}")
    summary = f"{len(poses)} poses -> {args.out}; {stats.seconds_per_frame:.3f} s/frame, {len(stats.keyframes)} keyframes"
    if sequence.poses is not None:
        summary += f", APE RMSE {ape_rmse(sequence.poses[: len(poses)], poses):.3f} m"
    print(summary)
    return 0


def eval_main(argv: list[str] | None = None) -> int:
    """``limo-eval --gt GT --est EST``: KITTI devkit errors, APE RMSE and the paper's plots."""
    parser = argparse.ArgumentParser(prog="limo-eval", description="KITTI odometry errors of an estimated trajectory.")
    parser.add_argument("--gt", required=True, help="ground-truth poses file")
    parser.add_argument("--est", required=True, help="estimated poses file (same number of lines)")
    parser.add_argument("--plots", help="folder for trajectory.png and errors.png (default: beside --est)")
    parser.add_argument("--no-plots", action="store_true", help="print the numbers only")
    parser.add_argument(
        "--lengths", type=float, nargs="+", default=list(KITTI_LENGTHS), help="segment lengths in m (devkit: 100 200 ... 800)"
    )
    args = parser.parse_args(argv)
    try:
        ground_truth, estimate = read_poses(args.gt), read_poses(args.est)
        if len(ground_truth) != len(estimate):
            raise ValueError(
                f"{args.est} has {len(estimate)} poses but {args.gt} has {len(ground_truth)}; they must be frame-aligned"
            )
        t_err, r_err = kitti_errors([(ground_truth, estimate)], lengths=args.lengths)
        ape = ape_rmse(ground_truth, estimate)
    except (KittiFormatError, ValueError) as error:
        _fail(parser.prog, str(error))
    print(f"t_err {t_err:.3f} %  r_err {r_err:.4f} deg/100m  APE RMSE {ape:.3f} m  ({len(estimate)} poses)")
    if not args.no_plots:
        from limo_py.plots import plot_errors, plot_trajectories

        folder = Path(args.plots) if args.plots else Path(args.est).parent
        folder.mkdir(parents=True, exist_ok=True)
        stem = Path(args.est).stem
        plot_trajectories(folder / f"{stem}_trajectory.png", ground_truth, {"estimate": estimate}, title=stem)
        plot_errors(folder / f"{stem}_errors.png", ground_truth, {"estimate": estimate}, title=stem)
        print(f"plots -> {folder / (stem + '_trajectory.png')}, {folder / (stem + '_errors.png')}")
    return 0


def synth_main(argv: list[str] | None = None) -> int:
    """``limo-synth DATASET --preset 04 --frames 100``: write a synthetic sequence in the KITTI layout."""
    from limo_py.synth import PRESETS, SensorRig, write_sequence
    from limo_py.synth.difficulty import parse_knobs

    parser = argparse.ArgumentParser(prog="limo-synth", description="Render a synthetic KITTI odometry sequence.")
    parser.add_argument("dataset", help="dataset root; writes DATASET/sequences/NN and DATASET/poses/NN.txt")
    parser.add_argument(
        "--preset",
        default="04",
        choices=sorted(PRESETS),
        help="clean: 00 urban loop, 01 highway, 04 straight street; hard (every difficulty knob on): 00h, 01h, 04h, 05h",
    )
    parser.add_argument(
        "--knob",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="change a difficulty knob of the preset, e.g. lidar_dropout=0.1 or shadows=False (repeatable)",
    )
    parser.add_argument("--frames", type=int, default=100, help="number of frames at 10 Hz")
    parser.add_argument("--seed", type=int, default=0, help="random seed (same seed, same files)")
    parser.add_argument("--sequence", help="sequence folder name (default: the preset name)")
    parser.add_argument("--scale", type=float, default=1.0, help="image resolution relative to KITTI's 1241x376")
    parser.add_argument("--azimuth-samples", type=int, default=2048, help="lidar samples per revolution")
    parser.add_argument("--stereo", action="store_true", help="also render camera 1 into image_1")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    args = parser.parse_args(argv)
    try:
        rig = SensorRig(scale=args.scale, azimuth_samples=args.azimuth_samples)
        knobs = parse_knobs(args.knob)
        seq_dir = write_sequence(
            args.dataset,
            preset=args.preset,
            frames=args.frames,
            seed=args.seed,
            sequence=args.sequence,
            rig=rig,
            stereo=args.stereo,
            progress=not args.no_progress,
            knobs=knobs,
        )
    except ValueError as error:
        _fail(parser.prog, str(error))
    print(f"{args.frames} frames -> {seq_dir}")
    return 0
