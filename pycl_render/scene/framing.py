"""The bounds of a scene's objects, and a camera fitted to them (camera.fit).

A fitted camera keeps its viewing direction (look_at - position), `up` and
`fov`: look_at moves to the centre of the bounds of every object but
planes (which have none), and position backs away along the viewing
direction until the eight corners of the bounds project inside the frame,
less `fit_margin` of each half-width and half-height (docs/scene-format.md,
"Camera and pixels"). Fitting the corners, not the bounds' bounding sphere,
lets a model fill the frame.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np

from ..geometry import unit_vectors

DEFAULT_FIT_MARGIN = 0.05
MAX_FIT_MARGIN = 0.45  # beyond it the frame left to the model is a sliver


def object_bounds(obj) -> tuple[np.ndarray, np.ndarray] | None:
    """(lo, hi) of a scene object (model.py's types, told apart by their
    fields: sections.py imports this module), None for a plane."""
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
               height: int, margin: float = DEFAULT_FIT_MARGIN):
    """`camera` moved so that `bounds` fill its view (see the module)."""
    lo, hi = (np.asarray(b, dtype=np.float64) for b in bounds)
    centre = (lo + hi) / 2
    forward = unit_vectors(np.subtract(camera.look_at, camera.position, dtype=np.float64))
    right = unit_vectors(np.cross(forward, unit_vectors(camera.up)))
    up = np.cross(right, forward)
    tan_v = math.tan(math.radians(camera.fov) / 2) * (1 - margin)
    tan_h = tan_v * width / height
    # Each corner, relative to the centre, in the camera's frame: it is in
    # view from distance D when |x| <= tan_h (D + z) and |y| <= tan_v (D + z).
    corners = np.array(list(itertools.product(*zip(lo, hi, strict=True)))) - centre
    x, y, z = corners @ right, corners @ up, corners @ forward
    with np.errstate(over="ignore", invalid="ignore"):  # a tiny fov: the caller checks
        distance = float(np.max(np.maximum(np.abs(x) / tan_h, np.abs(y) / tan_v) - z))
        # A box seen edge-on could put a corner on the eye: keep every corner
        # in front of it, by a sliver of the box's size.
        size = float(np.max(hi - lo))
        distance = max(distance, float(np.max(-z)) + 1e-3 * size, 1e-3 * size)
        position = centre - forward * distance
    return dataclasses.replace(camera, position=tuple(map(float, position)),
                               look_at=tuple(map(float, centre)))
