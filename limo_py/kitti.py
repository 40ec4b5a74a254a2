"""
Reading and writing the KITTI odometry layout::

    DATASET/sequences/NN/image_0/000000.png ...   grey left camera (camera 0)
    DATASET/sequences/NN/image_1/000000.png ...   grey right camera (optional, LIMO is monocular)
    DATASET/sequences/NN/velodyne/000000.bin ...  float32 x, y, z, reflectance in the lidar frame
    DATASET/sequences/NN/labels_0/000000.png ...  optional per-pixel semantic labels of image_0 (labels.py ids)
    DATASET/sequences/NN/calib.txt                 P0..P3 (3x4 projections) and Tr (lidar to camera 0)
    DATASET/sequences/NN/times.txt                 one timestamp in seconds per frame
    DATASET/poses/NN.txt                           optional ground truth, camera 0 to world, 12 floats a line

Every problem with the files raises :class:`KittiFormatError`, whose message names the file and the fix.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

IMAGE_DIR = "image_0"
RIGHT_IMAGE_DIR = "image_1"
LIDAR_DIR = "velodyne"
LABEL_DIR = "labels_0"
_FRAME_NAME = re.compile(r"^(\d{6})\.(png|bin)$")


class KittiFormatError(ValueError):
    """A KITTI file or folder is missing or malformed; the message names the file."""


@dataclass(frozen=True, kw_only=True)
class Calibration:
    """
    Camera 0 intrinsics and the lidar-to-camera transform of one sequence.

    :param projections: the 3x4 projection matrices by name (``P0``..``P3``)
    :param velo_to_cam: 4x4 transform from the lidar frame to the camera 0 frame (KITTI's ``Tr``)
    """

    projections: dict[str, np.ndarray]
    velo_to_cam: np.ndarray

    @property
    def camera_matrix(self) -> np.ndarray:
        """:return: the 3x3 intrinsic matrix K of camera 0"""
        return self.projections["P0"][:, :3].copy()

    @property
    def baseline_m(self) -> float | None:
        """:return: the stereo baseline between camera 0 and camera 1 in metres, if P1 is given"""
        if "P1" not in self.projections:
            return None
        p1 = self.projections["P1"]
        return float(-p1[0, 3] / p1[0, 0])


def read_calibration(path: str | os.PathLike) -> Calibration:
    """
    Parse a KITTI odometry ``calib.txt``.

    :param path: the file
    :return: the calibration
    :raises KittiFormatError: when the file is missing, a line is malformed, or P0 or Tr is absent
    """
    path = Path(path)
    if not path.is_file():
        raise KittiFormatError(f"{path}: calibration file not found; every sequence folder needs a calib.txt")
    matrices: dict[str, np.ndarray] = {}
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        key, sep, values = line.partition(":")
        if not sep:
            raise KittiFormatError(f"{path}:{number}: expected 'NAME: 12 numbers', got {line.strip()[:60]!r}")
        try:
            numbers = np.array([float(v) for v in values.split()], dtype=np.float64)
        except ValueError:
            raise KittiFormatError(f"{path}:{number}: {key.strip()} holds a value that is not a number") from None
        if numbers.size != 12:
            raise KittiFormatError(f"{path}:{number}: {key.strip()} needs 12 numbers (a 3x4 matrix), got {numbers.size}")
        if not np.all(np.isfinite(numbers)):
            raise KittiFormatError(f"{path}:{number}: {key.strip()} holds NaN or infinite values; every number must be finite")
        matrices[key.strip()] = numbers.reshape(3, 4)
    for required in ("P0", "Tr"):
        if required not in matrices:
            raise KittiFormatError(f"{path}: no '{required}:' line; KITTI calib.txt lists P0, P1, P2, P3 and Tr")
    k = matrices["P0"][:, :3]
    if k[0, 0] <= 0 or k[1, 1] <= 0:
        raise KittiFormatError(f"{path}: P0 has non-positive focal lengths fx={k[0, 0]}, fy={k[1, 1]}")
    velo_to_cam = np.eye(4)
    velo_to_cam[:3] = matrices.pop("Tr")
    if not np.allclose(velo_to_cam[:3, :3] @ velo_to_cam[:3, :3].T, np.eye(3), atol=1e-3):
        raise KittiFormatError(f"{path}: the rotation part of Tr is not orthonormal")
    return Calibration(projections=matrices, velo_to_cam=velo_to_cam)


def write_calibration(path: str | os.PathLike, calibration: Calibration) -> None:
    """
    Write ``calib.txt`` in KITTI's format (``P0:`` .. ``P3:`` then ``Tr:``, 12 numbers each).

    :param path: the file
    :param calibration: what to write
    """
    lines = [f"{name}: {_format_row(matrix.ravel())}" for name, matrix in sorted(calibration.projections.items())]
    lines.append(f"Tr: {_format_row(calibration.velo_to_cam[:3].ravel())}")
    Path(path).write_text("\n".join(lines) + "\n")


def read_poses(path: str | os.PathLike) -> np.ndarray:
    """
    Read a KITTI poses file (12 floats a line, the row-major 3x4 camera-to-world matrix).

    :param path: the file
    :return: an (N, 4, 4) array of poses
    :raises KittiFormatError: when the file is missing or empty, or a line has not 12 finite numbers
    """
    path = Path(path)
    if not path.is_file():
        raise KittiFormatError(f"{path}: poses file not found")
    rows = []
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        try:
            values = [float(v) for v in line.split()]
        except ValueError:
            raise KittiFormatError(f"{path}:{number}: a value is not a number") from None
        if len(values) != 12:
            raise KittiFormatError(f"{path}:{number}: expected 12 numbers per pose (a 3x4 matrix), got {len(values)}")
        if not np.all(np.isfinite(values)):
            raise KittiFormatError(f"{path}:{number}: the pose holds NaN or infinite values; every number must be finite")
        rows.append(values)
    if not rows:
        raise KittiFormatError(f"{path}: the poses file is empty")
    poses = np.tile(np.eye(4), (len(rows), 1, 1))
    poses[:, :3, :] = np.asarray(rows).reshape(-1, 3, 4)
    return poses


def write_poses(path: str | os.PathLike, poses: np.ndarray) -> None:
    """
    Write poses in KITTI's format, one row-major 3x4 matrix per line.

    :param path: the file (its folder is created)
    :param poses: (N, 4, 4) or (N, 3, 4) camera-to-world poses
    """
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] not in ((4, 4), (3, 4)):
        raise ValueError(f"poses.shape={poses.shape} must be (N, 4, 4) or (N, 3, 4)")
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text("".join(_format_row(p[:3].ravel()) + "\n" for p in poses))


def _format_row(values: np.ndarray) -> str:
    return " ".join(f"{v:.12e}" for v in values)


class KittiSequence:
    """
    One sequence of the KITTI odometry layout. The folder structure is checked when it is opened; images and
    scans are read (and checked) on access.

    :param sequence_dir: the ``sequences/NN`` folder
    :param poses_path: the ground-truth poses file; by default ``../../poses/NN.txt`` when it exists
    :param label_dir: the per-pixel label folder; by default ``labels_0`` inside the sequence when it exists
    :param poses_optional: a poses file that is malformed or does not have one pose per frame is left out (``poses``
        is None) and the problem kept in ``poses_warning``, instead of raising: for a user who does not need the
        ground truth, such as ``limo-run``
    """

    def __init__(
        self,
        sequence_dir: str | os.PathLike,
        *,
        poses_path: str | os.PathLike | None = None,
        label_dir: str | os.PathLike | None = None,
        poses_optional: bool = False,
    ) -> None:
        self.sequence_dir = Path(sequence_dir)
        if not self.sequence_dir.is_dir():
            raise KittiFormatError(f"{self.sequence_dir}: sequence folder not found (expected DATASET/sequences/NN)")
        self.name = self.sequence_dir.name
        self.calibration = read_calibration(self.sequence_dir / "calib.txt")
        self.times = self._read_times(self.sequence_dir / "times.txt")
        n = len(self.times)
        self.image_paths = self._frame_files(self.sequence_dir / IMAGE_DIR, ".png", n)
        self.lidar_paths = self._frame_files(self.sequence_dir / LIDAR_DIR, ".bin", n)
        label_path = Path(label_dir) if label_dir is not None else self.sequence_dir / LABEL_DIR
        if label_dir is not None and not label_path.is_dir():
            raise KittiFormatError(f"{label_path}: label folder not found")
        self.label_paths = self._frame_files(label_path, ".png", n) if label_path.is_dir() else None
        default_poses = self.sequence_dir.parent.parent / "poses" / f"{self.name}.txt"
        self.poses_path = Path(poses_path) if poses_path is not None else (default_poses if default_poses.is_file() else None)
        self._poses: np.ndarray | None = None
        #: why the poses file was left out (with ``poses_optional``), or None
        self.poses_warning: str | None = None
        if self.poses_path is not None:
            try:
                self._poses = read_poses(self.poses_path)
                if len(self._poses) != n:
                    raise KittiFormatError(
                        f"{self.poses_path}: {len(self._poses)} poses but {n} frames in {self.sequence_dir / 'times.txt'}; "
                        "the poses file needs one line per frame"
                    )
            except KittiFormatError as error:
                if not poses_optional:
                    raise
                self._poses, self.poses_warning = None, str(error)
        first = self.read_image(0)
        self.image_size = (first.shape[1], first.shape[0])

    def __len__(self) -> int:
        return len(self.times)

    @property
    def poses(self) -> np.ndarray | None:
        """:return: (N, 4, 4) ground-truth camera-0-to-world poses, or None without a poses file"""
        return None if self._poses is None else self._poses.copy()

    @property
    def has_labels(self) -> bool:
        """:return: whether per-pixel semantic labels are available"""
        return self.label_paths is not None

    def read_image(self, index: int) -> np.ndarray:
        """
        :param index: frame number
        :return: the grey camera 0 image as a (H, W) uint8 array
        """
        path = self.image_paths[index]
        image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if image is None:
            raise KittiFormatError(f"{path}: cannot decode the image (corrupt or not a PNG); re-export the frame")
        if index > 0 and (image.shape[1], image.shape[0]) != self.image_size:
            raise KittiFormatError(
                f"{path}: image size {image.shape[1]}x{image.shape[0]} differs from frame 0's {self.image_size}"
            )
        return image

    def read_labels(self, index: int) -> np.ndarray | None:
        """
        :param index: frame number
        :return: the (H, W) uint8 label image, or None when the sequence has no labels
        """
        if self.label_paths is None:
            return None
        path = self.label_paths[index]
        label_image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if label_image is None or label_image.ndim != 2:
            raise KittiFormatError(f"{path}: cannot decode the label image (expected a single-channel PNG)")
        if (label_image.shape[1], label_image.shape[0]) != self.image_size:
            raise KittiFormatError(
                f"{path}: label size {label_image.shape[1]}x{label_image.shape[0]} differs from the images' {self.image_size}"
            )
        return label_image

    def read_lidar(self, index: int) -> np.ndarray:
        """
        :param index: frame number
        :return: an (M, 4) float32 array of x, y, z, reflectance in the lidar frame
        """
        path = self.lidar_paths[index]
        size = path.stat().st_size
        if size == 0 or size % 16 != 0:
            raise KittiFormatError(f"{path}: {size} bytes is not a whole number of float32 (x, y, z, reflectance) points")
        points = np.fromfile(path, dtype=np.float32).reshape(-1, 4)
        if not np.all(np.isfinite(points)):
            raise KittiFormatError(f"{path}: the scan holds NaN or infinite values")
        return points

    @staticmethod
    def _read_times(path: Path) -> np.ndarray:
        if not path.is_file():
            raise KittiFormatError(f"{path}: timestamps file not found; every sequence folder needs a times.txt")
        try:
            times = np.array([float(v) for v in path.read_text().split()], dtype=np.float64)
        except ValueError:
            raise KittiFormatError(f"{path}: a timestamp is not a number") from None
        if times.size < 2:
            raise KittiFormatError(f"{path}: needs at least two timestamps, got {times.size}")
        if np.any(np.diff(times) <= 0):
            raise KittiFormatError(f"{path}: timestamps must increase strictly")
        return times

    @staticmethod
    def _frame_files(folder: Path, suffix: str, count: int) -> list[Path]:
        if not folder.is_dir():
            raise KittiFormatError(f"{folder}: folder not found; the KITTI layout needs it")
        numbers = sorted(int(m.group(1)) for m in map(_FRAME_NAME.match, os.listdir(folder)) if m and m.group(2) == suffix[1:])
        if numbers != list(range(len(numbers))):
            missing = sorted(set(range(max(numbers, default=-1) + 1)) - set(numbers))
            raise KittiFormatError(
                f"{folder / f'{missing[0]:06d}{suffix}'}: frame missing; frames must be numbered 000000, 000001, ..."
            )
        if len(numbers) != count:
            raise KittiFormatError(
                f"{folder}: {len(numbers)} frames but times.txt lists {count}; every folder needs one file per timestamp"
            )
        return [folder / f"{i:06d}{suffix}" for i in range(count)]


def resolve_sequence_dir(path: str | os.PathLike) -> Path:
    """
    Accept either a sequence folder (``DATASET/sequences/NN``) or the shorthand ``DATASET/NN``.

    :param path: the path given by the user
    :return: the sequence folder
    :raises KittiFormatError: when neither exists
    """
    path = Path(path)
    if (path / "calib.txt").is_file() or (path / IMAGE_DIR).is_dir():
        return path
    nested = path.parent / "sequences" / path.name
    if nested.is_dir():
        return nested
    raise KittiFormatError(f"{path}: no KITTI sequence here or at {nested}; pass DATASET/sequences/NN (or DATASET/NN)")
