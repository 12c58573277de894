"""The bounds of a scene's objects, and a camera fitted to them (camera.fit).

A fitted camera keeps its viewing direction (look_at - position), `up` and
`fov`: look_at moves to the centre of the bounds of every object but
planes (which have none), and position backs away along the viewing
direction until the geometry projects inside the frame, less
`fit_margin` of each half-width and half-height (docs/scene-format.md,
"Camera and pixels"): every vertex of the meshes and triangles, and each
sphere's silhouette. The outermost point touches the margin, so a model
fills the frame (the corners of its bounds left a sphere at 72 % of the
height where the margin promised 90 %).
"""

from __future__ import annotations

import dataclasses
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


def fit_camera(camera, objects, width: int, height: int, margin: float = DEFAULT_FIT_MARGIN):
    """`camera` moved so that the bounded `objects` fill its view (see the
    module); at least one must be bounded (scene_bounds is not None)."""
    lo, hi = scene_bounds(objects)
    centre = (lo + hi) / 2
    forward = unit_vectors(np.subtract(camera.look_at, camera.position, dtype=np.float64))
    right = unit_vectors(np.cross(forward, unit_vectors(camera.up)))
    up = np.cross(right, forward)
    tan_v = math.tan(math.radians(camera.fov) / 2) * (1 - margin)
    tan_h = tan_v * width / height
    basis = np.stack([right, up, forward], axis=1)
    with np.errstate(over="ignore", invalid="ignore"):  # a tiny fov: the caller checks
        # A point (x, y, z) relative to the centre, in the camera's frame, is
        # in view from distance D when |x| <= tan_h (D + z), |y| <= tan_v (D + z).
        points = _points(objects)
        distance, nearest = -np.inf, -np.inf
        if len(points):
            x, y, z = ((points - centre) @ basis).T
            distance = float(np.max(np.maximum(np.abs(x) / tan_h, np.abs(y) / tan_v) - z))
            nearest = float(np.max(-z))
        # A sphere is in view when its centre lies at least r inside each
        # side plane of the frustum: r sqrt(1 + tan^2) from it, along x and y.
        for c, r in _spheres(objects):
            x, y, z = (c - centre) @ basis
            distance = max(distance,
                           (abs(x) + r * math.hypot(1.0, tan_h)) / tan_h - z,
                           (abs(y) + r * math.hypot(1.0, tan_v)) / tan_v - z)
            nearest = max(nearest, r - z)
        # Geometry seen edge-on could put a point on the eye: keep all of it
        # in front, by a sliver of the bounds' size.
        size = float(np.max(hi - lo))
        distance = max(distance, nearest + 1e-3 * size, 1e-3 * size)
        position = centre - forward * distance
    return dataclasses.replace(camera, position=tuple(map(float, position)),
                               look_at=tuple(map(float, centre)))


def _points(objects) -> np.ndarray:
    """(N, 3) every vertex of the meshes and triangles (types as object_bounds tells them)."""
    parts = [np.asarray(o.corners, np.float64).reshape(-1, 3) for o in objects
             if hasattr(o, "corners")]
    parts += [np.asarray(o.vertices, np.float64) for o in objects  # a mesh counts its own
              if hasattr(o, "vertices") and not hasattr(o, "corners")]
    return np.concatenate(parts) if parts else np.zeros((0, 3))


def _spheres(objects):
    return [(np.asarray(o.center, np.float64), float(o.radius)) for o in objects
            if hasattr(o, "radius")]
