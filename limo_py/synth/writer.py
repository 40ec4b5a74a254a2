"""Writing a synthetic sequence in the KITTI odometry layout."""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import cv2
import numpy as np
from scipy.spatial.transform import Rotation
from tqdm import tqdm

from limo_py.kitti import IMAGE_DIR, LABEL_DIR, LIDAR_DIR, RIGHT_IMAGE_DIR, Calibration, write_calibration, write_poses
from limo_py.synth import effects
from limo_py.synth.difficulty import CLEAN, Difficulty
from limo_py.synth.presets import PRESETS, ScenePreset
from limo_py.synth.render import KITTI_BASELINE_M, RaycastFrame, SensorRig, column_times, render_radiance, sweep_lidar
from limo_py.synth.world import World

FRAME_RATE_HZ = 10.0
#: The side file with what the sequence's files do not say: the true calibration and timing, and the knobs.
TRUTH_FILE = "truth.json"
#: Instants of the exposure averaged for the motion blur.
BLUR_SAMPLES = 5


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
    knobs: dict[str, object] | None = None,
) -> Path:
    """
    Render a synthetic sequence and write it as ``DATASET/sequences/NN`` plus ``DATASET/poses/NN.txt``. A sequence with
    any difficulty knob on also gets ``truth.json`` beside its ``calib.txt`` (the true calibration and lidar timing,
    and the knobs); a clean one is written by the original code path, byte for byte.

    :param dataset_dir: the dataset root
    :param preset: scene preset, one of ``PRESETS`` ("00" urban loop, "01" highway, "04" straight street; the hard
        "00h", "01h", "04h" and "05h" residential)
    :param frames: number of frames (10 Hz)
    :param seed: random seed; the same seed gives the same files
    :param sequence: sequence folder name (defaults to the preset name)
    :param rig: the sensor rig (defaults to KITTI's at full resolution)
    :param stereo: also render camera 1 into ``image_1``
    :param progress: show a progress bar
    :param knobs: difficulty knobs to change from the preset's (``Difficulty``'s field names)
    :return: the sequence folder
    """
    if preset not in PRESETS:
        raise ValueError(f"{preset=} is not a preset; choose one of {', '.join(sorted(PRESETS))}")
    if frames < 2:
        raise ValueError(f"{frames=} must be >= 2")
    rig = rig or SensorRig()
    scene = PRESETS[preset]
    if knobs:
        scene = dataclasses.replace(scene, difficulty=scene.difficulty.replace(**knobs))
    duration = (frames - 1) / FRAME_RATE_HZ
    name = sequence or preset
    seq_dir = Path(dataset_dir) / "sequences" / name
    folders = [IMAGE_DIR, LIDAR_DIR, LABEL_DIR] + ([RIGHT_IMAGE_DIR] if stereo else [])
    for folder in folders:
        (seq_dir / folder).mkdir(parents=True, exist_ok=True)
    if scene.difficulty == CLEAN:
        poses = _write_clean_frames(seq_dir, scene, rig, seed=seed, frames=frames, stereo=stereo, progress=progress)
    else:
        world = World(scene, seed=seed, duration_s=duration)
        poses = _write_hard_frames(seq_dir, world, rig, seed=seed, frames=frames, stereo=stereo, progress=progress)
    (seq_dir / "times.txt").write_text("".join(f"{i / FRAME_RATE_HZ:e}\n" for i in range(frames)))
    write_calibration(seq_dir / "calib.txt", rig_calibration(rig))
    first_inverse = np.linalg.inv(poses[0])
    write_poses(Path(dataset_dir) / "poses" / f"{name}.txt", np.array([first_inverse @ p for p in poses]))
    return seq_dir


def _write_clean_frames(
    seq_dir: Path, scene: ScenePreset, rig: SensorRig, *, seed: int, frames: int, stereo: bool, progress: bool
) -> list[np.ndarray]:
    """Render and write the frames of a clean sequence (the original presets'); :return: the camera-0 poses."""
    duration = (frames - 1) / FRAME_RATE_HZ
    world = World(scene, seed=seed, extent_m=scene.speed_mps * (1 + scene.speed_variation) * duration)
    right_offset = np.eye(4)
    right_offset[0, 3] = KITTI_BASELINE_M
    poses = []
    for index in tqdm(range(frames), desc=f"limo-synth {seq_dir.name}", unit="frame", disable=not progress):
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
    return poses


def lidar_mounting(rig: SensorRig, difficulty: Difficulty, seed: int) -> np.ndarray:
    """
    :param rig: the sensor rig (the nominal mounting, which ``calib.txt`` holds)
    :param difficulty: the calibration knobs
    :param seed: the sequence's seed
    :return: 4x4 true pose of the lidar in the body frame: the nominal one times an error of
        ``extrinsic_rotation_deg`` about a random axis and ``extrinsic_translation_m`` in a random direction
    """
    rng = np.random.default_rng([seed, 5])
    axis, direction = (v / np.linalg.norm(v) for v in rng.standard_normal((2, 3)))
    error = np.eye(4)
    error[:3, :3] = Rotation.from_rotvec(axis * np.radians(difficulty.extrinsic_rotation_deg)).as_matrix()
    error[:3, 3] = direction * difficulty.extrinsic_translation_m
    return rig.lidar_in_body @ error


def _write_hard_frames(
    seq_dir: Path, world: World, rig: SensorRig, *, seed: int, frames: int, stereo: bool, progress: bool
) -> list[np.ndarray]:
    """Render and write the frames of a sequence with difficulty knobs on, and its ``truth.json``; :return: the
    camera-0 poses in the world."""
    d = world.difficulty
    static = [RaycastFrame(world.static_mesh)]  # built once: the static world's BVH is most of the geometry
    lidar_in_body = lidar_mounting(rig, d, seed)
    exposure = effects.Exposure(auto=d.auto_exposure, variation=d.exposure_variation, rng=np.random.default_rng([seed, 4]))
    k = rig.camera_matrix
    width, height = rig.image_size
    vignette = effects.vignetting((height, width), k, d.vignetting)
    right_offset = np.eye(4)
    right_offset[0, 3] = KITTI_BASELINE_M
    blur_offsets = np.linspace(-0.5, 0.5, BLUR_SAMPLES) * d.exposure_time_s

    def traffic_at(time_s: float) -> RaycastFrame | None:
        traffic = world.traffic_at(time_s)
        return None if traffic is None else RaycastFrame(traffic)

    def expose(
        layers: list[RaycastFrame], camera_in_body: np.ndarray, time_s: float, rng: np.random.Generator, gain: float | None
    ) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
        """:return: the image, its clean labels, the exposure gain (the left camera's sets it) and the camera pose"""
        camera_pose = world.body_poses(np.array([time_s]))[0] @ camera_in_body
        radiance, label_image, depth = render_radiance(
            layers, camera_pose, rig, road_contrast=d.road_contrast, shadows=d.shadows
        )
        if d.exposure_time_s > 0:
            instants = world.body_poses(time_s + blur_offsets) @ camera_in_body
            radiance = effects.motion_blur(radiance, depth, k, np.linalg.inv(camera_pose) @ instants)
        radiance = radiance * vignette
        gain = exposure(time_s, float(radiance.mean())) if gain is None else gain
        value = effects.sensor_noise(radiance * gain * 255.0, read_noise=rig.image_noise, shot_noise=d.shot_noise, rng=rng)
        return np.clip(value, 0, 255).astype(np.uint8), label_image, gain, camera_pose

    poses = []
    for index in tqdm(range(frames), desc=f"limo-synth {seq_dir.name}", unit="frame", disable=not progress):
        time_s = index / FRAME_RATE_HZ
        left_rng, right_rng, lidar_rng, label_rng = (np.random.default_rng([seed, index, sensor]) for sensor in range(4))
        crowns = world.crowns_at(time_s)
        steady = static + ([RaycastFrame(crowns)] if crowns is not None else [])
        traffic = traffic_at(time_s)
        layers = steady + ([traffic] if traffic is not None else [])
        image, label_image, gain, camera_pose = expose(layers, rig.camera_in_body, time_s, left_rng, None)
        poses.append(camera_pose)
        label_image = effects.label_errors(
            label_image, boundary_px=d.label_boundary_px, mislabel_fraction=d.mislabel_fraction, rng=label_rng
        )
        cv2.imwrite(str(seq_dir / IMAGE_DIR / f"{index:06d}.png"), image)
        cv2.imwrite(str(seq_dir / LABEL_DIR / f"{index:06d}.png"), label_image)
        if stereo:
            right, _, _, _ = expose(layers, rig.camera_in_body @ right_offset, time_s, right_rng, gain)
            cv2.imwrite(str(seq_dir / RIGHT_IMAGE_DIR / f"{index:06d}.png"), right)
        times = column_times(time_s, rig, sweep=d.lidar_sweep, offset_s=d.lidar_time_offset_s)
        if d.lidar_time_offset_s:  # the crowns where they are at the middle of the sweep
            crowns = world.crowns_at(time_s + d.lidar_time_offset_s)
            steady = static + ([RaycastFrame(crowns)] if crowns is not None else [])
        scan = sweep_lidar(
            steady,
            traffic_at,
            world.body_poses(times) @ lidar_in_body,
            times,
            rig,
            lidar_rng,
            dropout=d.lidar_dropout,
            glass_dropout=d.glass_dropout,
            range_noise_per_m=d.range_noise_per_m,
        )
        scan.tofile(seq_dir / LIDAR_DIR / f"{index:06d}.bin")
    truth = {
        "preset": world.preset.name,
        "kind": world.preset.kind,
        "seed": seed,
        "velo_to_cam": (np.linalg.inv(rig.camera_in_body) @ lidar_in_body).tolist(),
        "velo_to_cam_in_calib_txt": rig.velo_to_cam.tolist(),
        "lidar_time_offset_s": d.lidar_time_offset_s,
        "lidar_column_time": "frame time + lidar_time_offset_s - atan2(y, x) / (2 pi) * 0.1 s"
        if d.lidar_sweep
        else "frame time + lidar_time_offset_s",
        "stops": [] if world.profile is None else [{"s_m": s, "duration_s": t} for s, t in world.profile.stops],
        "knobs_on": sorted(d.changed()),
        "difficulty": dataclasses.asdict(d),
    }
    (seq_dir / TRUTH_FILE).write_text(json.dumps(truth, indent=1) + "\n")
    return poses
