"""
The ``limo`` target of ``ga-tune`` (GA-LIMO, dissertation section 2.3): the fitness of a chromosome is
1 / mean translation error of limo_py over the tuning sequences. This is the only limo_py module that imports
ga_tune; ga_tune finds it through the ``ga_tune.targets`` entry point.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ga_tune.space import FloatGene, IntGene, SearchSpace
from ga_tune.targets.base import TargetSpec, require_known_genes
from limo_py.config import LimoConfig, parse_overrides
from limo_py.metrics import KITTI_LENGTHS, trajectory_distances

METRICS = ("kitti", "ape")


def default_space(**_options: Any) -> SearchSpace:
    """:return: the five GA-LIMO genes in the dissertation's chromosome order (delta, near, middle, far, mu)"""
    return SearchSpace(
        [
            FloatGene("outlier_rejection_quantile", 0.0, 1.0, 0.001),
            IntGene("max_landmarks_near", 0, 999),
            IntGene("max_landmarks_middle", 0, 999),
            IntGene("max_landmarks_far", 0, 999),
            FloatGene("vegetation_weight", 0.0, 1.0, 0.001),
        ]
    )


def config_from_params(params: Mapping[str, float | int], base: LimoConfig | None = None) -> LimoConfig:
    """
    :param params: decoded genes, named after :class:`~limo_py.config.LimoConfig` parameters
    :param base: the configuration the genes change (defaults to ``LimoConfig()``)
    :return: the configuration to evaluate
    """
    base = base or LimoConfig()
    try:
        kinds = {name: type(base.get(name)) for name in params}
    except ValueError as error:
        raise ValueError(f"genes must be LimoConfig parameters: {error}") from None
    # Integer parameters (landmark counts) may arrive as floats from a YAML space: round them.
    return base.replace(**{name: int(round(v)) if kinds[name] is int else float(v) for name, v in params.items()})


class LimoFitness:
    """
    ``(params, seed) -> (1 / mean translation error, metrics)`` over one or more KITTI-layout sequences.

    :param sequences: sequence folders (``DATASET/sequences/NN`` or ``DATASET/NN``) with ground truth
    :param metric: ``kitti`` (devkit translational error in %, as the dissertation) or ``ape`` (APE RMSE in m
        after SE(3) alignment, as the authors' code)
    :param lengths: devkit segment lengths in m (shorter ones for short sequences)
    :param max_frames: evaluate only the first frames of each sequence
    :param overrides: fixed LimoConfig parameters applied before the genes
    :raises ValueError: before any evaluation, for a sequence that cannot be scored: unreadable, without ground
        truth, or (``kitti``) with a path shorter than the shortest segment length
    """

    def __init__(
        self,
        *,
        sequences: list[str],
        metric: str = "kitti",
        lengths: tuple[float, ...] = KITTI_LENGTHS,
        max_frames: int | None = None,
        overrides: dict[str, Any] | None = None,
    ) -> None:
        if metric not in METRICS:
            raise ValueError(f"{metric=} must be one of {METRICS}")
        if not sequences:
            raise ValueError("give at least one sequence to tune on (--sequences)")
        if max_frames is not None and max_frames < 1:
            raise ValueError(f"--max-frames {max_frames} must be >= 1 (leave it out to use every frame)")
        self.sequences = [str(s) for s in sequences]
        self.metric = metric
        self.lengths = tuple(float(x) for x in lengths)
        self.max_frames = max_frames
        self.base = LimoConfig().replace(**(overrides or {}))
        for path in self.sequences:
            self._check(path)

    def _check(self, path: str) -> None:
        """Refuse a sequence that every evaluation would fail on, so that the GA does not start at all."""
        from limo_py.kitti import KittiFormatError, KittiSequence, resolve_sequence_dir

        poses = KittiSequence(resolve_sequence_dir(path)).poses
        if poses is None:
            raise KittiFormatError(f"{path}: no ground-truth poses (DATASET/poses/NN.txt); the fitness needs them")
        if self.metric == "kitti":
            used = poses[: self.max_frames]
            length = float(trajectory_distances(used)[-1])
            if length < min(self.lengths):
                frames = f"over its first {len(used)} frames " if self.max_frames is not None else ""
                raise ValueError(
                    f"{path}: the ground-truth path {frames}is {length:.1f} m, shorter than the shortest segment length "
                    f"{min(self.lengths):g} m; give shorter segments (--lengths {length / 4:.0f} {length / 2:.0f}), "
                    "more frames, or --metric ape"
                )

    def __call__(self, params: Mapping[str, float | int], seed: int) -> tuple[float, dict[str, Any]]:
        from limo_py.kitti import KittiFormatError, KittiSequence, resolve_sequence_dir
        from limo_py.metrics import ape_rmse, kitti_errors
        from limo_py.pipeline import run_sequence

        config = config_from_params(dict(params), self.base.replace(seed=int(seed)))
        errors: list[float] = []
        metrics: dict[str, Any] = {}
        for path in self.sequences:
            sequence = KittiSequence(resolve_sequence_dir(path))  # its ground truth was checked by __init__
            poses, stats = run_sequence(sequence, config, max_frames=self.max_frames, progress=False)
            truth = sequence.poses
            if truth is None:  # checked by __init__; the files changed since
                raise KittiFormatError(f"{path}: the ground-truth poses are gone")
            truth = truth[: len(poses)]
            ape = ape_rmse(truth, poses)
            t_err: float | None
            r_err: float | None
            try:
                t_err, r_err = kitti_errors([(truth, poses)], lengths=self.lengths)
            except ValueError:
                if self.metric == "kitti":
                    raise
                t_err = r_err = None  # the APE fitness does not need segments; the path is shorter than them
            errors.append(ape if t_err is None or self.metric == "ape" else t_err)
            metrics[sequence.name] = {"t_err_percent": t_err, "r_err_deg_per_100m": r_err, "ape_rmse_m": ape}
            metrics[sequence.name]["seconds_per_frame"] = stats.seconds_per_frame
        mean_error = float(np.mean(errors))
        if not np.isfinite(mean_error) or mean_error <= 0:
            raise ValueError(f"mean translation error {mean_error!r} is not a positive number")
        metrics["mean_error"] = mean_error
        metrics["metric"] = self.metric
        return 1.0 / mean_error, metrics


def _add_arguments(group: Any) -> None:
    group.add_argument(
        "--sequences",
        nargs="+",
        default=["data/synth/01", "data/synth/04"],
        help="sequences to tune on (DATASET/NN or DATASET/sequences/NN)",
    )
    group.add_argument(
        "--metric", choices=METRICS, default="kitti", help="kitti: devkit t_err in %% (default); ape: APE RMSE in m"
    )
    group.add_argument(
        "--lengths",
        type=float,
        nargs="+",
        default=list(KITTI_LENGTHS),
        help="devkit segment lengths in m (default 100 .. 800)",
    )
    group.add_argument("--max-frames", type=int, default=None, help="evaluate only the first frames of each sequence")
    group.add_argument(
        "--limo-set", action="append", default=[], metavar="NAME=VALUE", help="fix a LimoConfig parameter (repeatable)"
    )


def _make(
    *,
    sequences: list[str],
    metric: str = "kitti",
    lengths: tuple[float, ...] | list[float] = KITTI_LENGTHS,
    max_frames: int | None = None,
    limo_set: tuple[str, ...] | list[str] = (),
) -> LimoFitness:
    return LimoFitness(
        sequences=list(sequences),
        metric=metric,
        lengths=tuple(lengths),
        max_frames=max_frames,
        overrides=parse_overrides(list(limo_set), option="--limo-set"),
    )


TARGET = TargetSpec(
    name="limo",
    summary="GA-LIMO: limo_py odometry on KITTI-layout sequences, fitness 1 / mean translation error",
    make=_make,
    add_arguments=_add_arguments,
    default_space=default_space,
    check_space=lambda space, **options: require_known_genes(space, LimoConfig.parameter_names(short=True), "limo"),
    preload=("cv2", "scipy.optimize", "limo_py.pipeline"),
)
