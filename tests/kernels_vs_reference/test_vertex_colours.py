"""Vertex colours (glTF COLOR_0, PLY red, green, blue[, alpha]): read as
the files specify, multiplying kd (and ka, which follows kd), in the
kernels and the reference alike.

Tolerances: the closed form (a triangle's centroid blends its corners'
colours equally) within 1e-9 in the reference and fp64, 1e-5 in fp32 (the
barycentric weights' rounding); the kernels against the reference as the
colour's (test_kernels_vs_reference.py).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import SCENES, fraction_off, psnr, requires_device, surfaces_build

from pycl_render import load_scene
from pycl_render.errors import SceneError
from pycl_render.kernel.features import features_for
from pycl_render.meshes import gltf, ply
from pycl_render.meshes.arrays import MeshError
from pycl_render.meshes.textures import SRGB_TO_LINEAR
from pycl_render.reference.renderer import render_reference

TRIANGLE = [(-1.0, -1.0, 0.0), (1.0, -1.0, 0.0), (0.0, 1.0, 0.0)]
CENTROID = np.mean(TRIANGLE, axis=0)


def coloured_ply(colours, kind="uchar", alpha=False) -> bytes:
    names = ["red", "green", "blue"] + (["alpha"] if alpha else [])
    header = ["ply", "format ascii 1.0", "element vertex 3", "property float x",
              "property float y", "property float z",
              *(f"property {kind} {n}" for n in names), "element face 1",
              "property list uchar int vertex_indices", "end_header"]
    rows = [" ".join(map(str, [*p, *c])) for p, c in zip(TRIANGLE, colours, strict=True)]
    return ("\n".join(header + rows + ["3 0 1 2"]) + "\n").encode()


def triangle_scene(folder, data: bytes, suffix=".ply", precision="fp32", lights=False,
                   material=None):
    (folder / f"tri{suffix}").write_bytes(data)
    obj = {"type": "mesh", "file": f"tri{suffix}"}
    if material:
        obj["material"] = "m"
    scene = {"render": {"width": 41, "height": 41, "precision": precision},
             "camera": {"position": [*CENTROID[:2], 3.0], "look_at": list(CENTROID)},
             "ambient": {"intensity": [1, 1, 1]},
             "materials": {"m": {"diffuse": material or [1, 1, 1]}},
             "lights": [{"type": "point", "position": [0.5, 0.5, 2]}] if lights else [],
             "objects": [obj]}
    (folder / "scene.json").write_text(json.dumps(scene))
    return load_scene(folder / "scene.json")


def test_ply_colours_are_srgb_bytes_and_need_no_material(tmp_path):
    scene = triangle_scene(tmp_path, coloured_ply([(255, 0, 0), (0, 128, 0), (0, 0, 64)]))
    mesh = scene.objects[0]
    np.testing.assert_array_equal(mesh.colours[0, :, :3],
                                  [[1, 0, 0], [0, SRGB_TO_LINEAR[128], 0],
                                   [0, 0, SRGB_TO_LINEAR[64]]])
    assert (mesh.colours[..., 3] == 1).all()
    assert scene.materials[mesh.material].diffuse == (1.0, 1.0, 1.0)  # white: the colours show
    assert features_for(scene).vertex_colours and scene.warnings == ()
    # The centroid blends the corners equally: ka Ia colour, ka = 1.
    image = render_reference(scene)
    np.testing.assert_allclose(image[20, 20],
                               [1 / 3, SRGB_TO_LINEAR[128] / 3, SRGB_TO_LINEAR[64] / 3],
                               atol=1e-9)


def test_ply_float_colours_and_alpha(tmp_path):
    parsed = ply.parse(coloured_ply([(1.0, 0.5, 0.0, 0.25)] * 3, "float", alpha=True), "f.ply")
    np.testing.assert_allclose(parsed.colours, [[1.0, ((0.5 + 0.055) / 1.055) ** 2.4,
                                                 0.0, 0.25]] * 3)
    ushort = ply.parse(coloured_ply([(65535, 0, 0)] * 3, "ushort"), "u.ply")
    np.testing.assert_array_equal(ushort.colours[:, :3], [[1, 0, 0]] * 3)


def test_a_scene_material_is_tinted_by_the_colours(tmp_path):
    scene = triangle_scene(tmp_path, coloured_ply([(255, 255, 255)] * 3), material=[0.5, 0.25,
                                                                                      1.0])
    np.testing.assert_allclose(render_reference(scene)[20, 20], [0.5, 0.25, 1.0], atol=1e-12)


def _gltf(colours: np.ndarray, component=5126, normalized=False, count=None, material=None):
    positions = np.array(TRIANGLE, "<f4")
    blob = positions.tobytes() + colours.tobytes()
    kind = "VEC4" if colours.shape[1] == 4 else "VEC3"
    accessor = {"bufferView": 1, "componentType": component, "count": count or len(colours),
                "type": kind}
    if normalized:
        accessor["normalized"] = True
    primitive = {"attributes": {"POSITION": 0, "COLOR_0": 1}}
    doc = {"asset": {"version": "2.0"}, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
           "meshes": [{"primitives": [primitive]}],
           "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"},
                         accessor],
           "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 36},
                           {"buffer": 0, "byteOffset": 36, "byteLength": colours.nbytes}],
           "buffers": [{"byteLength": len(blob)}]}
    if material is not None:
        primitive["material"] = 0
        doc["materials"] = [material]
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    blob += b"\0" * (-len(blob) % 4)
    import struct
    body = struct.pack("<I", len(text)) + b"JSON" + text + struct.pack("<I", len(blob)) + \
        b"BIN\0" + blob
    return b"glTF" + struct.pack("<II", 2, 12 + len(body)) + body


def test_gltf_color_0_is_linear_in_every_form(tmp_path):
    vec3 = gltf.parse(_gltf(np.array([[1, 0, 0], [0, 0.5, 0], [0, 0, 0.25]], "<f4")), "a.glb")
    np.testing.assert_allclose(vec3.colours, [[1, 0, 0, 1], [0, 0.5, 0, 1], [0, 0, 0.25, 1]])
    bytes4 = gltf.parse(_gltf(np.array([[255, 0, 0, 51]] * 3, "u1"), 5121, normalized=True),
                        "b.glb")
    np.testing.assert_allclose(bytes4.colours, [[1, 0, 0, 0.2]] * 3)
    # No material: the specification's default (white), which the colours tint.
    assert bytes4.materials[0].diffuse == (1.0, 1.0, 1.0)
    scene = triangle_scene(tmp_path, _gltf(np.array([[0, 0, 1]] * 3, "<f4")), ".glb")
    np.testing.assert_allclose(render_reference(scene)[20, 20], [0, 0, 1], atol=1e-12)


@pytest.mark.parametrize("data, message", [
    (_gltf(np.array([[1, 0, 0]] * 2, "<f4"), count=2), "COLOR_0 has 2 elements, POSITION 3"),
    (_gltf(np.array([[np.nan, 0, 0]] * 3, "<f4")), "COLOR_0: number 0 is not finite"),
    (_gltf(np.array([[255, 0, 0, 255]] * 3, "u1"), 5121), "integer colours must be normalized"),
])
def test_bad_color_0_is_one_line(data, message):
    with pytest.raises(MeshError, match=message):
        gltf.parse(data, "bad.glb")


def test_a_nan_ply_colour_is_one_line(tmp_path):
    with pytest.raises(SceneError, match="vertex colours: number 0 is not finite"):
        triangle_scene(tmp_path, coloured_ply([("nan", 0, 0)] * 3, "float"))


def coloured_icosphere(folder, precision: str):
    """The icosphere of the shipped scenes, its vertices coloured by position."""
    from pycl_render.meshes import obj

    parsed = obj.parse_fast((SCENES / "meshes" / "icosphere.obj").read_bytes())
    rgb = np.round((parsed.positions * 0.5 + 0.5).clip(0, 1) * 255).astype(int)
    header = ["ply", "format ascii 1.0", f"element vertex {len(parsed.positions)}",
              "property double x", "property double y", "property double z",
              "property uchar red", "property uchar green", "property uchar blue",
              f"element face {len(parsed.faces)}", "property list uchar int vertex_indices",
              "end_header"]
    rows = [" ".join(map(repr, p.tolist())) + " " + " ".join(map(str, c))
            for p, c in zip(parsed.positions, rgb, strict=True)]
    faces = ["3 " + " ".join(map(str, f)) for f in parsed.faces.tolist()]
    (folder / "ico.ply").write_text("\n".join(header + rows + faces) + "\n")
    scene = {"render": {"width": 48, "height": 40, "precision": precision},
             "camera": {"position": [1.5, 1.2, 3.0], "look_at": [0, 0, 0]},
             "ambient": {"intensity": [0.2, 0.2, 0.2]},
             "materials": {"m": {"diffuse": [0.9, 0.8, 0.7], "specular": [0.3, 0.3, 0.3],
                                 "shininess": 20}},
             "lights": [{"type": "point", "position": [2, 3, 4]}],
             "objects": [{"type": "mesh", "file": "ico.ply", "material": "m", "smooth": True},
                         {"type": "sphere", "center": [1.2, 0, 0], "radius": 0.3,
                          "material": "m"}]}
    (folder / "scene.json").write_text(json.dumps(scene))
    return load_scene(folder / "scene.json")


@requires_device
def test_colours_match_the_reference_on_every_device_and_path(path_renderer, tmp_path):
    scene = coloured_icosphere(tmp_path, "fp32")
    image = path_renderer.render(scene, surfaces_build(scene)).image.astype(np.float64)
    ref = render_reference(scene)
    assert psnr(image, ref) >= 60.0 and fraction_off(image, ref) <= 0.001
    assert len(np.unique(ref.reshape(-1, 3).round(3), axis=0)) > 100


@requires_device
def test_colours_match_in_fp64_and_the_centroid_in_fp32(first_renderer, tmp_path):
    from pycl_render.opencl.devices import has_fp64

    if has_fp64(first_renderer.device):
        scene = coloured_icosphere(tmp_path, "fp64")
        image = first_renderer.render(scene, surfaces_build(scene)).image
        assert np.abs(image - render_reference(scene)).max() < 1e-9
    folder = tmp_path / "tri"
    folder.mkdir()
    scene = triangle_scene(folder, coloured_ply([(255, 0, 0), (0, 255, 0), (0, 0, 255)]))
    np.testing.assert_allclose(first_renderer.render(scene, surfaces_build(scene)).image[20, 20],
                               [1 / 3] * 3,
                               atol=1e-5)
