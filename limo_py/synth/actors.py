"""Pedestrians, bicycles and cyclists: boxes enough for a lidar and a label image (x forward, z up, feet at 0)."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from limo_py import labels
from limo_py.synth import mesh

#: (centre, size) of a 1.7 m person's legs, torso and head.
_PERSON_BOXES = (
    ((0.0, 0.1, 0.425), (0.14, 0.14, 0.85)),
    ((0.0, -0.1, 0.425), (0.14, 0.14, 0.85)),
    ((0.0, 0.0, 1.15), (0.25, 0.42, 0.6)),
    ((0.0, 0.0, 1.58), (0.2, 0.18, 0.24)),
)
#: (centre, size) of a bicycle's wheels, frame and handlebar.
_BICYCLE_BOXES = (
    ((0.5, 0.0, 0.33), (0.66, 0.04, 0.66)),
    ((-0.5, 0.0, 0.33), (0.66, 0.04, 0.66)),
    ((0.0, 0.0, 0.65), (1.0, 0.05, 0.12)),
    ((0.45, 0.0, 1.0), (0.05, 0.55, 0.05)),
)


@lru_cache(maxsize=8)
def _template(boxes: tuple, label: int) -> mesh.Mesh:
    parts = [mesh.box(center=np.array(c), size=s, yaw=0.0, label=label, kind=mesh.CLOTH, seed=0) for c, s in boxes]
    return mesh.concatenate(parts)


def _instance(template: mesh.Mesh, *, seed: int, scale: float = 1.0) -> mesh.Mesh:
    """The template scaled about its origin, with its own texture seed (a person or bicycle is a few boxes: copying a
    template is much cheaper than building them)."""
    return mesh.Mesh(
        vertices=template.vertices * scale,
        triangles=template.triangles,
        label=template.label,
        kind=template.kind,
        seed=np.full(template.n_triangles, seed, np.int64),
        origin=template.origin * scale,
        axes=template.axes,
        param=template.param,
    )


def person_mesh(*, seed: int, rng: np.random.Generator, label: int = labels.PERSON) -> mesh.Mesh:
    """
    :param seed: texture seed (the clothes' colour)
    :param rng: random generator for the height (1.55-1.9 m)
    :param label: PERSON, or RIDER for a cyclist
    :return: legs, torso and head, standing on the origin
    """
    return _instance(_template(_PERSON_BOXES, label), seed=seed, scale=rng.uniform(1.55, 1.9) / 1.7)


def bicycle_mesh(*, seed: int) -> mesh.Mesh:
    """
    :param seed: texture seed (the frame's colour)
    :return: two wheels, a frame and a handlebar, 1.7 m long, standing on the origin
    """
    return _instance(_template(_BICYCLE_BOXES, labels.BICYCLE), seed=seed)


def cyclist_mesh(*, seed: int, rng: np.random.Generator) -> mesh.Mesh:
    """
    :param seed: texture seed
    :param rng: random generator for the rider's height
    :return: a bicycle and its rider (labelled RIDER, as in Cityscapes), sitting 0.3 m up
    """
    rider = person_mesh(seed=seed + 1, rng=rng, label=labels.RIDER)
    return mesh.concatenate([bicycle_mesh(seed=seed), rider.transformed(np.eye(3), np.array([-0.1, 0.0, 0.3]))])
