"""Writing a synthetic sequence in the KITTI odometry layout."""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from limo_py.kitti import IMAGE_DIR, LABEL_DIR, LIDAR_DIR, RIGHT_IMAGE_DIR, Calibration, write_calibration, write_poses
from limo_py.synth.presets import PRESETS
from limo_py.synth.render import KITTI_BASELINE_M, RaycastFrame, SensorRig
from limo_py.synth.world import World

FRAME_RATE_HZ = 10.0


def rig_calibration(rig: SensorRig) -> Calibration:
    """
    :param rig: the sensor rig
    :return: its KITTI calibration: P0 and P2 for camera 0, P1 and P3 for the camera 0.54 m to its right, and Tr
    """
    k = rig.camera_matrix
    p0 = np.hstack([k, np.zeros((3, 1))])
    p1 = p0.copy()
    p1[0, 3] = -k[0, 0] * KITTI_BASELINE_M
    # No colour cameras are rendered; P2/P3 repeat P0/P1 so that tools expecting four matrices find them.
    return Calibration(projections={"P0": p0, "P1": p1, "P2": p0.copy(), "P3": p1.copy()}, velo_to_cam=rig.velo_to_cam)


def write_sequence(
    dataset_dir: str | os.PathLike,
    *,
    preset: str,
    frames: int,
    seed: int = 0,
    sequence: str | None = None,
    rig: SensorRig | None = None,
    stereo: bool = False,
    progress: bool = True,
) -> Path:
    """
    Render a synthetic sequence and write it as ``DATASET/sequences/NN`` plus ``DATASET/poses/NN.txt``.

    :param dataset_dir: the dataset root
    :param preset: scene preset, one of ``PRESETS`` ("00" urban loop, "01" highway, "04" straight street)
    :param frames: number of frames (10 Hz)
    :param seed: random seed; the same seed gives the same files
    :param sequence: sequence folder name (defaults to the preset name)
    :param rig: the sensor rig (defaults to KITTI's at full resolution)
    :param stereo: also render camera 1 into ``image_1``
    :param progress: show a progress bar
    :return: the sequence folder
    """
    if preset not in PRESETS:
        raise ValueError(f"{preset=} is not a preset; choose one of {sorted(PRESETS)}")
    if frames < 2:
        raise ValueError(f"{frames=} must be >= 2")
    rig = rig or SensorRig()
    scene = PRESETS[preset]
    duration = (frames - 1) / FRAME_RATE_HZ
    world = World(scene, seed=seed, extent_m=scene.speed_mps * (1 + scene.speed_variation) * duration)
    name = sequence or preset
    seq_dir = Path(dataset_dir) / "sequences" / name
    folders = [IMAGE_DIR, LIDAR_DIR, LABEL_DIR] + ([RIGHT_IMAGE_DIR] if stereo else [])
    for folder in folders:
        (seq_dir / folder).mkdir(parents=True, exist_ok=True)
    right_offset = np.eye(4)
    right_offset[0, 3] = KITTI_BASELINE_M
    poses = []
    for index in tqdm(range(frames), desc=f"limo-synth {name}", unit="frame", disable=not progress):
        time_s = index / FRAME_RATE_HZ
        # One noise stream per sensor, so that rendering camera 1 or not leaves the other files unchanged.
        left_rng, right_rng, lidar_rng = (np.random.default_rng([seed, index, sensor]) for sensor in range(3))
        body = world.body_pose(time_s)
        camera_pose = body @ rig.camera_in_body
        poses.append(camera_pose)
        frame = RaycastFrame(world.mesh_at(time_s))
        image, label_image = frame.render_camera(camera_pose, rig, left_rng)
        cv2.imwrite(str(seq_dir / IMAGE_DIR / f"{index:06d}.png"), image)
        cv2.imwrite(str(seq_dir / LABEL_DIR / f"{index:06d}.png"), label_image)
        if stereo:
            right, _ = frame.render_camera(camera_pose @ right_offset, rig, right_rng)
            cv2.imwrite(str(seq_dir / RIGHT_IMAGE_DIR / f"{index:06d}.png"), right)
        frame.scan_lidar(body @ rig.lidar_in_body, rig, lidar_rng).tofile(seq_dir / LIDAR_DIR / f"{index:06d}.bin")
    (seq_dir / "times.txt").write_text("".join(f"{i / FRAME_RATE_HZ:e}\n" for i in range(frames)))
    write_calibration(seq_dir / "calib.txt", rig_calibration(rig))
    first_inverse = np.linalg.inv(poses[0])
    write_poses(Path(dataset_dir) / "poses" / f"{name}.txt", np.array([first_inverse @ p for p in poses]))
    return seq_dir
