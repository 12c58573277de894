"""Alpha cutouts (docs/scene-format.md, "Alpha cutouts"): MTL map_d and
glTF alphaMode MASK (BLEND as MASK at 0.5). A cut-out texel is no hit for
primary or shadow rays, in every traversal (both kernel paths, both trees,
the linear loops) and in the reference.

Tolerances: the colour's (test_kernels_vs_reference.py). The closed form
is exact: a two-texel texture whose alpha runs 1 to 0 is, bilinear and
wrapping, at least 0.5 on the half of the quad where s <= 0.5.
"""

from __future__ import annotations

import json

import imageio.v3 as iio
import numpy as np
import pytest
from conftest import fraction_off, gltf_quad_buffers, psnr, requires_device, surfaces_build

from pycl_render import load_scene
from pycl_render.kernel.features import features_for
from pycl_render.meshes import gltf
from pycl_render.meshes.arrays import MeshError
from pycl_render.reference.renderer import render_reference

QUAD = ("mtllib quad.mtl\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\n"
        "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nusemtl m\nf 1/1 2/2 3/3 4/4\n")


def half_alpha(folder) -> None:
    """half.png: two texels, alpha 255 then 0 (grey colour)."""
    rgba = np.full((1, 2, 4), 200, np.uint8)
    rgba[0, :, 3] = (255, 0)
    iio.imwrite(folder / "half.png", rgba)


def quad_before_a_glow(folder, mtl: str, precision="fp32"):
    """The cutout quad facing the camera, an emissive blue sphere behind it."""
    (folder / "quad.mtl").write_text("newmtl m\n" + mtl + "\n")
    (folder / "quad.obj").write_text(QUAD)
    data = {"render": {"width": 40, "height": 40, "precision": precision},
            "camera": {"position": [0, 0, 3], "look_at": [0, 0, 0]},
            "ambient": {"intensity": [1, 1, 1]},
            "materials": {"glow": {"emission": [0, 0, 1], "diffuse": [0, 0, 0]}},
            "objects": [{"type": "mesh", "file": "quad.obj"},
                        {"type": "sphere", "center": [0, 0, -3], "radius": 2.5,
                         "material": "glow"}]}
    (folder / "scene.json").write_text(json.dumps(data))
    return load_scene(folder / "scene.json")


def test_a_cut_out_texel_shows_what_lies_behind(tmp_path):
    half_alpha(tmp_path)
    scene = quad_before_a_glow(tmp_path, "Kd 0.8 0.8 0.8\nmap_Kd half.png\nmap_d half.png")
    assert features_for(scene).alpha
    image = render_reference(scene)
    quad = image[..., 0] > 0  # the quad is grey, the glow blue alone
    columns = np.flatnonzero(quad.any(axis=0))
    # The camera sees x in [-1, 1] of the quad over pixels 4..35; s = (x + 1) / 2
    # and alpha >= 0.5 for s <= 0.5: the left half.
    x = (np.arange(40) + 0.5) / 40 * 2 - 1  # image-plane x at z = 0, fov 45 at distance 3
    x *= 3 * np.tan(np.radians(22.5))
    np.testing.assert_array_equal(columns, np.flatnonzero((x >= -1) & (x <= 0)))
    assert (image[20, 25] == [0, 0, 1]).all()  # behind the hole: the glow, unshaded by the quad


def test_an_opaque_material_keeps_its_alpha_unread(tmp_path):
    half_alpha(tmp_path)
    scene = quad_before_a_glow(tmp_path, "Kd 0.8 0.8 0.8\nmap_Kd half.png\nd 0.3")
    assert not features_for(scene).alpha
    (warning,) = scene.warnings
    assert "d 0.3 without map_d: transparency is not rendered" in warning
    assert (render_reference(scene)[20, 25, 0] > 0)  # the quad, opaque


def test_an_alpha_of_zeros_hides_the_object_without_nan(tmp_path):
    iio.imwrite(tmp_path / "clear.png", np.zeros((2, 2, 4), np.uint8))
    scene = quad_before_a_glow(tmp_path, "Kd 1 1 1\nmap_d -imfchan m clear.png")
    image = render_reference(scene)
    assert np.isfinite(image).all() and (image[..., 0] == 0).all()


def lit_through_holes(folder, precision="fp32"):
    """A horizontal cutout quad between a point light and a floor: the
    floor under its cut-out half is lit, under the rest in shadow."""
    half_alpha(folder)
    (folder / "quad.mtl").write_text("newmtl m\nKd 0.8 0.8 0.8\nmap_d half.png\n")
    (folder / "quad.obj").write_text(QUAD.replace("v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0",
                                                  "v -1 1 -1\nv 1 1 -1\nv 1 1 1\nv -1 1 1"))
    data = {"render": {"width": 48, "height": 36, "precision": precision},
            "camera": {"position": [0, 2.5, 4], "look_at": [0, 0, 0]},
            "ambient": {"intensity": [0.05, 0.05, 0.05]},
            "materials": {"floor": {"diffuse": [0.9, 0.9, 0.9]}},
            "lights": [{"type": "point", "position": [0, 3, 0]}],
            "objects": [{"type": "mesh", "file": "quad.obj"},
                        {"type": "plane", "point": [0, 0, 0], "normal": [0, 1, 0],
                         "material": "floor"}]}
    (folder / "scene.json").write_text(json.dumps(data))
    return load_scene(folder / "scene.json")


def test_light_passes_through_the_holes(tmp_path):
    scene = lit_through_holes(tmp_path)
    from pycl_render.reference.renderer import any_hit, geometry_of

    geo = geometry_of(scene)
    # Shadow rays from the floor straight up to the light, under each half.
    origins = np.array([[-0.5, 0.0, 0.0], [0.5, 0.0, 0.0]])
    up = np.array([[0.0, 1.0, 0.0]] * 2)
    blocked = any_hit(geo, origins, up, np.array([3.0, 3.0]), np.array([-1, -1]))
    assert blocked.tolist() == [True, False]  # s = 0.25 kept, s = 0.75 cut out


@requires_device
def test_cutouts_match_the_reference_on_every_device_and_path(path_renderer, tmp_path):
    scene = lit_through_holes(tmp_path)
    image = path_renderer.render(scene, surfaces_build(scene)).image.astype(np.float64)
    ref = render_reference(scene)
    assert psnr(image, ref) >= 60.0 and fraction_off(image, ref) <= 0.001
    folder = tmp_path / "glow"
    folder.mkdir()
    half_alpha(folder)
    scene = quad_before_a_glow(folder, "Kd 0.8 0.8 0.8\nmap_Kd half.png\nmap_d half.png")
    image = path_renderer.render(scene, surfaces_build(scene)).image.astype(np.float64)
    ref = render_reference(scene)
    assert psnr(image, ref) >= 60.0 and fraction_off(image, ref) <= 0.001


@requires_device
def test_cutouts_match_in_fp64_and_through_the_bvh(tree_renderer, tmp_path):
    from pycl_render.opencl.devices import has_fp64

    # Many cutout quads (past the BVH's threshold), shadows through them.
    scene = lit_through_holes(tmp_path, "fp64" if has_fp64(tree_renderer.device) else "fp32")
    quads = [{"type": "mesh", "file": "quad.obj",
              "transform": {"scale": 0.3, "translate": [k % 4 * 0.6 - 0.9, 0.6 + k // 4 * 0.2,
                                                        k % 3 * 0.5 - 0.5]}}
             for k in range(12)]
    data = json.loads((tmp_path / "scene.json").read_text())
    data["objects"] = quads + data["objects"][1:]
    (tmp_path / "many.json").write_text(json.dumps(data))
    scene = load_scene(tmp_path / "many.json")
    assert features_for(scene).bvh and features_for(scene).alpha
    image = tree_renderer.render(scene, surfaces_build(scene)).image.astype(np.float64)
    ref = render_reference(scene)
    if scene.render.precision == "fp64":
        assert np.abs(image - ref).max() < 1e-9
    else:
        assert psnr(image, ref) >= 60.0 and fraction_off(image, ref) <= 0.001


def _mask_gltf(folder, material: dict, colours=None):
    """A quad glTF (uv as the OBJ quad's) with `material`, half.png its base texture."""
    blob, views, accessors = gltf_quad_buffers()
    attributes = {"POSITION": 0, "TEXCOORD_0": 1}
    if colours is not None:
        views.append({"buffer": 0, "byteOffset": 92, "byteLength": 64})
        accessors.append({"bufferView": 3, "componentType": 5126, "count": 4, "type": "VEC4"})
        blob += np.asarray(colours, "<f4").tobytes()
        attributes["COLOR_0"] = 3
    (folder / "quad.bin").write_bytes(blob)
    doc = {"asset": {"version": "2.0"}, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
           "meshes": [{"primitives": [{"attributes": attributes, "indices": 2,
                                       "material": 0}]}],
           "materials": [material], "accessors": accessors, "bufferViews": views,
           "buffers": [{"byteLength": len(blob), "uri": "quad.bin"}],
           "images": [{"uri": "half.png"}], "textures": [{"source": 0}]}
    (folder / "quad.gltf").write_text(json.dumps(doc))


def gltf_before_a_glow(folder, material, colours=None):
    half_alpha(folder)
    _mask_gltf(folder, material, colours)
    quad_before_a_glow(folder, "Kd 1 1 1")  # writes the scene, then it names the glTF
    data = json.loads((folder / "scene.json").read_text())
    data["objects"][0]["file"] = "quad.gltf"
    (folder / "scene.json").write_text(json.dumps(data))
    return load_scene(folder / "scene.json")


def test_gltf_mask_cuts_at_its_cutoff_and_opaque_ignores_alpha(tmp_path):
    base = {"baseColorTexture": {"index": 0}}
    mask = gltf_before_a_glow(tmp_path, {"alphaMode": "MASK", "pbrMetallicRoughness": base})
    assert features_for(mask).alpha
    image = render_reference(mask)
    left, right = image[20, 12], image[20, 27]
    assert left[0] > 0 and (right == [0, 0, 1]).all()
    opaque = gltf_before_a_glow(tmp_path, {"pbrMetallicRoughness": base})
    assert not features_for(opaque).alpha and render_reference(opaque)[20, 27, 0] > 0
    # A cutoff above every texel's alpha (and the factor's 0.9): all cut out.
    high = gltf_before_a_glow(tmp_path, {"alphaMode": "MASK", "alphaCutoff": 0.95,
                                         "pbrMetallicRoughness": {**base,
                                                                  "baseColorFactor": [1, 1, 1,
                                                                                      0.9]}})
    assert (render_reference(high)[..., 0] == 0).all()


def test_gltf_blend_is_mask_at_a_half_with_one_warning(tmp_path):
    material = {"alphaMode": "BLEND", "pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}
    scene = gltf_before_a_glow(tmp_path, material)
    blend = [w for w in scene.warnings if "BLEND" in w]
    assert len(blend) == 1 and "rendered as MASK at alphaCutoff 0.5" in blend[0]
    m = next(m for m in scene.materials if m.maps)
    assert (m.alpha, m.alpha_cutoff) == (1.0, 0.5)


def test_vertex_colour_alpha_cuts_too(tmp_path):
    # No texture alpha: COLOR_0's alpha 0 on the right corners, 1 on the left.
    colours = [[1, 1, 1, 1], [1, 1, 1, 0], [1, 1, 1, 0], [1, 1, 1, 1]]
    scene = gltf_before_a_glow(tmp_path, {"alphaMode": "MASK"}, colours)
    image = render_reference(scene)
    assert image[20, 12, 0] > 0 and (image[20, 27] == [0, 0, 1]).all()


@pytest.mark.parametrize("mode, message", [("mask", "alphaMode 'mask': must be OPAQUE, MASK"),
                                           (7, "alphaMode 7: must be")])
def test_a_bad_alpha_mode_is_one_line(tmp_path, mode, message):
    half_alpha(tmp_path)
    _mask_gltf(tmp_path, {"alphaMode": mode})
    with pytest.raises(MeshError, match=message) as caught:
        gltf.parse((tmp_path / "quad.gltf").read_bytes(), "quad.gltf",
                   lambda name: (tmp_path / name).read_bytes())
    assert "\n" not in str(caught.value)
