"""Materials from OBJ files (issue 12, item 1): mtllib and usemtl give
per-face Phong materials (Ka Kd Ks Ke Ns), one material table for all
meshes, warnings naming the file and line for what cannot be used, and the
scene's `material` overriding every face."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import requires_device

from pycl_render import load_scene
from pycl_render.errors import SceneError
from pycl_render.mtl import parse_mtl
from pycl_render.reference import render_reference

CUBE = """v -1 -1 -1\nv 1 -1 -1\nv 1 1 -1\nv -1 1 -1\nv -1 -1 1\nv 1 -1 1\nv 1 1 1\nv -1 1 1
f 1 2 3 4\nf 5 8 7 6\nf 1 5 6 2\nf 2 6 7 3\nf 3 7 8 4\nf 5 1 4 8\n"""

LIBRARY = """# two materials
newmtl red_shiny
Ka 0.1 0 0
Kd 0.8 0.05 0.05
Ks 0.5 0.5 0.5
Ns 40
illum 2

newmtl blue_matte
Kd 0.05 0.05 0.8
illum 1
Ks 1 1 1
"""


def two_cubes(folder, mtllib="cubes.mtl", names=("red_shiny", "blue_matte")):
    """Two cubes side by side in one OBJ, one material each."""
    lines = [f"mtllib {mtllib}"] if mtllib else []
    lines += [line for line in CUBE.splitlines() if line.startswith("v ")]
    lines += [f"v {float(x) + 3} {y} {z}" for _, x, y, z in
              (line.split() for line in CUBE.splitlines() if line.startswith("v "))]
    faces = [line for line in CUBE.splitlines() if line.startswith("f ")]
    lines.append(f"usemtl {names[0]}")
    lines += faces
    lines.append(f"usemtl {names[1]}")
    lines += ["f " + " ".join(str(int(i) + 8) for i in f.split()[1:]) for f in faces]
    (folder / "cubes.obj").write_text("\n".join(lines) + "\n")
    (folder / "cubes.mtl").write_text(LIBRARY)


def scene_file(folder, objects, **extra):
    data = {"render": {"width": 64, "height": 32}, "camera": {"position": [1.5, 2, 7],
            "look_at": [1.5, 0, 0], "fov": 50}, "ambient": {"intensity": [0.2, 0.2, 0.2]},
            "lights": [{"type": "directional", "direction": [-0.3, -0.5, -1]}],
            "objects": objects, **extra}
    path = folder / "scene.json"
    path.write_text(json.dumps(data))
    return path


def test_mtl_maps_to_the_phong_materials(tmp_path):
    two_cubes(tmp_path)
    scene = load_scene(scene_file(tmp_path, [{"type": "mesh", "file": "cubes.obj"}]))
    by_name = {m.name: m for m in scene.materials}
    red, blue = by_name["cubes.mtl:red_shiny"], by_name["cubes.mtl:blue_matte"]
    assert red.diffuse == (0.8, 0.05, 0.05) and red.ambient == (0.1, 0, 0)
    assert red.specular == (0.5, 0.5, 0.5) and red.shininess == 40
    assert blue.specular == (0, 0, 0)  # illum 1: no highlight
    assert blue.ambient == blue.diffuse  # no Ka: the format's default, ka = kd
    mesh = scene.objects[0]
    names = [scene.materials[i].name for i in mesh.face_materials()]
    assert names == ["cubes.mtl:red_shiny"] * 12 + ["cubes.mtl:blue_matte"] * 12
    assert scene.warnings == ()


def test_several_meshes_share_one_material_table(tmp_path):
    two_cubes(tmp_path)
    objects = [{"type": "mesh", "file": "cubes.obj"},
               {"type": "mesh", "file": "cubes.obj", "transform": {"translate": [0, 3, 0]}}]
    scene = load_scene(scene_file(tmp_path, objects, materials={"grey": {}}))
    assert [m.name for m in scene.materials] == ["grey", "(default)", "cubes.mtl:red_shiny",
                                                 "cubes.mtl:blue_matte"]
    assert np.array_equal(scene.objects[0].face_materials(), scene.objects[1].face_materials())


def test_a_scene_material_overrides_every_face(tmp_path):
    two_cubes(tmp_path)
    scene = load_scene(scene_file(tmp_path, [{"type": "mesh", "file": "cubes.obj",
                                              "material": "grey"}], materials={"grey": {}}))
    assert len(scene.materials) == 1 and (scene.objects[0].face_materials() == 0).all()


def test_missing_library_and_unknown_names_are_warnings_with_the_line(tmp_path):
    two_cubes(tmp_path, mtllib="gone.mtl", names=("red_shiny", "nope"))
    scene = load_scene(scene_file(tmp_path, [{"type": "mesh", "file": "cubes.obj"}]))
    text = "\n".join(scene.warnings)
    assert "objects[0].file: cubes.obj: line 1: mtllib 'gone.mtl': cannot be read" in text
    assert "gone.mtl: no such file" in text
    assert "line 18: usemtl 'red_shiny': no such material" in text
    assert all(scene.materials[i].name == "(default)" for i in scene.objects[0].face_materials())
    two_cubes(tmp_path, names=("red_shiny", "nope"))
    scene = load_scene(scene_file(tmp_path, [{"type": "mesh", "file": "cubes.obj"}]))
    assert len(scene.warnings) == 1 and "line 25: usemtl 'nope': no such material (cubes.mtl)" \
        in scene.warnings[0]


def test_a_library_outside_the_scene_tree_is_not_read(tmp_path):
    inner = tmp_path / "scene"
    inner.mkdir()
    two_cubes(inner, mtllib="../secret.mtl")
    (tmp_path / "secret.mtl").write_text(LIBRARY)
    scene = load_scene(scene_file(inner, [{"type": "mesh", "file": "cubes.obj"}]))
    assert "cannot be read" in "\n".join(scene.warnings)
    assert all(m.name == "(default)" for m in scene.materials)


def test_a_mesh_without_material_needs_usemtl(tmp_path):
    (tmp_path / "cube.obj").write_text(CUBE)
    with pytest.raises(SceneError, match=r"objects\[0\]\.material: missing required key"):
        load_scene(scene_file(tmp_path, [{"type": "mesh", "file": "cube.obj"}]))


def test_what_mtl_cannot_render_is_a_warning_once():
    library = parse_mtl(b"""newmtl a
Kd 1 0 0
illum 0
d 0.5
map_Ks spec.png
map_bump -bm 2 n.png
Kd spectral x.rfl
newmtl b
illum 7
Tr 0.25
illum 5
Ns -3
Ni 1.5
foo 1
""", "m.mtl")
    a, b = library.materials["a"], library.materials["b"]
    assert a.phong()["emission"] == (1, 0, 0) and a.phong()["diffuse"] == (0, 0, 0)  # unlit
    assert b.ns == 0 and b.illum == 5
    text = "\n".join(library.warnings)
    for expected in ("line 4: d 0.5: transparency is not rendered", "line 5: map_Ks: only map_Kd",
                     "line 6: map_bump", "line 7: Kd needs 1 or 3 numbers",
                     "line 9: illum 7: reflection and refraction", "line 14: unknown statement"):
        assert expected in text
    assert "Tr" not in text and "illum 5" not in text and "Ni" not in text  # once per kind


@requires_device
def test_kernels_and_reference_render_the_file_materials(first_renderer, tmp_path):
    two_cubes(tmp_path)
    scene = load_scene(scene_file(tmp_path, [{"type": "mesh", "file": "cubes.obj"}]))
    image = first_renderer.render(scene).image
    reference = render_reference(scene)
    assert np.abs(image - reference).max() < 1e-4  # fp32 against float64
    left, right = image[16, 22], image[16, 40]  # the red cube and the blue one
    assert left[0] > 3 * left[2] and right[2] > 3 * right[0]
