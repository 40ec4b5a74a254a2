"""
Odometry error measures: the KITTI devkit's segment errors (``evaluate_odometry.cpp``) and evo's APE RMSE after
an SE(3) Umeyama alignment.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

#: Segment lengths of the KITTI odometry benchmark, in metres.
KITTI_LENGTHS: tuple[float, ...] = (100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0)
#: The devkit starts a segment at every 10th frame.
KITTI_STEP = 10


@dataclass(frozen=True, kw_only=True)
class SegmentErrors:
    """
    Per-segment errors of the KITTI devkit.

    :param first_frame: start frame of each segment
    :param length: segment length in metres
    :param t_err: translational error per metre (a fraction; times 100 gives %)
    :param r_err: rotational error in radians per metre
    """

    first_frame: np.ndarray
    length: np.ndarray
    t_err: np.ndarray
    r_err: np.ndarray

    @property
    def translation_percent(self) -> float:
        """:return: the mean translational error in %"""
        return float(np.mean(self.t_err) * 100.0)

    @property
    def rotation_deg_per_100m(self) -> float:
        """:return: the mean rotational error in degrees per 100 m"""
        return float(np.degrees(np.mean(self.r_err)) * 100.0)


def _check_pair(ground_truth: np.ndarray, estimate: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    gt = _as_poses(ground_truth, "ground_truth")
    est = _as_poses(estimate, "estimate")
    if len(gt) != len(est):
        raise ValueError(f"ground truth has {len(gt)} poses but the estimate {len(est)}; they must be frame-aligned")
    return gt, est


def _as_poses(poses: np.ndarray, name: str) -> np.ndarray:
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] not in ((4, 4), (3, 4)):
        raise ValueError(f"{name}.shape={poses.shape} must be (N, 4, 4) or (N, 3, 4)")
    if len(poses) < 2:
        raise ValueError(f"{name} has {len(poses)} pose(s); at least two are needed")
    if not np.all(np.isfinite(poses)):
        raise ValueError(f"{name} holds NaN or infinite values")
    if poses.shape[1] == 3:
        full = np.tile(np.eye(4), (len(poses), 1, 1))
        full[:, :3] = poses
        poses = full
    return poses


def trajectory_distances(poses: np.ndarray) -> np.ndarray:
    """
    :param poses: (N, 4, 4) poses
    :return: the path length travelled up to each frame (the devkit's ``trajectoryDistances``)
    """
    steps = np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(steps)])


def kitti_segment_errors(
    ground_truth: np.ndarray,
    estimate: np.ndarray,
    *,
    lengths: Sequence[float] = KITTI_LENGTHS,
    step: int = KITTI_STEP,
) -> SegmentErrors:
    """
    The KITTI devkit's errors over all segments of one sequence, computed exactly as ``calcSequenceErrors``:
    for every ``step``-th first frame and each length L, the last frame is the first whose ground-truth path
    length exceeds the first's by more than L; the error pose is ``inv(inv(Pe_f) Pe_l) (inv(Pg_f) Pg_l)``.

    :param ground_truth: (N, 4, 4) or (N, 3, 4) ground-truth poses
    :param estimate: estimated poses, frame-aligned with the ground truth
    :param lengths: segment lengths in metres
    :param step: spacing of first frames
    :return: the per-segment errors
    :raises ValueError: on mismatched inputs or when the trajectory is shorter than the shortest length
    """
    gt, est = _check_pair(ground_truth, estimate)
    if step < 1 or not lengths or min(lengths) <= 0:
        raise ValueError(f"{step=} must be >= 1 and {lengths=} positive and non-empty")
    dist = trajectory_distances(gt)
    firsts, seg_lengths, t_errs, r_errs = [], [], [], []
    for first in range(0, len(gt), step):
        for length in lengths:
            beyond = np.nonzero(dist[first:] > dist[first] + length)[0]
            if beyond.size == 0:
                continue
            last = first + int(beyond[0])
            delta_gt = np.linalg.inv(gt[first]) @ gt[last]
            delta_est = np.linalg.inv(est[first]) @ est[last]
            error = np.linalg.inv(delta_est) @ delta_gt
            cos_angle = np.clip(0.5 * (np.trace(error[:3, :3]) - 1.0), -1.0, 1.0)
            firsts.append(first)
            seg_lengths.append(length)
            t_errs.append(np.linalg.norm(error[:3, 3]) / length)
            r_errs.append(np.arccos(cos_angle) / length)
    if not t_errs:
        raise ValueError(
            f"the ground-truth path ({dist[-1]:.1f} m) is shorter than the shortest segment ({min(lengths)} m); "
            "use shorter lengths or the APE"
        )
    return SegmentErrors(
        first_frame=np.asarray(firsts),
        length=np.asarray(seg_lengths, dtype=np.float64),
        t_err=np.asarray(t_errs),
        r_err=np.asarray(r_errs),
    )


def kitti_errors(
    pairs: Sequence[tuple[np.ndarray, np.ndarray]],
    *,
    lengths: Sequence[float] = KITTI_LENGTHS,
    step: int = KITTI_STEP,
) -> tuple[float, float]:
    """
    The devkit's summary over one or more sequences: averages pooled over all segments of all sequences.

    :param pairs: (ground truth, estimate) per sequence
    :param lengths: segment lengths in metres
    :param step: spacing of first frames
    :return: translational error in % and rotational error in degrees per 100 m
    """
    segments = [kitti_segment_errors(gt, est, lengths=lengths, step=step) for gt, est in pairs]
    if not segments:
        raise ValueError("no sequences given")
    t_err = np.concatenate([s.t_err for s in segments])
    r_err = np.concatenate([s.r_err for s in segments])
    return float(np.mean(t_err) * 100.0), float(np.degrees(np.mean(r_err)) * 100.0)


def umeyama_alignment(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """
    The rigid transform (no scale) that best maps ``source`` points onto ``target`` points in the least-squares
    sense (Umeyama 1991).

    :param source: (N, 3) points
    :param target: (N, 3) points
    :return: the 4x4 transform T with ``target ~ T * source``
    """
    mu_s, mu_t = source.mean(axis=0), target.mean(axis=0)
    covariance = (target - mu_t).T @ (source - mu_s) / len(source)
    u, _, vt = np.linalg.svd(covariance)
    sign = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        sign[2, 2] = -1.0
    rotation = u @ sign @ vt
    transform = np.eye(4)
    transform[:3, :3] = rotation
    transform[:3, 3] = mu_t - rotation @ mu_s
    return transform


def ape_errors(ground_truth: np.ndarray, estimate: np.ndarray, *, align: bool = True) -> np.ndarray:
    """
    Absolute position error per pose (evo ``ape`` on the translation part).

    :param ground_truth: (N, 4, 4) or (N, 3, 4) poses
    :param estimate: frame-aligned estimated poses
    :param align: SE(3)-align the estimate to the ground truth first (evo's ``--align``)
    :return: (N,) position errors in metres
    """
    gt, est = _check_pair(ground_truth, estimate)
    positions = est[:, :3, 3]
    if align:
        transform = umeyama_alignment(positions, gt[:, :3, 3])
        positions = positions @ transform[:3, :3].T + transform[:3, 3]
    return np.linalg.norm(positions - gt[:, :3, 3], axis=1)


def ape_rmse(ground_truth: np.ndarray, estimate: np.ndarray, *, align: bool = True) -> float:
    """
    :param ground_truth: (N, 4, 4) or (N, 3, 4) poses
    :param estimate: frame-aligned estimated poses
    :param align: SE(3)-align first
    :return: the RMSE of the absolute position errors in metres
    """
    errors = ape_errors(ground_truth, estimate, align=align)
    return float(np.sqrt(np.mean(errors**2)))
