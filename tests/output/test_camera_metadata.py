"""Camera metadata: the pose and intrinsics written beside
each output lift depth back onto the scene's geometry."""

import json

import numpy as np
import pytest
from conftest import base_scene

from pycl_render.jobs.loop import plan_batch, run_jobs
from pycl_render.output.camera import camera_json, camera_metadata
from pycl_render.reference.renderer import ReferenceRenderer, primary_ray
from pycl_render.scene.load import scene_from_dict


def tilted_scene(width=40, height=30, fov=50.0, **camera):
    data = base_scene(width=width, height=height)
    data["camera"] = {"position": [2.0, 1.5, 4.0], "look_at": [0.1, -0.2, 0.3],
                      "up": [0.2, 1.0, 0.1], "fov": fov, **camera}
    return scene_from_dict(data, source="tilted.json")


def pixel_rays(meta: dict) -> tuple[np.ndarray, np.ndarray]:
    """World-space origin and unit directions (H*W, 3) through every pixel's
    centre, from the metadata alone, as OpenCV would compute them."""
    pose, k = np.array(meta["world_from_camera"]), np.array(meta["K"])
    y, x = np.mgrid[0:meta["height"], 0:meta["width"]] + 0.5
    pixels = np.stack([x.ravel(), y.ravel(), np.ones(x.size)], axis=-1)
    toward = pixels @ np.linalg.inv(k).T @ pose[:3, :3].T
    return pose[:3, 3], toward / np.linalg.norm(toward, axis=-1, keepdims=True)


def test_pixel_centres_through_k_are_the_renderers_primary_rays():
    scene = tilted_scene()
    meta = camera_metadata(scene, frame=1)
    origin, directions = pixel_rays(meta)
    eye, expected = primary_ray(scene, np.arange(40 * 30), 0)
    np.testing.assert_allclose(origin, eye[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(directions, expected, rtol=0, atol=1e-12)


def test_the_pose_is_a_right_handed_rotation_and_k_a_centred_pinhole():
    meta = camera_metadata(tilted_scene(width=64, height=32, fov=30.0), frame=1)
    pose, k = np.array(meta["world_from_camera"]), np.array(meta["K"])
    np.testing.assert_allclose(pose[:3, :3] @ pose[:3, :3].T, np.eye(3), atol=1e-12)
    assert np.linalg.det(pose[:3, :3]) == pytest.approx(1.0)
    assert pose[3].tolist() == [0, 0, 0, 1]
    focal = 16 / np.tan(np.radians(15.0))  # half the height over tan(fov / 2): square pixels
    np.testing.assert_allclose(k, [[focal, 0, 32], [0, focal, 16], [0, 0, 1]], rtol=1e-12)
    assert (meta["width"], meta["height"], meta["fov"], meta["frame"], meta["scene"]) == \
        (64, 32, 30.0, 1, "tilted.json")
    # camera y points down the image: the scene's up vector has a negative y component
    assert np.dot(pose[:3, 1], [0.2, 1.0, 0.1]) < 0


def closed_form_depth(scene, center, radius) -> np.ndarray:
    """Distance along each pixel centre's unit ray to a sphere (inf on a miss)."""
    eye, d = primary_ray(scene, np.arange(scene.render.width * scene.render.height), 0)
    f = eye - center
    b = -np.einsum("ij,ij->i", f, d)
    disc = b * b - (np.einsum("ij,ij->i", f, f) - radius * radius)
    with np.errstate(invalid="ignore"):
        t = b - np.sqrt(disc)
    return np.where(disc >= 0, t, np.inf).reshape(scene.render.height, scene.render.width)


def test_float32_depth_reprojects_onto_a_sphere_within_1e_4():
    scene = tilted_scene(width=48, height=36, fov=40.0)
    depth = closed_form_depth(scene, np.zeros(3), 1.0).astype(np.float32)
    assert 0.2 < np.isfinite(depth).mean() < 0.9  # the sphere and the background both show
    meta = json.loads(camera_json(scene, frame=1))
    origin, directions = pixel_rays(meta)
    hit = np.isfinite(depth.ravel())
    points = origin + directions[hit] * depth.ravel()[hit, None].astype(np.float64)
    np.testing.assert_allclose(np.linalg.norm(points, axis=-1), 1.0, rtol=1e-4)


def test_an_animated_camera_gives_each_frame_its_own_pose():
    data = base_scene()
    data["animation"] = {"frames": 3, "keys": [{"frame": 1, "camera.position": [0, 0, 5]},
                                                {"frame": 3, "camera.position": [2, 0, 5]}]}
    scene = scene_from_dict(data, source="orbit.json")
    first, last = (camera_metadata(scene.at_frame(f), f) for f in (1, 3))
    assert (first["frame"], last["frame"]) == (1, 3)
    assert np.array(first["world_from_camera"])[:3, 3].tolist() == [0, 0, 5]
    assert np.array(last["world_from_camera"])[:3, 3].tolist() == [2, 0, 5]


CENTER, RADIUS = np.array([0.3, -0.2, 0.1]), 1.2


def rendered_sphere_points(tmp_path, renderer_factory, precision) -> np.ndarray:
    """World points of a render's depth pass, lifted with the camera.json
    written beside it: both read back from the files."""
    data = base_scene(width=40, height=30, precision=precision, passes=["depth"])
    data["camera"] = {"position": [2.0, 1.5, 4.0], "look_at": [0.1, -0.2, 0.3],
                      "up": [0.2, 1.0, 0.1], "fov": 35.0}
    data["objects"][0].update(center=CENTER.tolist(), radius=RADIUS)
    scene = tmp_path / "ball.json"
    scene.write_text(json.dumps(data))
    jobs = plan_batch([scene], tmp_path / "ball.npy").jobs
    assert all(r.ok for r in run_jobs(jobs, renderer_factory))
    depth = np.load(tmp_path / "ball.depth.npy")
    assert depth.dtype == np.float32 and 0.2 < np.isfinite(depth).mean() < 0.9
    origin, directions = pixel_rays(json.loads((tmp_path / "ball.camera.json").read_text()))
    hit = np.isfinite(depth.ravel())
    return origin + directions[hit] * depth.ravel()[hit, None].astype(np.float64)


def test_the_reference_renders_depth_that_lands_on_the_sphere(tmp_path):
    points = rendered_sphere_points(tmp_path, ReferenceRenderer, "fp64")
    np.testing.assert_allclose(np.linalg.norm(points - CENTER, axis=-1), RADIUS, rtol=1e-6)


def test_fp32_kernel_depth_lands_on_the_sphere_within_1e_4(tmp_path, first_renderer):
    points = rendered_sphere_points(tmp_path, lambda: first_renderer, "fp32")
    np.testing.assert_allclose(np.linalg.norm(points - CENTER, axis=-1), RADIUS, rtol=1e-4)
