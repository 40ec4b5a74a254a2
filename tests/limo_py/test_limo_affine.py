"""The affine refinement of KLT tracks recovers a stretching window's centre (the translation-only KLT is biased)."""

import cv2
import numpy as np

from limo_py.features import affine_refine


def _stretched_pair(stretch: float, shift: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    texture = cv2.GaussianBlur(rng.standard_normal((240, 320)).astype(np.float32), (0, 0), 1.5)
    first = np.clip(128 + 600 * texture, 0, 255).astype(np.uint8)
    centre = np.array([160.0, 120.0])
    # The second image: the first stretched vertically about `centre` (pixel y' = c + s (y - c)) and shifted.
    warp = np.array([[1.0, 0.0, shift[0]], [0.0, stretch, (1.0 - stretch) * centre[1] + shift[1]]])
    second = cv2.warpAffine(first, warp, (320, 240), flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)
    points = np.stack(np.meshgrid(np.arange(130.0, 191.0, 10.0), np.arange(100.0, 141.0, 10.0)), axis=-1).reshape(-1, 2)
    truth = (warp[:, :2] @ points.T).T + warp[:, 2]
    return first, second, points, truth


def test_affine_refinement_removes_the_stretch_bias():
    first, second, points, truth = _stretched_pair(1.12, np.array([2.3, 4.1]))
    klt, status, _ = cv2.calcOpticalFlowPyrLK(
        first,
        second,
        points.astype(np.float32),
        truth.astype(np.float32).reshape(-1, 1, 2).copy(),
        winSize=(11, 11),
        maxLevel=2,
        flags=cv2.OPTFLOW_USE_INITIAL_FLOW,
    )
    klt = klt.reshape(-1, 2).astype(np.float64)
    refined = affine_refine(first, second, points, klt, half_window=5, iterations=6)
    assert np.all(status == 1)
    assert np.median(np.linalg.norm(refined - truth, axis=1)) < 0.5 * np.median(np.linalg.norm(klt - truth, axis=1))
    assert np.median(np.linalg.norm(refined - truth, axis=1)) < 0.1


def test_zero_iterations_keep_the_klt_positions():
    first, second, points, truth = _stretched_pair(1.0, np.array([1.0, 0.0]))
    assert np.array_equal(affine_refine(first, second, points, truth, half_window=5, iterations=0), truth)
