"""Framing and inspection (issue 12, item 3): `pycl-render info` and
`camera.fit`."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pycl_render import load_scene, scene_from_dict
from pycl_render.cli import main
from pycl_render.errors import SceneError
from pycl_render.framing import fit_camera, scene_bounds
from pycl_render.info import scene_info
from pycl_render.reference import render_reference
from pycl_render.scene_arrays import camera_basis


def figure_obj(path, z_up: bool) -> None:
    """A box figure 0.4 wide and deep, 2 tall: along z when `z_up`."""
    lo, hi = np.array([-0.2, 0, -0.2]), np.array([0.2, 2.0, 0.2])
    if z_up:
        lo, hi = lo[[0, 2, 1]], hi[[0, 2, 1]]
    corners = [[(lo, hi)[i >> k & 1][k] for k in range(3)] for i in range(8)]
    faces = ["1 3 4 2", "5 6 8 7", "1 2 6 5", "3 7 8 4", "1 5 7 3", "2 4 8 6"]
    path.write_text("".join(f"v {x} {y} {z}\n" for x, y, z in corners) +
                    "".join(f"f {f}\n" for f in faces))


def mesh_scene(tmp_path, z_up: bool, **camera):
    figure_obj(tmp_path / "figure.obj", z_up)
    data = {"render": {"width": 48, "height": 32},
            "camera": {"position": [0, 1, 6], "look_at": [0, 1, 0], **camera},
            "materials": {"m": {}}, "lights": [{"type": "point", "position": [3, 4, 5]}],
            "objects": [{"type": "mesh", "file": "figure.obj", "material": "m"},
                        {"type": "sphere", "center": [2, 0.5, 0], "radius": 0.5,
                         "material": "m"},
                        {"type": "plane", "point": [0, 0, 0], "normal": [0, 1, 0],
                         "material": "m"}]}
    path = tmp_path / "scene.json"
    path.write_text(json.dumps(data))
    return path


def test_info_gives_bounds_counts_materials_memory_and_features(tmp_path):
    info = scene_info(load_scene(mesh_scene(tmp_path, z_up=False)))
    mesh, sphere, plane = info["objects"]
    assert mesh["triangles"] == 12 and mesh["vertices"] == 8 and mesh["materials"] == {"m": 12}
    np.testing.assert_allclose(mesh["bounds"], [[-0.2, 0, -0.2], [0.2, 2, 0.2]])
    np.testing.assert_allclose(sphere["bounds"], [[1.5, 0, -0.5], [2.5, 1, 0.5]])
    assert "bounds" not in plane and "hint" not in mesh
    np.testing.assert_allclose(info["total"]["bounds"], [[-0.2, 0, -0.5], [2.5, 2, 0.5]])
    assert info["total"]["triangles"] == 12 and info["device_bytes"] > 12 * 48
    assert info["features"]["compiled"] == ["spheres", "planes", "triangles", "point", "shadows",
                                            "bvh"]


def test_info_hints_at_a_z_up_mesh(tmp_path, capsys):
    info = scene_info(load_scene(mesh_scene(tmp_path, z_up=True)))
    assert "looks Z-up" in info["objects"][0]["hint"]
    assert main(["info", str(tmp_path / "scene.json")]) == 0
    out = capsys.readouterr().out
    assert "12 triangles, 8 vertices, flat" in out and "hint       looks Z-up" in out
    assert main(["info", "--json", str(tmp_path / "scene.json")]) == 0
    assert json.loads(capsys.readouterr().out)[0]["total"]["objects"] == 3
    (tmp_path / "bad.json").write_text("{}")
    assert main(["info", str(tmp_path / "bad.json")]) == 2


def test_camera_fit_keeps_the_direction_and_frames_the_bounds(tmp_path):
    scene = load_scene(mesh_scene(tmp_path, z_up=False, position=[5, 4, 3], look_at=[4, 3.5, 2],
                                  fit=True, fov=30))
    lo, hi = scene_bounds(scene.objects)
    cam = scene.camera
    np.testing.assert_allclose(cam.look_at, (lo + hi) / 2)
    direction = np.subtract(cam.look_at, cam.position)
    np.testing.assert_allclose(direction / np.linalg.norm(direction), -np.array([1, 0.5, 1]) / 1.5)
    # Every corner of the bounds projects inside the image.
    eye, forward, right, up = camera_basis(scene)
    for i in range(8):
        corner = np.where([(i >> k) & 1 for k in range(3)], hi, lo)
        v = corner - eye
        depth = v @ forward
        x, y = (v @ right) / (right @ right) / depth, (v @ up) / (up @ up) / depth
        assert depth > 0 and abs(x) < 1 and abs(y) < 1


def test_a_fitted_view_shows_all_of_a_far_object():
    data = {"render": {"width": 40, "height": 24}, "camera": {"position": [0, 0, 1],
            "look_at": [0, 0, 0], "fit": True}, "materials": {"m": {"emission": [1, 1, 1]}},
            "objects": [{"type": "sphere", "center": [1e4, -3e4, 2e4], "radius": 700,
                         "material": "m"}]}
    image = render_reference(scene_from_dict(data, source="far.json"))
    lit = image[..., 0] > 0.5
    assert lit[12, 20] and lit.sum() > 100  # in the middle, and large
    assert not lit[0].any() and not lit[-1].any() and not lit[:, 0].any() and \
        not lit[:, -1].any()  # and whole: nothing touches the border


@pytest.mark.parametrize("change,error", [
    ({"objects": [{"type": "plane", "point": [0, 0, 0], "normal": [0, 1, 0], "material": "m"}]},
     "camera.fit: the scene has no bounded object"),
    ({"animation": {"frames": 2, "keys": [{"frame": 2, "camera.position": [0, 0, 9]}]}},
     "camera.fit: cannot be combined with animated camera.position"),
])
def test_camera_fit_errors(change, error):
    data = {"camera": {"position": [0, 0, 5], "look_at": [0, 0, 0], "fit": True},
            "materials": {"m": {}},
            "objects": [{"type": "sphere", "center": [0, 0, 0], "radius": 1, "material": "m"}],
            **change}
    with pytest.raises(SceneError, match=error):
        scene_from_dict(data, source="fit.json")


def test_fit_camera_uses_the_narrower_field_of_view():
    from pycl_render.scene import Camera

    bounds = (np.array([-1.0, -1, -1]), np.array([1.0, 1, 1]))
    wide = fit_camera(Camera((0, 0, 10), (0, 0, 0), fov=60), bounds, 400, 100)
    tall = fit_camera(Camera((0, 0, 10), (0, 0, 0), fov=60), bounds, 100, 400)
    # 60 degrees vertical is the narrower view when wide; when tall, the horizontal one is.
    assert wide.position[2] == pytest.approx(np.sqrt(3) / np.sin(np.radians(30)))
    assert tall.position[2] > wide.position[2]
