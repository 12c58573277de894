"""A scene's mesh files: each parsed and warned about once however many
objects name it, and the memory of placing every object checked before
the first is placed (scene/mesh_files.py)."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

from pycl_render import load_scene
from pycl_render.errors import SceneError
from pycl_render.meshes import load
from pycl_render.scene import mesh_files

# A quad and two degenerate faces (a repeated corner, collinear corners).
OBJ = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 2 0 0\nf 1 2 3 4\nf 1 1 2\nf 1 2 5\n"


def scene_of(folder, count: int, file="part.obj") -> str:
    (folder / "part.obj").write_text(OBJ)
    objects = [{"type": "mesh", "file": file if k % 2 else f"./{file}", "material": "m",
                "transform": {"translate": [k % 10 * 2.0, k // 10 * 2.0, 0]}}
               for k in range(count)]
    data = {"camera": {"position": [0, 0, 5], "look_at": [0, 0, 0]},
            "materials": {"m": {}}, "objects": objects}
    path = folder / "scene.json"
    path.write_text(json.dumps(data))
    return path


def test_a_file_many_objects_name_is_parsed_and_warned_about_once(tmp_path, monkeypatch):
    calls = []
    parse = load.parse_mesh
    monkeypatch.setattr(load, "parse_mesh", lambda *a: calls.append(a[1]) or parse(*a))
    scene = load_scene(scene_of(tmp_path, 60))
    assert calls == ["part.obj"]  # "part.obj" and "./part.obj" are one file
    assert len(scene.objects) == 60 and all(len(o.corners) == 2 for o in scene.objects)
    (warning,) = scene.warnings
    assert warning.endswith("scene.json: objects[0].file: ./part.obj: dropped 2 degenerate "
                            "faces (in each of the 60 objects that use it)")
    # Each object is placed by its own transform.
    np.testing.assert_allclose(scene.objects[11].corners.min(axis=(0, 1)), [2, 2, 0])


def test_a_scene_too_large_to_place_is_refused_before_any_object_is_placed(tmp_path,
                                                                          monkeypatch):
    placed = []
    place = load.place_mesh
    monkeypatch.setattr(load, "place_mesh", lambda *a, **k: placed.append(1) or place(*a, **k))
    # Room for the file and a few placements, not for 10,000.
    monkeypatch.setattr(mesh_files, "available_host_bytes", lambda: 1 << 20)
    start = time.perf_counter()
    with pytest.raises(SceneError) as caught:
        load_scene(scene_of(tmp_path, 10000))
    assert time.perf_counter() - start < 10  # one parse, no placing
    message = str(caught.value)
    assert "scene.json: objects: its 10,000 meshes place 40,000 triangles, which need about " \
        "3.4 MiB once loaded, more than the 1.0 MiB of memory available" in message
    assert placed == [] and "\n" not in message


def test_the_estimate_holds_the_placed_scene(tmp_path):
    # The estimate counts at least what the placed meshes hold.
    scene = load_scene(scene_of(tmp_path, 20))
    parsed = load.read_mesh(tmp_path / "part.obj")
    held = sum(a.nbytes for o in scene.objects for a in (o.corners, o.normals, o.texcoords)
               if a is not None)
    assert load.placed_bytes(parsed, None) * 20 >= held
