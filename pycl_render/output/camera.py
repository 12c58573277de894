"""A frame's camera as other tools read it: the pose in OpenCV's axes (x
right, y down, z forward) and the pinhole intrinsics with pixel centres at
+0.5 (OpenCV puts them at whole numbers: its cx, cy are ours less 0.5),
written beside each output as
`<stem>.camera.json` (and into an EXR's header) so that depth can be
lifted back to world points.

Derived from scene.arrays.camera_basis, the basis the kernels and the
reference trace their primary rays with: pixel (x, y) (its centre at
x + 0.5, y + 0.5) looks along forward + (2u - 1) right + (1 - 2v) up with
u = x / width and v = y / height, which is K's pinhole with the camera's
y axis pointing down the image.
"""

from __future__ import annotations

import json

import numpy as np

from ..scene.arrays import camera_basis
from ..scene.model import Scene


def world_from_camera(scene: Scene) -> np.ndarray:
    """4x4 float64: OpenCV camera coordinates (x right, y down, z forward)
    to world coordinates."""
    eye, forward, right, up = camera_basis(scene)
    pose = np.eye(4)
    pose[:3, 0] = right / np.linalg.norm(right)
    pose[:3, 1] = -up / np.linalg.norm(up)  # the image's rows run down, the scene's up does not
    pose[:3, 2] = forward
    pose[:3, 3] = eye
    return pose


def intrinsics(scene: Scene) -> np.ndarray:
    """3x3 float64 K in pixels, the top-left pixel's centre at (0.5, 0.5):
    the principal point is the image's centre, (width / 2, height / 2)."""
    _, _, right, up = camera_basis(scene)
    width, height = scene.render.width, scene.render.height
    # camera_basis scales right and up by the half-extents of the image at distance 1
    fx = width / (2.0 * np.linalg.norm(right))
    fy = height / (2.0 * np.linalg.norm(up))
    return np.array([[fx, 0.0, width / 2.0], [0.0, fy, height / 2.0], [0.0, 0.0, 1.0]])


def camera_metadata(scene: Scene, frame: int) -> dict:
    """The JSON object of `scene`'s camera (a static scene: an animation's
    frame `frame` already applied)."""
    return {"world_from_camera": world_from_camera(scene).tolist(),
            "K": intrinsics(scene).tolist(),
            "width": scene.render.width, "height": scene.render.height,
            "fov": float(scene.camera.fov), "frame": frame, "scene": str(scene.source)}


def camera_json(scene: Scene, frame: int) -> str:
    """camera_metadata as the text written to files and EXR headers."""
    return json.dumps(camera_metadata(scene, frame), indent=2) + "\n"

