"""Moving objects: dynamic regions grouped into objects, and each judged parked or moving by its edge features."""

from __future__ import annotations

import numpy as np
import pytest

from limo_py import labels
from limo_py.config import LimoConfig
from limo_py.moving_objects import moving_object_ids, object_map, touching_object


def two_cars() -> np.ndarray:
    image = np.full((60, 100), labels.ROAD, dtype=np.uint8)
    image[10:30, 10:30] = labels.CAR
    image[35:50, 60:90] = labels.TRUCK  # another dynamic class: an object of its own
    image[0:5, 0:100] = labels.BUILDING
    return image


def test_object_map_numbers_each_connected_dynamic_region() -> None:
    objects = object_map(two_cars(), labels.DYNAMIC_LABELS)
    assert set(np.unique(objects)) == {0, 1, 2}
    assert np.all(objects[10:30, 10:30] == objects[20, 20]) and np.all(objects[35:50, 60:90] == objects[40, 70])
    assert objects[20, 20] != objects[40, 70]
    assert np.all(objects[two_cars() == labels.ROAD] == 0)


def test_touching_object_sees_an_object_only_inside_the_window() -> None:
    objects = object_map(two_cars(), labels.DYNAMIC_LABELS)
    car, truck = objects[20, 20], objects[40, 70]
    points = np.array([[20.0, 20.0], [34.0, 20.0], [36.0, 20.0], [55.0, 42.0], [5.0, 55.0], [99.0, 59.0]])
    # 34 is 4 px right of the car's last column (29), inside a half window of 5; 36 is 6 px away, outside.
    assert touching_object(objects, points, half_window=5).tolist() == [car, car, 0, truck, 0, 0]
    assert touching_object(objects, points, half_window=0).tolist() == [car, 0, 0, 0, 0, 0]
    assert touching_object(objects, np.zeros((0, 2)), half_window=5).shape == (0,)


def test_an_object_is_moving_when_its_edge_features_disagree_with_the_ego_motion() -> None:
    ids = np.array([0, 0, 1, 1, 1, 2, 2, 2, 2, 3, 3, 4, 4, 4])
    residuals = np.array([0.3, 9.0, 0.4, 0.8, 7.0, 6.0, 5.0, 0.2, 8.0, 0.1, 0.2, 0.5, np.nan, np.nan])
    # 1: median 0.8, parked despite one outlier. 2: median 5.5, moving. 3 and 4: fewer than 3 residuals, so unjudged,
    # which counts as moving (a feature without depth or a new feature says nothing). 0 is no object.
    assert moving_object_ids(ids, residuals, threshold_px=2.0, min_features=3) == {2, 3, 4}
    assert moving_object_ids(ids, residuals, threshold_px=6.0, min_features=1) == set()
    assert moving_object_ids(np.zeros(3, int), np.ones(3), threshold_px=2.0, min_features=1) == set()


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"moving_object_window_px": -1}, "semantics.moving_object_window_px=-1 must be an integer >= 0"),
        ({"moving_object_px": 0.0}, "semantics.moving_object_px=0.0 must be > 0"),
        ({"moving_object_min_features": 0}, "semantics.moving_object_min_features=0 must be an integer >= 1"),
    ],
)
def test_moving_object_parameters_are_validated(changes: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        LimoConfig().replace(**changes)
