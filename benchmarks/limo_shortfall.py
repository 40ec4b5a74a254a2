"""
Where limo_py's short paths come from. On a hard render, given its true calibration (so that no mounting error
lengthens the path back), limo_py runs with its own feature depths and with the true ones (ray-cast into the synthetic
world at the same pixels, the same features keeping a depth). Each frame's motion step is also solved again from the
true positions of the same tracks, and each track with depth is measured along its true flow. The renders: the hard
preset with every knob on, with the camera knobs off, and with motion blur off; the trackers: KLT (the default), with
the affine refinement, and with the refinement and a border margin (tracks ending, and no corners, within 20 px of the
image's edge).

    python benchmarks/limo_shortfall.py --data /tmp/limo_shortfall --write-docs    # the documented run
    python benchmarks/limo_shortfall.py --data /tmp/limo_shortfall --frames 20     # a quick look

A track's error counts as a least-squares translation weighs it: ``sum(e . f) / sum(|f|^2)`` over the tracks, with
``f`` the true flow and ``e`` the track's error (tracks off by more than 20 % of their flow left out, as the motion's
robust loss leaves them). Writes ``<out>/limo_shortfall.md`` (``runs/limo_shortfall``), with ``--write-docs`` also
``docs/results/limo_shortfall.md``.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import machine_description  # noqa: E402
from _odometry import ensure_sequence, fitting_lengths, load_average, odometry_errors, with_true_calibration  # noqa: E402
from _page import add_page_arguments, write_pages  # noqa: E402

from limo_py.config import LimoConfig  # noqa: E402
from limo_py.depth import FeatureDepths, LidarImage  # noqa: E402
from limo_py.features import TrackedFeatures, within_margin  # noqa: E402
from limo_py.ground import GroundPlane  # noqa: E402
from limo_py.kitti import Calibration, KittiSequence  # noqa: E402
from limo_py.motion import MotionEstimate, estimate_motion, project  # noqa: E402
from limo_py.pipeline import LimoOdometry  # noqa: E402
from limo_py.synth import PRESETS, SensorRig  # noqa: E402
from limo_py.synth.render import RaycastFrame  # noqa: E402
from limo_py.synth.world import World  # noqa: E402
from limo_py.synth.writer import FRAME_RATE_HZ  # noqa: E402

NAME = "limo_shortfall"
PRESET, WORLD_SEED, PIPELINE_SEED = "00h", 1, 0
CAMERA_OFF = dict(
    auto_exposure=False, exposure_variation=0.0, vignetting=0.0, exposure_time_s=0.0, shot_noise=0.0, road_contrast=1.0,
    shadows=False,
)  # fmt: skip
#: render name suffix -> (label, knobs changed from the preset's)
RENDERS: dict[str, tuple[str, dict[str, object]]] = {
    "": ("every knob on", {}),
    "_nocam": ("camera knobs off", CAMERA_OFF),
    "_noblur": ("motion blur off", {"exposure_time_s": 0.0}),
}
BORDER_PX = 20.0
TRACKERS: dict[str, dict[str, object]] = {
    "KLT (default)": {},
    "KLT + affine 6": {"tracking.klt_affine_iterations": 6},
    f"KLT + affine 6 + border {BORDER_PX:.0f} px": {
        "tracking.klt_affine_iterations": 6,
        "tracking.border_margin_px": BORDER_PX,
    },
}
#: tracks off by more than this fraction of their flow are left out of the weighted error
MAX_RELATIVE_ERROR = 0.2
#: frames whose true translation is shorter than this (stops) are left out of the per-frame length ratios
MIN_STEP_M = 0.3


def flow_weighted_error(start: np.ndarray, tracked: np.ndarray, true_end: np.ndarray) -> float:
    """
    :param start: (N, 2) track positions in the earlier frame
    :param tracked: (N, 2) where the tracker put them
    :param true_end: (N, 2) where they truly are
    :return: the tracks' error along their true flow as a least-squares scale of the flow sees it,
        ``sum(e . f) / sum(|f|^2)`` (-0.01: the flows one per cent short), over the tracks off by at most
        ``MAX_RELATIVE_ERROR`` of their flow; NaN without such tracks
    """
    flow, error = true_end - start, tracked - true_end
    along = np.einsum("ij,ij->i", error, flow)
    squared = np.einsum("ij,ij->i", flow, flow)
    with np.errstate(divide="ignore", invalid="ignore"):
        use = (squared > 0) & (np.abs(along / squared) <= MAX_RELATIVE_ERROR)
    return float(along[use].sum() / squared[use].sum()) if use.any() else float("nan")


class TrueDepths:
    """The true depth at a pixel of a hard render's camera 0, ray-cast into the world the render was made from."""

    def __init__(self, preset: str, *, seed: int, frames: int, rig: SensorRig, knobs: dict[str, object]) -> None:
        scene = PRESETS[preset]
        scene = dataclasses.replace(scene, difficulty=scene.difficulty.replace(**knobs))
        self.world = World(scene, seed=seed, duration_s=(frames - 1) / FRAME_RATE_HZ)
        self.rig = rig
        self._static = RaycastFrame(self.world.static_mesh)
        self._k_inv = np.linalg.inv(rig.camera_matrix)

    def __call__(self, frame: int, pixels: np.ndarray) -> np.ndarray:
        """:return: (N,) the depth (camera z) of what each pixel sees (inf for the sky)"""
        time_s = frame / FRAME_RATE_HZ
        pose = self.world.body_poses(np.array([time_s]))[0] @ self.rig.camera_in_body
        moving = (self.world.crowns_at(time_s), self.world.traffic_at(time_s))
        layers = [self._static] + [RaycastFrame(mesh) for mesh in moving if mesh is not None]
        directions = (np.c_[pixels, np.ones(len(pixels))] @ self._k_inv.T) @ pose[:3, :3].T
        # a ray of z = 1 in the camera: the hit distance in units of its length is the depth
        return np.min([layer.hits(pose[:3, 3], directions)[0] for layer in layers], axis=0)


class DiagnosedOdometry(LimoOdometry):
    """limo_py that records each frame's depths and motion inputs, and with ``true_depth`` uses the true depths."""

    def __init__(
        self,
        calibration: Calibration,
        image_size: tuple[int, int],
        config: LimoConfig,
        *,
        true_depth: TrueDepths,
        substitute: bool,
    ) -> None:
        super().__init__(calibration, image_size, config)
        self.true_depth, self.substitute = true_depth, substitute
        self.depth_errors: list[np.ndarray] = []
        self.motions: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, MotionEstimate]] = {}

    def _feature_depths(
        self, features: TrackedFeatures, lidar: LidarImage, plane: GroundPlane | None, *, with_labels: bool
    ) -> FeatureDepths:
        estimated = super()._feature_depths(features, lidar, plane, with_labels=with_labels)
        has = np.isfinite(estimated.depth)
        true = np.full(len(has), np.nan)
        true[has] = self.true_depth(len(self._relative), features.points[has])
        ok = has & np.isfinite(true)
        self.depth_errors.append((estimated.depth[ok] - true[ok]) / true[ok])
        if not self.substitute:
            return estimated
        return dataclasses.replace(estimated, depth=np.where(ok, true, np.nan))

    def _motion(
        self, points_3d: np.ndarray, after: np.ndarray, before: np.ndarray, has_depth: np.ndarray, use: np.ndarray
    ) -> MotionEstimate:
        estimate = super()._motion(points_3d, after, before, has_depth, use)
        # the last call of a frame is the motion it keeps
        self.motions[len(self._relative)] = (
            points_3d[use[has_depth]],
            after[has_depth & use],
            before[~has_depth & use],
            after[~has_depth & use],
            estimate,
        )
        return estimate


def diagnose(
    sequence: KittiSequence, true_depth: TrueDepths, overrides: dict[str, object], *, substitute: bool, nominal: bool
) -> dict[str, float]:
    """One limo_py run and its diagnosis; :return: its errors, depth error, per-frame length ratios and track errors"""
    truth = sequence.poses
    assert truth is not None
    if not nominal:
        sequence, timing = with_true_calibration(sequence)
        overrides = overrides | timing
    config = LimoConfig().replace(seed=PIPELINE_SEED, **overrides)
    odometry = DiagnosedOdometry(
        sequence.calibration, sequence.image_size, config, true_depth=true_depth, substitute=substitute
    )
    try:
        for index in range(len(sequence)):
            image, scan, labels = sequence.read_image(index), sequence.read_lidar(index), sequence.read_labels(index)
            odometry.process(image, scan, float(sequence.times[index]), labels)
        odometry.finish()
    finally:
        odometry.close()
    result = odometry_errors(truth, odometry.poses(), fitting_lengths(truth))
    depth_errors = np.concatenate(odometry.depth_errors)
    result["depth_median"] = float(np.median(depth_errors))
    k, size = sequence.calibration.camera_matrix, sequence.image_size
    estimated, from_true, parts = [], [], {"all": [], "border": [], "inside": []}
    c = config.motion
    for frame, (points, observed, previous_2d, current_2d, estimate) in sorted(odometry.motions.items()):
        motion = np.linalg.inv(truth[frame]) @ truth[frame - 1]
        step = float(np.linalg.norm(motion[:3, 3]))
        if step < MIN_STEP_M or len(points) < c.min_pnp_points:
            continue
        estimated.append(np.linalg.norm(estimate.motion[:3, 3]) / step)
        start, true_end = project(points, k), project(points @ motion[:3, :3].T + motion[:3, 3], k)
        near = ~within_margin(observed, size, BORDER_PX)
        parts["all"].append((start, observed, true_end))
        parts["border"].append((start[near], observed[near], true_end[near]))
        parts["inside"].append((start[~near], observed[~near], true_end[~near]))
        if substitute:  # the motion step from the true positions of the same tracks (exact depths)
            again = estimate_motion(
                points, true_end, previous_2d, current_2d, k, prior=estimate.motion,
                reprojection_scale_px=c.reprojection_cauchy_px, epipolar_scale_px=c.epipolar_cauchy_px,
                min_pnp_points=c.min_pnp_points, max_iterations=c.max_iterations,
            )  # fmt: skip
            from_true.append(np.linalg.norm(again.motion[:3, 3]) / step)
    result["frame_ratio"] = float(np.median(estimated))
    result["frame_ratio_true_tracks"] = float(np.median(from_true)) if from_true else float("nan")
    for name, triples in parts.items():
        start, tracked, true_end = (np.concatenate(column) for column in zip(*triples))
        result[f"track_{name}"] = flow_weighted_error(start, tracked, true_end)
        result[f"tracks_{name}"] = float(len(start))
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", default="/tmp/limo_shortfall", help="where the sequences are kept")
    parser.add_argument("--frames", type=int, default=150, help="frames per sequence (10 Hz)")
    parser.add_argument("--scale", type=float, default=0.5, help="image scale (1: KITTI's 1241x376)")
    add_page_arguments(parser, NAME)
    args = parser.parse_args(argv)
    if args.frames < 20:
        parser.error(f"--frames {args.frames}: the diagnosis needs at least 20 frames")
    data, rig = Path(args.data), SensorRig(scale=args.scale)
    command = "python benchmarks/limo_shortfall.py " + " ".join(argv if argv is not None else sys.argv[1:])
    load_before, started = load_average(), time.time()
    rendered: list[str] = []
    table = [
        "| render | tracker | path ratio | frame ratio | path ratio, true depths | frame ratio, true depths | "
        "frame ratio, true tracks | tracks all (%) | within 20 px of the edge (%) | inside (%) | tracks within 20 px | "
        "t_err true cal. (%) | t_err true cal., true depths (%) | t_err nominal cal. (%) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    depth_notes = []
    for suffix, (label, knobs) in RENDERS.items():
        name = f"{PRESET}_s{WORLD_SEED}{suffix}"
        sequence = ensure_sequence(
            data, PRESET, seed=WORLD_SEED, frames=args.frames, rig=rig, name=name, rendered=rendered, knobs=knobs
        )
        true_depth = TrueDepths(PRESET, seed=WORLD_SEED, frames=args.frames, rig=rig, knobs=knobs)
        for tracker, overrides in TRACKERS.items():
            own = diagnose(sequence, true_depth, overrides, substitute=False, nominal=False)
            exact = diagnose(sequence, true_depth, overrides, substitute=True, nominal=False)
            nominal = diagnose(sequence, true_depth, overrides, substitute=False, nominal=True)
            if not overrides:
                depth_notes.append(f"{label} {100 * own['depth_median']:+.3f} %")
            cells = [f"{own['path_ratio']:.4f}", f"{own['frame_ratio']:.4f}", f"{exact['path_ratio']:.4f}"]
            cells += [f"{exact['frame_ratio']:.4f}", f"{exact['frame_ratio_true_tracks']:.4f}"]
            errors = [exact[f"track_{part}"] for part in ("all", "border", "inside")]
            cells += [f"{100 * error:+.2f}" if np.isfinite(error) else "none" for error in errors]
            cells += [f"{exact['tracks_border'] / exact['tracks_all']:.0%}"]
            cells += [f"{own['t_err']:.3f}", f"{exact['t_err']:.3f}", f"{nominal['t_err']:.3f}"]
            table.append(f"| {label} | {tracker} | {' | '.join(cells)} |")
            print(table[-1], flush=True)
    minutes = (time.time() - started) / 60.0
    lines = [
        f"Machine: {machine_description()}; load average at start {load_before}, at the end {load_average()}.",
        f"Command: `{command}` ({minutes:.0f} min, rendering {', '.join(rendered) or 'nothing'} included). Sequences: "
        f"preset {PRESET}, world seed {WORLD_SEED}, {args.frames} frames, scale {args.scale} ({rig.image_size[0]}x"
        f"{rig.image_size[1]}); limo_py pipeline seed {PIPELINE_SEED}, given each render's true camera-lidar mounting and "
        "lidar clock offset, but in the last column, which has calib.txt's (what a user has).",
        "",
        "Path ratio: estimated over true path length. Frame ratio: the median over the frames (those moving at least "
        f"{MIN_STEP_M} m) of the estimated frame-to-frame translation's length over the true one; with true tracks: the "
        "motion step solved again from the true positions of the same tracks, with the true depths. Tracks: the error "
        "of the tracks with depth along their true flow, weighted as a least-squares translation weighs it (negative: "
        "short), in the runs with true depths; 'within 20 px of the edge' are those the tracker put there. Median "
        f"depth error of limo_py's own depths against the true ones: {', '.join(depth_notes)}.",
        "",
        *table,
    ]
    write_pages(args, NAME, "Where limo_py's short paths come from", "\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
