"""Triangle meshes that carry, per triangle, what the renderer needs: semantic label, texture and its frame."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Texture kinds (see textures.py).
ASPHALT, SIDEWALK_TILES, GRASS, FACADE, FOLIAGE, BARK, CAR_BODY, CAR_GLASS, STRIPES, CLOTH = range(10)


@dataclass(kw_only=True)
class Mesh:
    """
    A triangle soup with per-triangle attributes.

    :param vertices: (V, 3) vertex positions
    :param triangles: (T, 3) vertex indices
    :param label: (T,) semantic label id per triangle
    :param kind: (T,) texture kind per triangle
    :param seed: (T,) texture seed per triangle (one per object, so neighbouring objects differ)
    :param origin: (T, 3) origin of the texture frame
    :param axes: (T, 3, 3) texture frame axes as rows (u, v, w); texture coordinates are ``axes @ (p - origin)``
    :param param: (T, 3) texture parameters (road: along-track offset, lane width, half width)
    """

    vertices: np.ndarray
    triangles: np.ndarray
    label: np.ndarray
    kind: np.ndarray
    seed: np.ndarray
    origin: np.ndarray
    axes: np.ndarray
    param: np.ndarray

    @property
    def n_triangles(self) -> int:
        return len(self.triangles)

    def transformed(self, rotation: np.ndarray, translation: np.ndarray) -> Mesh:
        """
        :param rotation: 3x3 rotation applied to the mesh
        :param translation: translation applied after the rotation
        :return: the moved mesh, texture frames moved with it (textures stick to the object)
        """
        return Mesh(
            vertices=self.vertices @ rotation.T + translation,
            triangles=self.triangles,
            label=self.label,
            kind=self.kind,
            seed=self.seed,
            origin=self.origin @ rotation.T + translation,
            axes=self.axes @ rotation.T,
            param=self.param,
        )


def concatenate(meshes: list[Mesh]) -> Mesh:
    """
    :param meshes: meshes to merge
    :return: one mesh holding all triangles, in order
    """
    offsets = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
    return Mesh(
        vertices=np.concatenate([m.vertices for m in meshes]).astype(np.float64),
        triangles=np.concatenate([m.triangles + o for m, o in zip(meshes, offsets)]).astype(np.int64),
        label=np.concatenate([m.label for m in meshes]),
        kind=np.concatenate([m.kind for m in meshes]),
        seed=np.concatenate([m.seed for m in meshes]),
        origin=np.concatenate([m.origin for m in meshes]),
        axes=np.concatenate([m.axes for m in meshes]),
        param=np.concatenate([m.param for m in meshes]),
    )


def uniform_attributes(n: int, label: int, kind: int, seed: int, origin: np.ndarray, axes: np.ndarray, param=(0.0, 0.0, 0.0)):
    return dict(
        label=np.full(n, label, np.uint8),
        kind=np.full(n, kind, np.uint8),
        seed=np.full(n, seed, np.int64),
        origin=np.tile(np.asarray(origin, np.float64), (n, 1)),
        axes=np.tile(np.asarray(axes, np.float64), (n, 1, 1)),
        param=np.tile(np.asarray(param, np.float64), (n, 1)),
    )


def box(
    *,
    center: np.ndarray,
    size: tuple[float, float, float],
    yaw: float,
    label: int,
    kind: int,
    seed: int,
    top_kind: int | None = None,
) -> Mesh:
    """
    An axis-aligned box (before yaw) standing on ``center[2] - size[2] / 2``. Each face has its own texture
    frame: u along the face horizontally, v up (or the second horizontal axis on top and bottom), w out.

    :param center: box centre in the world
    :param size: extent along its local x (length), y (width) and z (height)
    :param yaw: rotation about the world z axis
    :param label: semantic label
    :param kind: texture kind of the side faces
    :param seed: texture seed
    :param top_kind: texture kind of the top face (defaults to ``kind``)
    :return: the mesh (6 faces, 12 triangles)
    """
    c, s = np.cos(yaw), np.sin(yaw)
    rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    half = np.asarray(size, np.float64) / 2.0
    ex, ey, ez = np.eye(3)
    # (normal, u axis, v axis) per face in the box frame; u x v = normal so triangles face outwards.
    faces = [(ex, ey, ez), (-ex, -ey, ez), (ey, -ex, ez), (-ey, ex, ez), (ez, ex, ey), (-ez, -ex, ey)]
    vertices, origins, frames, kinds = [], [], [], []
    for normal, u_axis, v_axis in faces:
        face_center = normal * half
        hu, hv = np.abs(u_axis @ half), np.abs(v_axis @ half)
        corners = np.array([face_center + a * hu * u_axis + b * hv * v_axis for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
        world = corners @ rotation.T + center
        vertices.append(world)
        origins += [world[0], world[0]]
        frames += [np.stack([rotation @ u_axis, rotation @ v_axis, rotation @ normal])] * 2
        kinds += [top_kind if (top_kind is not None and normal[2] > 0.5) else kind] * 2
    # Two triangles per face, built directly: a box is the most common mesh, and six meshes concatenated cost 10x.
    return Mesh(
        vertices=np.concatenate(vertices),
        triangles=(np.array([[0, 1, 2], [0, 2, 3]])[None] + 4 * np.arange(6)[:, None, None]).reshape(-1, 3),
        label=np.full(12, label, np.uint8),
        kind=np.array(kinds, np.uint8),
        seed=np.full(12, seed, np.int64),
        origin=np.array(origins),
        axes=np.array(frames),
        param=np.zeros((12, 3)),
    )


def blob(*, center: np.ndarray, radius: float, label: int, kind: int, seed: int, rng: np.random.Generator) -> Mesh:
    """
    A lumpy sphere (a tree crown or a bush); its texture frame is the world axes at its centre, so 3D textures
    move with it.

    :param center: centre
    :param radius: mean radius
    :param label: semantic label
    :param kind: texture kind
    :param seed: texture seed
    :param rng: random generator for the lumps
    :return: the mesh
    """
    # Icosahedron subdivided once: 80 faces, enough silhouette detail for lidar and camera.
    t = (1.0 + 5.0**0.5) / 2.0
    verts = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t), (0, 1, -t)]
    verts += [(t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    faces = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4), (11, 10, 2), (10, 7, 6)]
    faces += [(7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10)]
    faces += [(8, 6, 7), (9, 8, 1)]
    vertices = [np.asarray(v, np.float64) / np.linalg.norm(v) for v in verts]
    midpoint: dict[tuple[int, int], int] = {}

    def middle(a: int, b: int) -> int:
        key = (min(a, b), max(a, b))
        if key not in midpoint:
            m = vertices[a] + vertices[b]
            vertices.append(m / np.linalg.norm(m))
            midpoint[key] = len(vertices) - 1
        return midpoint[key]

    subdivided = []
    for a, b, c in faces:
        ab, bc, ca = middle(a, b), middle(b, c), middle(c, a)
        subdivided += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
    unit = np.asarray(vertices)
    lumps = 1.0 + 0.18 * rng.standard_normal(len(unit))
    world = unit * (radius * lumps)[:, None] * np.array([1.0, 1.0, 0.8]) + center
    tris = np.asarray(subdivided, np.int64)
    return Mesh(vertices=world, triangles=tris, **uniform_attributes(len(tris), label, kind, seed, center, np.eye(3)))
