"""Materials from OBJ files: mtllib and usemtl give
per-face Phong materials (Ka Kd Ks Ke Ns), one material table for all
meshes, warnings naming the file and line for what cannot be used, and the
scene's `material` overriding every face."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from conftest import requires_device

from pycl_render import load_scene
from pycl_render.errors import SceneError
from pycl_render.files import ReadError, ReadPolicy, read_regular
from pycl_render.limits import MAX_COLOUR
from pycl_render.meshes.mtl import MAX_SHININESS, CappedWarnings, parse_mtl
from pycl_render.reference.renderer import render_reference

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
    # No "(default)" entry: every face has its usemtl (the material pass's
    # ids are the table's indices, with no entry that no face uses)
    assert [m.name for m in scene.materials] == ["grey", "cubes.mtl:red_shiny",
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
disp -mm 0 1 n.png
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
    for expected in ("line 4: d 0.5 without map_d: transparency is not rendered",
                     "line 6: disp: not a map",
                     "line 7: Kd needs 1 or 3 numbers",
                     "line 9: illum 7: reflection and refraction", "line 14: unknown statement"):
        assert expected in text
    assert "line 10: Tr is ignored (exporters disagree on its meaning; d is read)" in text
    assert "illum 5" not in text and "Ni" not in text  # once per kind


@requires_device
def test_kernels_and_reference_render_the_file_materials(first_renderer, tmp_path):
    two_cubes(tmp_path)
    scene = load_scene(scene_file(tmp_path, [{"type": "mesh", "file": "cubes.obj"}]))
    image = first_renderer.render(scene).image
    reference = render_reference(scene)
    assert np.abs(image - reference).max() < 1e-4  # fp32 against float64
    left, right = image[16, 22], image[16, 40]  # the red cube and the blue one
    assert left[0] > 3 * left[2] and right[2] > 3 * right[0]


# Issue 22: hostile libraries end in a few warning lines, in bounded time.


def test_thousands_of_mtllib_lines_and_unknown_names_warn_in_a_few_lines(tmp_path):
    # 10k mtllib lines and 10k unknown usemtl names: each warning listed
    # every library (701 MB of stderr); now a few lines, each short.
    n = 2000
    lines = [f"mtllib lib{k % 50}.mtl" for k in range(n)] + CUBE.splitlines()[:8]
    lines += [line for k in range(n) for line in (f"usemtl nope{k}", "f 1 2 3")]
    (tmp_path / "many.obj").write_text("\n".join(lines) + "\n")
    for k in range(0, 50, 2):  # half the libraries exist
        (tmp_path / f"lib{k}.mtl").write_text(f"newmtl m{k}\nKd 1 0 0\n")
    scene = load_scene(scene_file(tmp_path, [{"type": "mesh", "file": "many.obj"}]))
    assert len(scene.warnings) <= 12, scene.warnings
    assert all(len(w) < 400 for w in scene.warnings)
    text = "\n".join(scene.warnings)
    assert f"and {n - 3:,} more usemtl names with no such material" in text
    assert "more mtllib lines that cannot be read" in text
    assert "(lib0.mtl, lib2.mtl, lib4.mtl, and 22 more)" in text  # each library once


def test_a_library_of_repeated_bad_lines_warns_a_few_times_then_counts():
    data = b"newmtl a\n" + b"Kd x y z\n" * 5000 + b"".join(b"zz%d 1\n" % k for k in range(5000))
    library = parse_mtl(data, "bad.mtl")
    assert len(library.warnings) == 2 * CappedWarnings.SHOWN + 2
    # each kind's count in one line, after its first few
    assert library.warnings[3] == "bad.mtl: and 4,997 more warnings of the kind above (colour)"
    assert library.warnings[-1] == "bad.mtl: and 4,997 more warnings of the kind above (unknown)"


def test_out_of_range_mtl_values_are_clamped_with_a_warning():
    library = parse_mtl(b"newmtl a\nNs -5\nnewmtl b\nNs 1e300\nnewmtl c\nillum 0\nKd 1e12\n"
                        b"Ke 1e12 0 1\nnewmtl d\nKd 1_0 0 0\nKs \xd9\xa3\nNs \xef\xbc\x91\n",
                        "v.mtl")
    a, b, c, d = (library.materials[k] for k in "abcd")
    assert (a.ns, b.ns) == (0, MAX_SHININESS)
    assert c.phong()["emission"] == (MAX_COLOUR, 1e12, MAX_COLOUR)
    assert (d.kd, d.ks, d.ns) == ((0.8, 0.8, 0.8), (0, 0, 0), 1.0)  # not numbers: ignored
    text = "\n".join(library.warnings)
    for expected in ("line 2: Ns outside [0, 1e+06]: clamped", "line 4: Ns outside",
                     "line 8: illum 0 emits Ke + Kd, past 1e+12: clamped",
                     "line 10: Kd needs 1 or 3 numbers", "line 11: Ks needs", "line 12: Ns needs"):
        assert expected in text


def test_material_names_are_kept_as_written_and_quoted_short(tmp_path):
    name = "evil\x1b[2J" + "x" * 100_000
    two_cubes(tmp_path, names=(name, "blue_matte"))
    (tmp_path / "cubes.mtl").write_text(f"newmtl {name}\nKd 1 0 0\n" + LIBRARY)
    scene = load_scene(scene_file(tmp_path, [{"type": "mesh", "file": "cubes.obj"}]))
    assert f"cubes.mtl:{name}" in [m.name for m in scene.materials]  # data as written
    two_cubes(tmp_path, names=(name, "blue_matte"))  # now the name is not in the library
    scene = load_scene(scene_file(tmp_path, [{"type": "mesh", "file": "cubes.obj"}]))
    assert len(scene.warnings) == 1 and "\x1b" not in scene.warnings[0]
    assert len(scene.warnings[0]) < 300


@pytest.mark.parametrize("kind", ["folder", "fifo", "dev-zero"])
def test_a_library_that_is_not_a_regular_file_is_a_warning(tmp_path, kind):
    two_cubes(tmp_path, mtllib="odd.mtl")
    odd = tmp_path / "odd.mtl"
    if kind == "folder":
        odd.mkdir()
    elif kind == "fifo":
        os.mkfifo(odd)  # opened without blocking: no writer needed
    else:
        odd.symlink_to("/dev/zero")
    policy = ReadPolicy((Path("/"),))  # whatever is allowed, the regular-file rule holds
    scene = load_scene(scene_file(tmp_path, [{"type": "mesh", "file": "cubes.obj"}]),
                       policy=policy)
    assert "odd.mtl: not a regular file" in "\n".join(scene.warnings)


def test_thousands_of_textures_are_counted_once_each(tmp_path, monkeypatch):
    # The scene's texel total was summed over every texture held, at each
    # new one (16k textures took 64 s): count the texel sums' reads of sizes.
    import imageio.v3 as iio

    from pycl_render.meshes import textures

    n = 300
    png = iio.imwrite("<bytes>", np.zeros((2, 2, 3), np.uint8), extension=".png")
    library, lines = [], CUBE.splitlines()[:8]
    for k in range(n):
        (tmp_path / f"t{k}.png").write_bytes(png)
        library += [f"newmtl m{k}", f"map_Kd t{k}.png"]
        lines += [f"usemtl m{k}", "vt 0 0", "f 1/1 2/1 3/1"]
    (tmp_path / "lib.mtl").write_text("\n".join(library) + "\n")
    (tmp_path / "many.obj").write_text("mtllib lib.mtl\n" + "\n".join(lines) + "\n")
    reads = []
    width = textures.Texture.width
    monkeypatch.setattr(textures.Texture, "width",
                        property(lambda t: reads.append(1) or width.fget(t)))
    scene = load_scene(scene_file(tmp_path, [{"type": "mesh", "file": "many.obj"}]))
    assert len(scene.textures) == n and scene.warnings == ()
    assert len(reads) <= 4 * n  # summing all held textures each time: n * n / 2


def test_kernel_files_are_not_read_whatever_is_allowed(tmp_path, monkeypatch):
    # procfs says /proc/self/environ is a regular file; with /proc allowed
    # it was read and its start echoed ("unknown statement 'DUMMY_SECRET=hun...'").
    monkeypatch.setenv("DUMMY_SECRET", "hunter2")
    two_cubes(tmp_path, mtllib="/proc/self/environ")
    for allowed in ("/proc", "/"):
        scene = load_scene(scene_file(tmp_path, [{"type": "mesh", "file": "cubes.obj"}]),
                           policy=ReadPolicy((Path(allowed),)))
        text = "\n".join(scene.warnings)
        assert "environ: not a regular file" in text and "DUMMY" not in text
    with pytest.raises(ReadError, match="not a regular file"):
        read_regular(Path("/proc/self/status"), 1 << 20)
