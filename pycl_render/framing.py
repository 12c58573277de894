"""The bounds of a scene's objects, and a camera fitted to them (camera.fit).

A fitted camera keeps its viewing direction (look_at - position), `up` and
`fov`: look_at moves to the centre of the bounds of every object but
planes (which have none), and position backs away along the viewing
direction until the bounds' bounding sphere fits the narrower of the
vertical and horizontal fields of view (docs/scene-format.md, "Camera").
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

# A hint that a mesh was written Z-up: z its longest extent, at least this many times
# its y extent (a figure standing on the xy plane looks lying down in Y-up).
Z_UP_RATIO = 1.5


def object_bounds(obj) -> tuple[np.ndarray, np.ndarray] | None:
    """(lo, hi) of a scene object (scene.py's types, told apart by their
    fields: this module is imported by scene.py), None for a plane."""
    if hasattr(obj, "corners"):  # a mesh
        flat = obj.corners.reshape(-1, 3)
        return flat.min(axis=0), flat.max(axis=0)
    if hasattr(obj, "radius"):  # a sphere
        c = np.asarray(obj.center, dtype=np.float64)
        return c - obj.radius, c + obj.radius
    if hasattr(obj, "vertices"):  # a triangle
        v = np.asarray(obj.vertices, dtype=np.float64)
        return v.min(axis=0), v.max(axis=0)
    return None


def scene_bounds(objects) -> tuple[np.ndarray, np.ndarray] | None:
    """(lo, hi) over every bounded object, None when there is none."""
    boxes = [b for b in map(object_bounds, objects) if b is not None]
    if not boxes:
        return None
    return np.min([b[0] for b in boxes], axis=0), np.max([b[1] for b in boxes], axis=0)


def fit_camera(camera, bounds: tuple[np.ndarray, np.ndarray], width: int,
               height: int):
    """`camera` moved so that `bounds` fill its view (see the module)."""
    lo, hi = bounds
    centre = (lo + hi) / 2
    radius = float(np.linalg.norm(hi - lo)) / 2
    direction = np.subtract(camera.look_at, camera.position, dtype=np.float64)
    direction /= np.linalg.norm(direction)
    half_v = math.radians(camera.fov) / 2
    half_h = math.atan(math.tan(half_v) * width / height)
    distance = radius / math.sin(min(half_v, half_h))
    position = centre - direction * distance
    return dataclasses.replace(camera, position=tuple(map(float, position)),
                               look_at=tuple(map(float, centre)))


def looks_z_up(lo: np.ndarray, hi: np.ndarray) -> bool:
    """Whether a model's bounds suggest it was written with z up: its longest
    extent along z, and much longer than along y (a conservative hint: a
    model as wide as it is tall says nothing)."""
    extent = hi - lo
    return bool(extent[2] >= Z_UP_RATIO * extent[1] and extent[2] >= extent[0] and
                extent[2] > 0)
