"""Rigid transforms as 6-vectors (rotation vector, translation), vectorised over many poses, and homogeneous points."""

from __future__ import annotations

import numpy as np


def homogeneous(points: np.ndarray) -> np.ndarray:
    """
    :param points: (N, d) points
    :return: (N, d + 1) float64 with a last column of ones (``np.c_[points, ones]`` without its indexing overhead,
        which showed in the per-frame profile)
    """
    out = np.ones((len(points), points.shape[1] + 1))
    out[:, :-1] = points
    return out


def rotation_matrices(rotvecs: np.ndarray) -> np.ndarray:
    """
    Rodrigues' formula for many rotation vectors at once.

    :param rotvecs: (N, 3) rotation vectors (axis times angle in radians)
    :return: (N, 3, 3) rotation matrices
    """
    rotvecs = np.atleast_2d(rotvecs)
    theta = np.linalg.norm(rotvecs, axis=1)
    small = theta < 1e-8
    safe = np.where(small, 1.0, theta)
    k = rotvecs / safe[:, None]
    kx = np.zeros((len(rotvecs), 3, 3))
    kx[:, 0, 1], kx[:, 0, 2], kx[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    kx[:, 1, 0], kx[:, 2, 0], kx[:, 2, 1] = k[:, 2], -k[:, 1], k[:, 0]
    sin = np.sin(theta)[:, None, None]
    one_minus_cos = (1.0 - np.cos(theta))[:, None, None]
    rotation = np.eye(3) + sin * kx + one_minus_cos * (kx @ kx)
    # Near zero angle the axis is undefined; R = I + [r]x to first order.
    rotation[small] = np.eye(3) + skews(rotvecs[small])
    return rotation


def skews(v: np.ndarray) -> np.ndarray:
    """
    :param v: (N, 3) vectors
    :return: (N, 3, 3) their cross-product matrices
    """
    out = np.zeros((len(v), 3, 3))
    out[:, 0, 1], out[:, 0, 2], out[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    out[:, 1, 0], out[:, 2, 0], out[:, 2, 1] = v[:, 2], -v[:, 1], v[:, 0]
    return out


def skew(v: np.ndarray) -> np.ndarray:
    """
    :param v: a 3-vector
    :return: its 3x3 cross-product matrix
    """
    return skews(np.asarray(v, dtype=np.float64)[None])[0]


def left_jacobians(rotvecs: np.ndarray) -> np.ndarray:
    """
    SO(3) left Jacobians J_l(r) = I + (1 - cos t) / t^2 [r]x + (t - sin t) / t^3 [r]x^2, so that
    d(R(r) y) / dr = -[R(r) y]x J_l(r).

    :param rotvecs: (N, 3) rotation vectors
    :return: (N, 3, 3) their left Jacobians
    """
    theta = np.linalg.norm(rotvecs, axis=1)
    small = theta < 1e-6
    t = np.where(small, 1.0, theta)
    a = np.where(small, 0.5, (1.0 - np.cos(t)) / t**2)
    b = np.where(small, 1.0 / 6.0, (t - np.sin(t)) / t**3)
    k = skews(rotvecs)
    return np.eye(3) + a[:, None, None] * k + b[:, None, None] * (k @ k)


def rotation_vector(rotation: np.ndarray) -> np.ndarray:
    """
    :param rotation: a 3x3 rotation matrix
    :return: its rotation vector
    """
    cos = np.clip((np.trace(rotation) - 1.0) / 2.0, -1.0, 1.0)
    theta = np.arccos(cos)
    axis = np.array([rotation[2, 1] - rotation[1, 2], rotation[0, 2] - rotation[2, 0], rotation[1, 0] - rotation[0, 1]])
    if theta < 1e-8:
        return axis / 2.0
    if np.pi - theta < 1e-6:
        # Near 180 degrees the antisymmetric part vanishes; take the axis from the symmetric part.
        _, vectors = np.linalg.eigh((rotation + np.eye(3)) / 2.0)
        return vectors[:, -1] * theta
    return axis * theta / (2.0 * np.sin(theta))


def pose_matrix(vector: np.ndarray) -> np.ndarray:
    """
    :param vector: (6,) rotation vector and translation
    :return: the 4x4 transform
    """
    pose = np.eye(4)
    pose[:3, :3] = rotation_matrices(np.asarray(vector[:3])[None])[0]
    pose[:3, 3] = vector[3:]
    return pose


def pose_vector(pose: np.ndarray) -> np.ndarray:
    """
    :param pose: a 4x4 transform
    :return: (6,) rotation vector and translation
    """
    return np.concatenate([rotation_vector(pose[:3, :3]), pose[:3, 3]])


def rotation_angle_deg(pose: np.ndarray) -> float:
    """
    :param pose: a 4x4 transform
    :return: the angle of its rotation in degrees
    """
    return float(np.degrees(np.arccos(np.clip((np.trace(pose[:3, :3]) - 1.0) / 2.0, -1.0, 1.0))))
