"""Framing and inspection: `pycl-render info` and
`camera.fit`."""

from __future__ import annotations

import itertools
import json
import math
import types

import numpy as np
import pytest
from conftest import SCENES

from pycl_render import load_scene, scene_from_dict
from pycl_render.cli import main
from pycl_render.errors import SceneError
from pycl_render.reference.renderer import render_reference
from pycl_render.scene.arrays import camera_basis
from pycl_render.scene.framing import fit_camera, scene_bounds
from pycl_render.tools.info import format_info, scene_info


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
    # The material table by index, as the material pass numbers it
    assert info["materials"] == ["m"] and mesh["material_ids"] == {0: 12}
    assert "    materials  [0] m (12 faces)" in format_info(info)
    np.testing.assert_allclose(mesh["bounds"], [[-0.2, 0, -0.2], [0.2, 2, 0.2]])
    np.testing.assert_allclose(sphere["bounds"], [[1.5, 0, -0.5], [2.5, 1, 0.5]])
    assert "bounds" not in plane and "hint" not in mesh
    np.testing.assert_allclose(info["total"]["bounds"], [[-0.2, 0, -0.5], [2.5, 2, 0.5]])
    assert info["total"]["triangles"] == 12 and info["device_bytes"] > 12 * 48
    assert info["features"]["compiled"] == ["spheres", "planes", "triangles", "point", "shadows",
                                            "bvh"]


def test_info_reports_folders_globs_and_every_bad_scene(tmp_path, capsys):
    mesh_scene(tmp_path, z_up=False)
    (tmp_path / "bad.json").write_text("{}")
    (tmp_path / "worse.toml").write_text("[camera]\nfeild_of_view = 3\n")
    assert main(["info", str(tmp_path)]) == 2  # a folder: all three, sorted
    captured = capsys.readouterr()
    assert "12 triangles, 8 vertices, flat" in captured.out
    assert "bad.json: camera: missing required key" in captured.err
    assert "worse.toml: camera.feild_of_view: unknown key (did you mean fov?)" in captured.err
    assert main(["info", "--json", str(tmp_path / "*.json")]) == 2
    infos = json.loads(capsys.readouterr().out)
    assert [i["total"]["objects"] for i in infos] == [3]
    assert main(["info", str(tmp_path / "scene.json")]) == 0
    assert main(["info", str(tmp_path / "nothing*.toml")]) == 2
    assert "matches no .toml or .json file" in capsys.readouterr().err


def test_validate_reports_every_bad_scene(tmp_path, capsys):
    mesh_scene(tmp_path, z_up=False)
    for name in ("a.json", "b.json"):
        (tmp_path / name).write_text("[]")
    assert main(["validate", str(tmp_path / "*.json")]) == 2
    captured = capsys.readouterr()
    assert captured.err.count("must be a table") == 2 and "scene.json: ok" in captured.out


def test_info_escapes_names_from_files(tmp_path, capsys):
    (tmp_path / "m.mtl").write_text("newmtl \x1b[2Jevil\x1b]0;title\x07\nKd 1 0 0\n")
    (tmp_path / "t.obj").write_text("mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\n"
                                    "usemtl \x1b[2Jevil\x1b]0;title\x07\nf 1 2 3\n")
    (tmp_path / "s.json").write_text(json.dumps({
        "camera": {"position": [0, 0, 3], "look_at": [0, 0, 0]},
        "objects": [{"type": "mesh", "file": "t.obj"}]}))
    assert main(["info", str(tmp_path / "s.json")]) == 0
    out = capsys.readouterr().out
    assert "\x1b" not in out and "\x07" not in out and "\\x1b[2Jevil" in out


def test_camera_fit_keeps_the_direction_and_frames_the_bounds(tmp_path):
    scene = load_scene(mesh_scene(tmp_path, z_up=False, position=[5, 4, 3], look_at=[4, 3.5, 2],
                                  fit=True, fov=30))
    lo, hi = scene_bounds(scene.objects)
    cam = scene.camera
    np.testing.assert_allclose(cam.look_at, (lo + hi) / 2)
    direction = np.subtract(cam.look_at, cam.position)
    np.testing.assert_allclose(direction / np.linalg.norm(direction), -np.array([1, 0.5, 1]) / 1.5)
    # Every vertex and the sphere's silhouette project inside the image, and
    # tightly: the outermost touches the margin (not the bounding sphere's
    # loose fit, which left a model at 55-65% of the frame).
    assert frame_fill(scene) == pytest.approx(0.95, rel=1e-9)


def frame_fill(scene) -> float:
    """How far out the scene's geometry reaches in its frame: 1 at the
    frame's edge, for mesh vertices and spheres' silhouettes (whose tangent
    planes through the eye along each axis are at atan2(|X|, Z) + asin(r / d))."""
    eye, forward, right, up = camera_basis(scene)
    half = (np.linalg.norm(right), np.linalg.norm(up))
    basis = np.stack([right / half[0], up / half[1], forward], axis=1)
    fill = 0.0
    for obj in scene.objects:
        if hasattr(obj, "corners"):
            x, y, z = ((obj.corners.reshape(-1, 3) - eye) @ basis).T
            assert (z > 0).all()
            fill = max(fill, float(np.max(np.maximum(abs(x) / z / half[0], abs(y) / z / half[1]))))
        elif hasattr(obj, "radius"):
            x, y, z = (np.asarray(obj.center) - eye) @ basis
            for side, h in ((x, half[0]), (y, half[1])):
                angle = math.atan2(abs(side), z) + math.asin(obj.radius / math.hypot(side, z))
                fill = max(fill, math.tan(angle) / h)
    return fill


@pytest.mark.parametrize("margin", [0.0, 0.2])
def test_camera_fit_margin(tmp_path, margin):
    scene = load_scene(mesh_scene(tmp_path, z_up=False, position=[3, 2, 5], look_at=[0, 1, 0],
                                  fit=True, fit_margin=margin))
    assert frame_fill(scene) == pytest.approx(1 - margin, rel=1e-9)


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
    ({"camera": {"position": [1, 2, 3], "look_at": [1, 2, 3], "fit": True}},
     r"camera.look_at: camera.fit: must differ from camera.position$"),
    ({"camera": {"position": [0, 0, 5], "look_at": [0, 0, 0], "fit": True, "fit_margin": 0.5}},
     r"camera.fit_margin: must be in \[0, 0.45\], got 0.5"),
    ({"camera": {"position": [0, 0, 5], "look_at": [0, 0, 0], "fit": True, "fov": 1e-320}},
     "camera.fit: placed the camera beyond the double range"),
])
def test_camera_fit_errors(change, error):
    data = {"camera": {"position": [0, 0, 5], "look_at": [0, 0, 0], "fit": True},
            "materials": {"m": {}},
            "objects": [{"type": "sphere", "center": [0, 0, 0], "radius": 1, "material": "m"}],
            **change}
    with pytest.raises(SceneError, match=error):
        scene_from_dict(data, source="fit.json")


def test_a_fit_past_the_fp32_range_says_fit_did_it():
    from pycl_render.scene.extent import check_extent

    data = {"camera": {"position": [0, 0, 5], "look_at": [0, 0, 0], "fit": True, "fov": 1e-12},
            "materials": {"m": {}},
            "objects": [{"type": "sphere", "center": [0, 0, 0], "radius": 1, "material": "m"}]}
    scene = scene_from_dict(data, source="fit.json")
    with pytest.raises(SceneError, match="this one.s is 1.206e[+]14 [(]camera.fit put the camera "
                       "there, to frame the scene in a 1e-12 degree fov[)]; widen camera.fov"):
        check_extent(scene)
    check_extent(scene, "fp64")  # fp64 renders it


def test_fit_camera_uses_the_narrower_field_of_view():
    from pycl_render.scene.model import Camera

    cube = [types.SimpleNamespace(corners=np.array(list(itertools.product([-1.0, 1.0],
                                                                         repeat=3))))]
    wide = fit_camera(Camera((0, 0, 10), (0, 0, 0), fov=60), cube, 400, 100)
    tall = fit_camera(Camera((0, 0, 10), (0, 0, 0), fov=60), cube, 100, 400)
    # 60 degrees vertical is the narrower view when wide; when tall, the horizontal one is.
    # The box's near face (z = 1) fills the height, less the 5% margin.
    assert wide.position[2] == pytest.approx(1 + 1 / (np.tan(np.radians(30)) * 0.95))
    assert tall.position[2] > wide.position[2]


@pytest.mark.parametrize("margin", [0.05, 0.2])
def test_camera_fit_frames_a_sphere_by_its_silhouette(margin):
    # The silhouette touches the margin: the sphere fills 1 - margin of the
    # frame's height (its bounds' corners left it at 72 % with 5 %).
    data = {"render": {"width": 81, "height": 121},
            "camera": {"position": [0, 0, 7], "look_at": [0.3, 0.2, 0], "fit": True,
                       "fit_margin": margin, "fov": 50},
            "materials": {"m": {"emission": [1, 1, 1], "diffuse": [0, 0, 0]}},
            "objects": [{"type": "sphere", "center": [1, 2, 3], "radius": 1.5,
                         "material": "m"}]}
    scene = scene_from_dict(data, source="fit.json")
    eye = np.asarray(scene.camera.position)
    centre = np.array([1.0, 2.0, 3.0])
    # The half-angle the sphere subtends, against the frame's, less the margin
    # (on the narrower axis, the width here).
    seen = math.asin(1.5 / np.linalg.norm(centre - eye))
    half_w = math.atan(math.tan(math.radians(25)) * 81 / 121 * (1 - margin))
    assert seen == pytest.approx(half_w, rel=1e-9)
    image = render_reference(scene)
    columns = np.flatnonzero(image.sum(axis=(0, 2)) > 0)
    assert (columns[-1] - columns[0] + 1) / 81 == pytest.approx(1 - margin, abs=2 / 81)


def test_camera_fit_frames_the_vertices_not_the_bounds(tmp_path):
    # An octahedron: its bounds' corners lie far outside it.
    (tmp_path / "octa.obj").write_text(
        "v 1 0 0\nv -1 0 0\nv 0 1 0\nv 0 -1 0\nv 0 0 1\nv 0 0 -1\n"
        "f 1 3 5\nf 3 2 5\nf 2 4 5\nf 4 1 5\nf 3 1 6\nf 2 3 6\nf 4 2 6\nf 1 4 6\n")
    data = {"render": {"width": 64, "height": 48},
            "camera": {"position": [2, 1.5, 3], "look_at": [0, 0, 0], "fit": True},
            "materials": {"m": {}}, "objects": [{"type": "mesh", "file": "octa.obj",
                                                  "material": "m"}]}
    (tmp_path / "s.json").write_text(json.dumps(data))
    scene = load_scene(tmp_path / "s.json")
    eye, forward, right, up = camera_basis(scene)
    v = scene.objects[0].corners.reshape(-1, 3) - eye
    depth = v @ forward
    x, y = (v @ right) / (right @ right) / depth, (v @ up) / (up @ up) / depth
    assert np.max(np.maximum(abs(x), abs(y))) == pytest.approx(0.95, rel=1e-12)


def test_render_lines_escape_names_from_folders(tmp_path, capsys):
    """A render farm's folder names scenes the user never typed: the lines
    that name them are escaped, output and errors alike."""
    shots = tmp_path / "shots"
    shots.mkdir()
    (shots / "a\x1b[2Jb.toml").write_text((SCENES / "triangles.toml").read_text())
    (shots / "c\x1b]0;t\x07.toml").write_text("[camera]\n")
    assert main(["render", str(shots), "-o", str(tmp_path / "out") + "/", "--width", "8",
                 "--height", "4"]) == 1
    captured = capsys.readouterr()
    for text in (captured.out, captured.err):
        assert "\x1b" not in text and "\x07" not in text
    assert "a\\x1b[2Jb.png" in captured.out and "c\\x1b]0;t\\x07.toml" in captured.err
