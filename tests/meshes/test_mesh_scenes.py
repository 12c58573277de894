"""Meshes in PLY, STL and glTF in scenes: the `type =
"mesh"` object takes each (the extension picks the reader), under the
scene's read policy, size limits and memory check; the icosphere written in
each format renders the OBJ's image; public models of each format render
on the kernels as the reference does; glTF materials and textures apply;
`validate` and `info` show each format."""

from __future__ import annotations

import base64
import io
import json
import re
from pathlib import Path

import numpy as np
import pytest
from conftest import SCENES, fraction_off, psnr, requires_device
from test_mesh_formats import (
    DATA,
    ICO,
    corners,
    embedded,
    glb,
    gltf_parts,
    ico_gltf,
    ply_bytes,
    stl_ascii,
    stl_binary,
)

from pycl_render import load_scene
from pycl_render.cli import main
from pycl_render.errors import SceneError
from pycl_render.files import ReadPolicy
from pycl_render.reference.renderer import render_reference
from pycl_render.scene import access as scene_module
from pycl_render.text import display

ICO_OBJ = (SCENES / "meshes" / "icosphere.obj").read_bytes()


def icosphere_file(fmt: str) -> tuple[str, bytes, dict[str, bytes]]:
    """(file name, its bytes, the files beside it it names) of the shipped
    icosphere written in format `fmt`."""
    if fmt == "obj":
        return "ico.obj", ICO_OBJ, {}
    if fmt == "ply":  # ASCII, the coordinates as written in the OBJ
        return "ico.ply", ply_bytes(ICO.positions, ICO.faces), {}
    if fmt == "ply-binary":
        return "ico.ply", ply_bytes(ICO.positions, ICO.faces, "binary_little_endian"), {}
    if fmt == "stl-ascii":
        return "ico.stl", stl_ascii(corners(ICO)), {}
    if fmt == "stl":  # binary: float32
        return "ico.stl", stl_binary(corners(ICO)), {}
    doc, blob = ico_gltf()
    if fmt == "glb":
        return "ico.glb", glb(doc, blob), {}
    if fmt == "gltf-embedded":
        return "ico.gltf", embedded(doc, blob), {}
    doc["buffers"][0]["uri"] = "ico.bin"
    return "ico.gltf", json.dumps(doc).encode(), {"ico.bin": blob}


def mesh_scene(folder, file: str, *, extra_objects=(), name="scene.json", **mesh) -> str:
    """mesh_smooth.toml's layout, small: the mesh smooth and again flat,
    turned and moved (both shading paths, the transform), on a plane."""
    base = {"type": "mesh", "file": file, "material": "clay", **mesh}
    data = {"render": {"width": 48, "height": 32},
            "camera": {"position": [0, 1.6, 5], "look_at": [0, 0.6, 0]},
            "ambient": {"intensity": [0.08, 0.08, 0.08]},
            "materials": {"clay": {"diffuse": [0.75, 0.55, 0.4], "specular": [0.4, 0.4, 0.4],
                                   "shininess": 30},
                          "floor": {"diffuse": [0.6, 0.6, 0.6]}},
            "lights": [{"type": "point", "position": [2, 4, 4]}],
            "objects": [{"type": "plane", "point": [0, 0, 0], "normal": [0, 1, 0],
                         "material": "floor"},
                        {**base, "smooth": True,
                         "transform": {"scale": 0.8, "translate": [-1, 0.8, 0]}},
                        {**base, "smooth": False,
                         "transform": {"scale": 0.8, "rotate": [0, 30, 0],
                                       "translate": [1, 0.8, 0]}},
                        *extra_objects]}
    path = folder / name
    path.write_text(json.dumps(data))
    return str(path)


def write_icosphere(folder, fmt: str) -> str:
    file, data, siblings = icosphere_file(fmt)
    (folder / file).write_bytes(data)
    for sibling, content in siblings.items():
        (folder / sibling).write_bytes(content)
    return file


def icosphere_scene(folder, fmt: str) -> str:
    folder = folder / fmt
    folder.mkdir()
    return mesh_scene(folder, write_icosphere(folder, fmt))


@pytest.fixture(scope="module")
def obj_image(tmp_path_factory):
    return render_reference(load_scene(icosphere_scene(tmp_path_factory.mktemp("obj"), "obj")))


# --------------------------------------------------------------------------
# The icosphere in each format renders the OBJ's image


@pytest.mark.parametrize("fmt", ["ply", "ply-binary", "stl-ascii"])
def test_formats_of_the_obj_s_numbers_render_its_image_exactly(tmp_path, obj_image, fmt):
    # The same float64 coordinates (ASCII as the OBJ's text, binary PLY in
    # doubles) and faces: the same triangles, normals, pixels.
    image = render_reference(load_scene(icosphere_scene(tmp_path, fmt)))
    np.testing.assert_array_equal(image, obj_image)


@pytest.mark.parametrize("fmt", ["stl", "glb", "gltf-embedded", "gltf"])
def test_float32_formats_render_the_obj_s_image_within_their_rounding(tmp_path, obj_image,
                                                                      fmt):
    # Binary STL and glTF hold float32 coordinates: the OBJ's 6-digit
    # numbers move by up to 2^-24 of their size (5e-8 here), and each colour
    # by about that times its gradient (measured: 1.0e-7 at most); a ray
    # that close to an edge could change sides, so one pixel may differ more.
    image = render_reference(load_scene(icosphere_scene(tmp_path, fmt)))
    assert not np.array_equal(image, obj_image)  # the rounding is there
    assert fraction_off(image, obj_image, 1e-6) <= 1 / (48 * 32)


@requires_device
@pytest.mark.parametrize("fmt", ["ply", "glb"])
def test_the_kernels_render_each_format_as_the_obj(first_renderer, tmp_path, fmt):
    obj_scene = load_scene(icosphere_scene(tmp_path, "obj"))
    image = first_renderer.render(load_scene(icosphere_scene(tmp_path, fmt))).image
    want = first_renderer.render(obj_scene).image
    if fmt == "ply":  # the same arrays reach the device
        np.testing.assert_array_equal(image, want)
    else:  # as above, in fp32 arithmetic (measured: 1.0e-6 at most)
        assert fraction_off(image, want, 1e-5) <= 1 / (48 * 32)


# --------------------------------------------------------------------------
# Public models of each format (tests/data/meshes/README.md)


def public_scene(folder, file: str, **mesh) -> str:
    data = {"render": {"width": 48, "height": 36},
            "camera": {"position": [0.3, 0.4, 1], "look_at": [0, 0, 0], "fit": True},
            "ambient": {"intensity": [0.1, 0.1, 0.1]},
            "materials": {"m": {"diffuse": [0.7, 0.6, 0.5], "specular": [0.3, 0.3, 0.3],
                                "shininess": 20}},
            "lights": [{"type": "point", "position": [2, 3, 4]},
                       {"type": "directional", "direction": [-1, -0.5, -0.3]}],
            "objects": [{"type": "mesh", "file": file, **mesh}]}
    path = folder / "public.json"
    path.write_text(json.dumps(data))
    return str(path)


PUBLIC = {"bunny_res4.ply": {"material": "m", "smooth": True},
          "Moon_binary.stl": {"material": "m", "smooth": 40},
          "HalfDonut_binary.stl": {"material": "m", "smooth": True},
          "Box.gltf": {},  # its own material
          "BoxTextured.gltf": {}}  # its own textured material


@pytest.fixture(scope="module")
def public_references():
    return {}


@requires_device
@pytest.mark.parametrize("file", list(PUBLIC))
def test_public_models_render_on_the_kernels_as_the_reference(tree_renderer, tmp_path, file,
                                                             public_references):
    (tmp_path / file).write_bytes((DATA / file).read_bytes())
    scene = load_scene(public_scene(tmp_path, file, **PUBLIC[file]))
    if file not in public_references:
        public_references[file] = render_reference(scene)
    ref = public_references[file]
    covered = np.mean(np.any(ref > 0, axis=-1))  # the background is black
    assert np.isfinite(ref).all() and covered > 0.1, covered
    image = tree_renderer.render(scene).image.astype(np.float64)
    # tests/kernels_vs_reference/test_kernels_vs_reference.py's fp32 bounds
    assert np.isfinite(image).all() and (image >= 0).all()
    assert psnr(image, ref) >= 60.0
    assert fraction_off(image, ref) <= 0.001


def test_the_khronos_box_renders_in_its_own_red(tmp_path):
    (tmp_path / "Box.gltf").write_bytes((DATA / "Box.gltf").read_bytes())
    scene = load_scene(public_scene(tmp_path, "Box.gltf"))
    material = scene.materials[scene.objects[0].face_materials()[0]]
    assert material.diffuse == (0.800000011920929, 0.0, 0.0) and material.shininess == 1
    image = render_reference(scene)
    lit = image[np.any(image > 0, axis=-1)]
    # red but for the dielectric's grey highlight (ks = 0.04)
    assert len(lit) > 200 and (lit[:, 0] > 5 * lit[:, 1:].max(axis=1)).all()


def test_the_khronos_textured_box_takes_its_colours_from_its_texture(tmp_path):
    """BoxTextured: its base-colour texture (the Cesium logo: green hills and
    a blue disc on light grey) through a data URI, tiled 6 times along u;
    lit only by ambient light, the faces show the texture's colours."""
    (tmp_path / "BoxTextured.gltf").write_bytes((DATA / "BoxTextured.gltf").read_bytes())
    path = public_scene(tmp_path, "BoxTextured.gltf")
    data = json.loads(Path(path).read_text())
    data["lights"], data["ambient"] = [], {"intensity": [1, 1, 1]}
    Path(path).write_text(json.dumps(data))
    scene = load_scene(path)
    assert len(scene.textures) == 1 and scene.objects[0].texcoords is not None
    image = render_reference(scene)
    lit = image[np.any(image > 0, axis=-1)]
    assert len(lit) > 200
    greenish = lit[:, 1] > 1.2 * np.maximum(lit[:, 0], lit[:, 2])
    greyish = np.ptp(lit, axis=1) < 0.05
    assert greenish.mean() > 0.05 and greyish.mean() > 0.2


def test_an_stl_reader_warning_names_the_scene_key_and_file_once(tmp_path):
    (tmp_path / "HalfDonut_binary.stl").write_bytes((DATA / "HalfDonut_binary.stl").read_bytes())
    path = public_scene(tmp_path, "HalfDonut_binary.stl", material="m")
    scene = load_scene(path)
    assert scene.warnings == (f"{path}: objects[0].file: HalfDonut_binary.stl: 1 bytes past "
                              "the 288 triangles its header counts ignored",)


# --------------------------------------------------------------------------
# glTF materials and textures


def quad_gltf(image: dict, texcoords=((0, 0), (1, 0), (1, 1), (0, 1))) -> tuple[dict, bytes]:
    """A unit square in z = 0 facing +z, from (-1, -1) to (1, 1), its glTF
    texture coordinates (0, 0) at the top left corner (glTF's v runs down),
    its material's baseColorTexture `image` (a glTF image object)."""
    positions = [(-1, 1, 0), (1, 1, 0), (1, -1, 0), (-1, -1, 0)]
    materials = [{"name": "tiles", "pbrMetallicRoughness": {
        "baseColorFactor": [1, 1, 1, 1], "baseColorTexture": {"index": 0}}}]
    doc, blob = gltf_parts(np.array(positions, float), [[0, 3, 2], [0, 2, 1]],
                           texcoords=np.array(texcoords, float), materials=materials)
    doc["textures"], doc["images"] = [{"source": 0}], [image]
    return doc, blob


def quadrants_png() -> bytes:
    """8x8 texels: red top left, green top right, blue bottom left, white bottom right."""
    from PIL import Image

    texels = np.zeros((8, 8, 3), np.uint8)
    texels[:4, :4], texels[:4, 4:], texels[4:, :4], texels[4:, 4:] = \
        (255, 0, 0), (0, 255, 0), (0, 0, 255), (255, 255, 255)
    out = io.BytesIO()
    Image.fromarray(texels).save(out, format="PNG")
    return out.getvalue()


def quad_scene(folder, file: str) -> str:
    data = {"render": {"width": 40, "height": 40},
            "camera": {"position": [0, 0, 3], "look_at": [0, 0, 0], "fov": 45},
            "ambient": {"intensity": [1, 1, 1]},  # the texture's colours, unshaded
            "objects": [{"type": "mesh", "file": file}]}
    path = folder / "quad.json"
    path.write_text(json.dumps(data))
    return str(path)


def data_uri(png: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(png).decode()


def check_quadrants(image: np.ndarray) -> None:
    # Centres of the quad's quarters (it spans pixels ~7..32); ka = kd = 1.
    top_left, top_right = image[12, 12], image[12, 27]
    bottom_left, bottom_right = image[27, 12], image[27, 27]
    np.testing.assert_allclose(top_left, [1, 0, 0], atol=1e-6)
    np.testing.assert_allclose(top_right, [0, 1, 0], atol=1e-6)
    np.testing.assert_allclose(bottom_left, [0, 0, 1], atol=1e-6)
    np.testing.assert_allclose(bottom_right, [1, 1, 1], atol=1e-6)


@pytest.mark.parametrize("where", ["data uri", "beside", "in the glb"])
def test_a_gltf_base_colour_texture_renders_the_right_way_up(tmp_path, where):
    png = quadrants_png()
    if where == "data uri":
        doc, blob = quad_gltf({"uri": data_uri(png)})
    elif where == "beside":
        (tmp_path / "textures").mkdir()
        (tmp_path / "textures" / "quad rants.png").write_bytes(png)
        doc, blob = quad_gltf({"uri": "textures/quad%20rants.png"})
    else:  # the image in a bufferView of the GLB's own buffer, after the mesh's
        doc, blob = quad_gltf({"bufferView": 3, "mimeType": "image/png"})
        blob += b"\0" * (-len(blob) % 4)
        doc["bufferViews"].append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(png)})
        blob += png
        doc["buffers"][0]["byteLength"] = len(blob)
    (tmp_path / "quad.glb").write_bytes(glb(doc, blob))
    scene = load_scene(quad_scene(tmp_path, "quad.glb"))
    assert len(scene.textures) == 1 and not scene.warnings, scene.warnings
    check_quadrants(render_reference(scene))


@requires_device
def test_the_kernels_render_a_gltf_texture(first_renderer, tmp_path):
    doc, blob = quad_gltf({"uri": data_uri(quadrants_png())})
    (tmp_path / "quad.glb").write_bytes(glb(doc, blob))
    scene = load_scene(quad_scene(tmp_path, "quad.glb"))
    image = first_renderer.render(scene).image.astype(np.float64)
    ref = render_reference(scene)
    check_quadrants(ref)
    assert fraction_off(image, ref) <= 0.001 and psnr(image, ref) >= 60


def test_a_gltf_texture_that_cannot_be_decoded_warns_and_renders_untextured(tmp_path):
    doc, blob = quad_gltf({"uri": data_uri(b"\x89PNG not really")})
    (tmp_path / "quad.glb").write_bytes(glb(doc, blob))
    path = quad_scene(tmp_path, "quad.glb")
    scene = load_scene(path)
    assert not scene.textures and scene.materials[-1].texture == -1
    warning, = scene.warnings
    assert re.fullmatch(rf"{re.escape(path)}: objects\[0\]\.file: quad\.glb: image 0 "
                        r"\(data:image/png;base64,[^)]*\): not an image Pillow reads "
                        r"\(UnidentifiedImageError\); tiles \(0\) renders untextured", warning)
    np.testing.assert_allclose(render_reference(scene)[20, 20], [1, 1, 1])


def test_two_meshes_of_one_gltf_share_its_materials_and_texture(tmp_path):
    doc, blob = quad_gltf({"uri": data_uri(quadrants_png())})
    (tmp_path / "quad.glb").write_bytes(glb(doc, blob))
    path = quad_scene(tmp_path, "quad.glb")
    data = json.loads((tmp_path / "quad.json").read_text())
    data["objects"].append({"type": "mesh", "file": "quad.glb",
                            "transform": {"translate": [3, 0, 0]}})
    (tmp_path / "quad.json").write_text(json.dumps(data))
    scene = load_scene(path)
    assert len(scene.textures) == 1
    assert [m.name for m in scene.materials] == ["quad.glb:tiles (0)"]  # no unused default
    assert (scene.objects[0].face_materials() == scene.objects[1].face_materials()).all()


def test_a_gltf_material_maps_to_phong_as_the_docs_say(tmp_path):
    doc, blob = ico_gltf(materials=[{"pbrMetallicRoughness": {
        "baseColorFactor": [0.2, 0.4, 0.6, 1], "roughnessFactor": 0.25},
        "emissiveFactor": [0.5, 0, 0]}])
    (tmp_path / "ico.glb").write_bytes(glb(doc, blob))
    scene = load_scene(quad_scene(tmp_path, "ico.glb"))
    m = scene.materials[scene.objects[0].face_materials()[0]]
    assert (m.diffuse, m.ambient, m.specular) == ((0.2, 0.4, 0.6), (0.2, 0.4, 0.6), (0.04,) * 3)
    assert m.shininess == 2 / 0.25 ** 4 - 2 and m.emission == (0.5, 0, 0)


def test_a_gltf_emission_outside_the_colour_range_is_clamped_with_a_warning(tmp_path):
    # emissiveFactor times emissiveStrength: past float64 (inf), and negative
    doc, blob = ico_gltf(materials=[{"emissiveFactor": [1e300, -0.5, 0.25], "extensions": {
        "KHR_materials_emissive_strength": {"emissiveStrength": 1e10}}}])
    (tmp_path / "ico.glb").write_bytes(glb(doc, blob))
    path = quad_scene(tmp_path, "ico.glb")
    scene = load_scene(path)
    m = scene.materials[scene.objects[0].face_materials()[0]]
    assert m.emission == (1e12, 0.0, 2.5e9)
    assert scene.warnings == (f"{path}: objects[0].file: ico.glb: material (0): emission "
                              "outside [0, 1e+12]: clamped",)
    assert np.isfinite(render_reference(scene)).all()


def test_the_scene_material_overrides_the_gltf_s(tmp_path):
    doc, blob = quad_gltf({"uri": data_uri(quadrants_png())})
    (tmp_path / "quad.glb").write_bytes(glb(doc, blob))
    scene = load_scene(mesh_scene(tmp_path, "quad.glb"))
    assert not scene.textures and [m.name for m in scene.materials] == ["clay", "floor"]


# --------------------------------------------------------------------------
# The read policy, the size limit and the memory check apply to each


@pytest.fixture
def outside(tmp_path):
    """A scene folder, and a buffer outside it."""
    folder = tmp_path / "scene"
    folder.mkdir()
    _, _, siblings = icosphere_file("gltf")
    (tmp_path / "outside.bin").write_bytes(siblings["ico.bin"])
    return folder


@pytest.mark.parametrize("uri", ["../outside.bin", "absolute"])
def test_a_gltf_buffer_outside_the_scene_s_folder_is_refused(outside, uri):
    doc, _ = ico_gltf()
    doc["buffers"][0]["uri"] = str(outside.parent / "outside.bin") if uri == "absolute" else uri
    (outside / "ico.gltf").write_text(json.dumps(doc))
    path = mesh_scene(outside, "ico.gltf")
    with pytest.raises(SceneError) as info:
        load_scene(path)
    message = str(info.value)
    shown = "../outside.bin" if uri == "../outside.bin" else display(doc["buffers"][0]["uri"])
    assert message.startswith(f"{path}: objects[1].file: ico.gltf: buffer 0: {shown}: outside "
                              "the scene's folder"), message
    assert "\n" not in message
    # Allowed, as the scene's own files are: it loads.
    scene = load_scene(path, ReadPolicy((outside.parent,)))
    assert len(scene.objects[1].corners) == len(ICO.faces)


@pytest.mark.parametrize("uri,why", [
    ("%2e%2e/outside.bin", "outside the scene's folder"),  # percent-escapes decoded first
    ("a\u0000b.bin", "not a usable path"), ("\ud800.bin", "not a usable path"),
    ("sub", "not a regular file"), ("nope.bin", "no such file")])
def test_hostile_gltf_uris_end_in_one_line(outside, uri, why):
    (outside / "sub").mkdir()
    doc, _ = ico_gltf()
    doc["buffers"][0]["uri"] = uri
    (outside / "ico.gltf").write_text(json.dumps(doc))
    with pytest.raises(SceneError, match=rf"objects\[1\]\.file: ico\.gltf: buffer 0: .*: {why}"
                       ) as info:
        load_scene(mesh_scene(outside, "ico.gltf"))
    assert "\n" not in str(info.value) and "\x00" not in str(info.value)


def test_a_gltf_in_a_subfolder_reads_its_buffers_beside_it(outside):
    (outside / "meshes").mkdir()
    doc, _ = ico_gltf()
    doc["buffers"][0]["uri"] = "../../outside.bin"  # from meshes/: outside the scene's folder
    (outside / "meshes" / "ico.gltf").write_text(json.dumps(doc))
    with pytest.raises(SceneError, match="buffer 0: ../../outside.bin: outside the scene's"):
        load_scene(mesh_scene(outside, "meshes/ico.gltf"))
    doc["buffers"][0]["uri"] = "../ico.bin"  # from meshes/: the scene's folder
    (outside / "ico.bin").write_bytes((outside.parent / "outside.bin").read_bytes())
    (outside / "meshes" / "ico.gltf").write_text(json.dumps(doc))
    scene = load_scene(mesh_scene(outside, "meshes/ico.gltf"))
    assert len(scene.objects[1].corners) == len(ICO.faces)


def test_a_gltf_image_outside_the_scene_s_folder_warns_and_renders_untextured(outside):
    (outside.parent / "outside.png").write_bytes(quadrants_png())
    doc, blob = quad_gltf({"uri": "../outside.png"})
    (outside / "quad.glb").write_bytes(glb(doc, blob))
    path = quad_scene(outside, "quad.glb")
    scene = load_scene(path)
    warning, = scene.warnings
    assert warning.startswith(f"{path}: objects[0].file: quad.glb: image 0: ../outside.png: "
                              "outside the scene's folder")
    assert warning.endswith("material 0 renders untextured") and not scene.textures


@pytest.mark.parametrize("fmt", ["ply", "stl", "glb", "gltf"])
def test_the_size_limit_applies_to_each_format_and_to_gltf_buffers(tmp_path, fmt):
    folder = tmp_path / fmt
    folder.mkdir()
    file = write_icosphere(folder, fmt)
    path = mesh_scene(folder, file)
    biggest = max(p.stat().st_size for p in folder.iterdir() if p.suffix != ".json")
    with pytest.raises(SceneError, match=r"objects\[1\]\.file: .*more than the limit of "
                                         f"{biggest - 1} "):
        load_scene(path, ReadPolicy(max_bytes=biggest - 1))
    load_scene(path, ReadPolicy(max_bytes=biggest))


@pytest.mark.parametrize("fmt,factor", [("stl", 8), ("ply", 16), ("glb", 32)])
def test_the_memory_check_uses_each_reader_s_peak(tmp_path, monkeypatch, fmt, factor):
    folder = tmp_path / fmt
    folder.mkdir()
    file = write_icosphere(folder, fmt)
    size = (folder / file).stat().st_size
    path = mesh_scene(folder, file)
    monkeypatch.setattr(scene_module, "available_host_bytes", lambda: size * factor)
    load_scene(path)  # its reader's peak fits, whatever the other formats' is
    monkeypatch.setattr(scene_module, "available_host_bytes", lambda: size * factor - 1)
    with pytest.raises(SceneError, match=rf"objects\[1\]\.file: {file}: reading it needs about"):
        load_scene(path)


def test_the_memory_check_counts_a_gltf_s_buffers(tmp_path, monkeypatch):
    file = write_icosphere(tmp_path, "gltf")
    path = mesh_scene(tmp_path, file)
    read = (tmp_path / file).stat().st_size + (tmp_path / "ico.bin").stat().st_size
    monkeypatch.setattr(scene_module, "available_host_bytes", lambda: read * 32 - 1)
    with pytest.raises(SceneError, match=r"objects\[1\]\.file: ico.gltf: buffer 0: ico.bin: "
                                         "reading it with ico.gltf needs about"):
        load_scene(path)
    monkeypatch.setattr(scene_module, "available_host_bytes", lambda: read * 32)
    load_scene(path)


# --------------------------------------------------------------------------
# The extension picks the reader; what each format lacks


def test_the_extension_picks_the_reader_in_any_case(tmp_path):
    (tmp_path / "ICO.PLY").write_bytes(icosphere_file("ply")[1])
    scene = load_scene(mesh_scene(tmp_path, "ICO.PLY"))
    assert len(scene.objects[1].corners) == len(ICO.faces)
    # An OBJ's text under another extension is not read as OBJ.
    (tmp_path / "ico.txt").write_bytes(ICO_OBJ)
    with pytest.raises(SceneError, match=r"objects\[1\]\.file: ico.txt: not a mesh file this "
                                         r"renderer reads \(the name must end in .obj, .ply"):
        load_scene(mesh_scene(tmp_path, "ico.txt"))


@pytest.mark.parametrize("fmt,why", [("ply", "PLY files have none"),
                                     ("stl", "STL files have none"),
                                     ("glb", "no primitive names a material")])
def test_a_mesh_without_material_whose_file_brings_none_is_refused(tmp_path, fmt, why):
    file = write_icosphere(tmp_path, fmt)
    with pytest.raises(SceneError, match=rf"objects\[0\]\.material: missing required key \(its "
                                         rf"file brings no materials: {why}\)"):
        load_scene(quad_scene(tmp_path, file))


# --------------------------------------------------------------------------
# The command line


FORMATS = {"obj": "obj", "ply": "ply", "stl": "stl", "gltf": "gltf", "glb": "glb"}


@pytest.mark.parametrize("fmt", list(FORMATS))
def test_validate_and_info_show_each_format(tmp_path, capsys, fmt):
    path = icosphere_scene(tmp_path, fmt)
    assert main(["validate", path]) == 0
    assert main(["info", path]) == 0
    out = capsys.readouterr().out
    folder = tmp_path / fmt
    assert f"objects[1] mesh {folder}/ico.{fmt} ({fmt}): 80 triangles, 42 vertices, smooth" in out
    assert main(["info", "--json", path]) == 0
    info = json.loads(capsys.readouterr().out)
    entry = info[0] if isinstance(info, list) else info
    assert [o.get("format") for o in entry["objects"]] == [None, fmt, fmt]


@requires_device
def test_render_a_ply_scene_from_the_command_line(tmp_path, capsys):
    path = icosphere_scene(tmp_path, "ply")
    out = tmp_path / "x.png"
    assert main(["render", path, "-o", str(out), "--width", "64", "--height", "48"]) == 0
    import imageio.v3 as iio

    pixels = iio.imread(out)
    assert pixels.shape == (48, 64, 3) and pixels.max() > 0
