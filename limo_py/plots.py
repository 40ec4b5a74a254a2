"""The paper's plots: the trajectory against ground truth (top view) and the translation error over poses."""

from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from limo_py.metrics import ape_errors, umeyama_alignment  # noqa: E402


def plot_trajectories(
    path: str | os.PathLike, ground_truth: np.ndarray, estimates: dict[str, np.ndarray], *, title: str = ""
) -> None:
    """
    Top view (KITTI x against z) of the ground truth and one or more SE(3)-aligned estimates.

    :param path: the PNG to write
    :param ground_truth: (N, 4, 4) poses
    :param estimates: label to (N, 4, 4) estimated poses
    :param title: figure title
    """
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.plot(ground_truth[:, 0, 3], ground_truth[:, 2, 3], "k--", label="ground truth")
    for label, poses in estimates.items():
        transform = umeyama_alignment(poses[:, :3, 3], ground_truth[:, :3, 3])
        aligned = poses[:, :3, 3] @ transform[:3, :3].T + transform[:3, 3]
        ax.plot(aligned[:, 0], aligned[:, 2], label=label)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend()
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_errors(
    path: str | os.PathLike, ground_truth: np.ndarray, estimates: dict[str, np.ndarray], *, title: str = ""
) -> None:
    """
    The absolute position error (after SE(3) alignment) of each pose, as in the paper's figure 2.3a.

    :param path: the PNG to write
    :param ground_truth: (N, 4, 4) poses
    :param estimates: label to (N, 4, 4) estimated poses
    :param title: figure title
    """
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for label, poses in estimates.items():
        errors = ape_errors(ground_truth, poses)
        ax.plot(errors, label=f"{label} (RMSE {np.sqrt(np.mean(errors**2)):.3f} m)")
    ax.set_xlabel("pose")
    ax.set_ylabel("APE [m]")
    ax.legend()
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
