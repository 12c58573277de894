"""Material parameters from textures (docs/scene-format.md, "Textures"):
MTL map_Kd, map_Ka, map_Ks, map_Ns and map_Ke with their -o, -s and
-imfchan options (and the normal and bump maps among every map:
test_normal_maps.py has their own); glTF's baseColorTexture, emissiveTexture, the
metallic-roughness texture's roughness, KHR_materials_specular and
KHR_texture_transform. Each against closed forms, and the kernels against
the reference.

Tolerances, as the colour's (test_kernels_vs_reference.py): fp64 within
1e-9 everywhere; fp32 PSNR >= 60 dB with at most 0.1 % of pixels off by
1/255. The closed forms use textures of one colour, where bilinear
filtering returns that colour exactly, so that the mapped value is known
in closed form: the reference within 1e-12, the kernels within 1e-6
(fp32's rounding of a product of a few factors).
"""

from __future__ import annotations

import json
import math

import imageio.v3 as iio
import numpy as np
import pytest
from conftest import (
    CHECKER,
    check_surface_image,
    check_surface_render,
    requires_device,
    skip_without_fp64,
    uniform_png,
    write_gltf_quad,
)

from pycl_render import load_scene
from pycl_render.kernel.features import OTHER_MAPS, features_for
from pycl_render.meshes import gltf
from pycl_render.meshes.textures import SRGB_TO_LINEAR
from pycl_render.reference.renderer import render_reference

QUAD_OBJ = ("mtllib quad.mtl\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\n"
            "vt 0 0\nvt 2 0\nvt 2 2\nvt 0 2\nusemtl m\nf 1/1 2/2 3/3 4/4\n")


def uniform(folder, name: str, rgb) -> str:
    iio.imwrite(folder / name, np.broadcast_to(np.array(rgb, np.uint8), (2, 2, 3)).copy())
    return name


# The maps an MTL library can give (glTF's specularTexture is the other).
MTL_MAPS = tuple(slot for slot in OTHER_MAPS if slot != "specular_weight")


def quad_scene(folder, mtl: str, *, lights=True, ambient=0.0, precision="fp32", size=(40, 30)):
    """A textured quad facing the camera, its material `mtl` (MTL lines)."""
    (folder / "quad.mtl").write_text("newmtl m\n" + mtl + "\n")
    (folder / "quad.obj").write_text(QUAD_OBJ)
    data = {"render": {"width": size[0], "height": size[1], "precision": precision},
            "camera": {"position": [0.2, -0.3, 2.4], "look_at": [0, 0, 0]},
            "ambient": {"intensity": [ambient] * 3},
            "lights": [{"type": "point", "position": [0.7, 0.9, 2.5]}] if lights else [],
            "objects": [{"type": "mesh", "file": "quad.obj"}]}
    (folder / "scene.json").write_text(json.dumps(data))
    return load_scene(folder / "scene.json")


def numbers(values) -> str:
    """Floats for an MTL line, exactly (repr of Python floats)."""
    return " ".join(repr(float(v)) for v in values)


def quad_pixels(image):
    """The pixels the quad covers (the background is black, the quad lit)."""
    return image[image.sum(axis=-1) > 0]


# --------------------------------------------------------------------------
# Closed forms, in the reference (and in the kernels on the first device)


def test_an_emission_map_multiplies_ke_by_its_decoded_colour(tmp_path):
    uniform(tmp_path, "glow.png", (255, 128, 10))
    scene = quad_scene(tmp_path, "Kd 0 0 0\nKe 2 1 0.5\nmap_Ke glow.png", lights=False)
    want = np.array([2, 1, 0.5]) * SRGB_TO_LINEAR[[255, 128, 10]]
    pixels = quad_pixels(render_reference(scene))
    assert len(pixels) > 300
    np.testing.assert_allclose(pixels, np.broadcast_to(want, pixels.shape), rtol=1e-12)
    assert features_for(scene).maps == ("emission",) and not features_for(scene).textures


def test_an_unreadable_emission_map_glows_nowhere_and_says_so(tmp_path):
    scene = quad_scene(tmp_path, "Kd 0.5 0.5 0.5\nKe 1 1 1\nmap_Ke missing.png", lights=False,
                       ambient=1.0)
    (warning,) = scene.warnings
    assert "missing.png: no such file" in warning
    assert warning.endswith("map_Ke is ignored (its material renders without emission)")
    material = next(m for m in scene.materials if m.name.endswith(":m"))
    assert material.emission == (0.0, 0.0, 0.0) and material.maps == ()
    pixels = quad_pixels(render_reference(scene))  # ambient alone: ka = kd = 0.5
    np.testing.assert_allclose(pixels, 0.5, rtol=1e-12)


def test_the_specular_and_ambient_maps_multiply_their_own_factors(tmp_path):
    uniform(tmp_path, "spec.png", (128, 255, 64))
    uniform(tmp_path, "amb.png", (64, 64, 255))
    uniform(tmp_path, "base.png", (200, 100, 50))
    mapped = quad_scene(tmp_path, "Kd 0.5 0.5 0.5\nKa 1 1 1\nKs 0.8 0.8 0.8\nNs 20\n"
                        "map_Kd base.png\nmap_Ks spec.png\nmap_Ka amb.png", ambient=0.2)
    lin = SRGB_TO_LINEAR
    folder = tmp_path / "plain"
    folder.mkdir()
    kd = 0.5 * lin[[200, 100, 50]]
    ks = 0.8 * lin[[128, 255, 64]]
    ka = lin[[64, 64, 255]]  # the ambient map replaces the diffuse map's share of ka
    plain = quad_scene(folder, f"Kd {numbers(kd)}\nKa {numbers(ka)}\nKs {numbers(ks)}\nNs 20",
                       ambient=0.2)
    assert plain.warnings == ()
    np.testing.assert_allclose(render_reference(mapped), render_reference(plain), rtol=1e-12,
                               atol=1e-15)
    assert features_for(mapped).maps == ("ambient", "specular")


def test_a_shininess_map_scales_ns_by_its_channel(tmp_path):
    uniform(tmp_path, "ns.png", (51, 255, 0))  # r = 0.2, g = 1
    folder = tmp_path / "plain"
    folder.mkdir()
    base = "Kd 0.3 0.3 0.3\nKs 0.9 0.9 0.9\nNs 100\n"
    for option, n in (("-imfchan r ", 20.0), ("-imfchan g ", 100.0),
                      ("", 100 * (0.2126 * 0.2 + 0.7152))):  # luminance by default
        mapped = quad_scene(tmp_path, base + f"map_Ns {option}ns.png")
        plain = quad_scene(folder, base.replace("Ns 100", f"Ns {numbers([n])}"))
        np.testing.assert_allclose(render_reference(mapped), render_reference(plain),
                                   rtol=1e-12, atol=1e-15)


def test_mtl_offset_and_scale_move_the_lookup(tmp_path):
    # -s 0.5 -o 0.25: u' = 0.5 u + 0.25; the quad's u in [0, 2] reads [0.25, 1.25].
    iio.imwrite(tmp_path / "checker.png", CHECKER)
    scene = quad_scene(tmp_path, "Kd 1 1 1\nmap_Kd -s 0.5 0.5 -o 0.25 0 checker.png")
    material = next(m for m in scene.materials if m.name.endswith(":m"))
    assert material.map("diffuse").transform == (0.5, 0.0, 0.25, 0.0, 0.5, 0.0)
    assert features_for(scene).texture_transform
    # A scale of 0.5 is not whole: the face keeps the file's coordinates.
    assert scene.objects[0].texcoords.max() == 2.0
    unscaled = quad_scene(tmp_path, "Kd 1 1 1\nmap_Kd -s 2 2 checker.png")
    assert unscaled.objects[0].texcoords.max() == 2.0  # whole: moved (its min is already 0)


def test_gltf_texture_transform_is_the_specification_s_matrix():
    # KHR_texture_transform's own formula, in glTF's convention (v down),
    # against the six numbers in this renderer's (v up).
    offset, rotation, scale = (0.3, -0.7), 0.6, (2.0, 0.5)
    info = {"index": 0, "extensions": {"KHR_texture_transform": {
        "offset": list(offset), "rotation": rotation, "scale": list(scale)}}}
    reader = gltf._Reader({}, "t.gltf", None, None, 0)
    (a, b, c, d, e, f), texcoord = gltf._texture_transform(reader, info, "material 0")
    assert texcoord == 0
    uv = np.random.default_rng(3).random((50, 2))
    cos, sin = math.cos(rotation), math.sin(rotation)
    m = np.array([[1, 0, offset[0]], [0, 1, offset[1]], [0, 0, 1]]) @ \
        np.array([[cos, sin, 0], [-sin, cos, 0], [0, 0, 1]]) @ np.diag([scale[0], scale[1], 1])
    gltf_uv = np.c_[uv[:, 0], 1 - uv[:, 1], np.ones(len(uv))] @ m.T  # the file's v
    ours = np.c_[a * uv[:, 0] + b * uv[:, 1] + c, d * uv[:, 0] + e * uv[:, 1] + f]
    np.testing.assert_allclose(ours, np.c_[gltf_uv[:, 0], 1 - gltf_uv[:, 1]], atol=1e-12)


def _gltf_scene(folder, material: dict, images: dict, lights=True, precision="fp32"):
    write_gltf_quad(folder, material, images)
    data = {"render": {"width": 40, "height": 30, "precision": precision},
            "camera": {"position": [0.2, -0.3, 2.4], "look_at": [0, 0, 0]},
            "ambient": {"intensity": [0.1, 0.1, 0.1]},
            "lights": [{"type": "point", "position": [0.7, 0.9, 2.5]}] if lights else [],
            "objects": [{"type": "mesh", "file": "quad.gltf"}]}
    (folder / "scene.json").write_text(json.dumps(data))
    return load_scene(folder / "scene.json")


def test_gltf_emission_texture_masks_the_factor(tmp_path):
    # The factor is [1, 1, 1] and the texture black but for one channel:
    # only what the texture says glows.
    material = {"emissiveFactor": [1, 1, 1], "emissiveTexture": {"index": 0},
                "pbrMetallicRoughness": {"baseColorFactor": [0, 0, 0, 1]},
                "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 3}}}
    scene = _gltf_scene(tmp_path, material, {"glow.png": uniform_png((0, 0, 255))}, lights=False)
    pixels = quad_pixels(render_reference(scene))
    assert len(pixels) > 300
    np.testing.assert_allclose(pixels, np.broadcast_to([0, 0, 3.0], pixels.shape), rtol=1e-12)


def test_gltf_unreadable_emission_texture_is_no_emission(tmp_path):
    material = {"emissiveFactor": [1, 1, 1], "emissiveTexture": {"index": 0}}
    scene = _gltf_scene(tmp_path, material, {"glow.png": b"not an image"}, lights=False)
    assert any("renders without emission" in w for w in scene.warnings), scene.warnings
    assert all(m.emission == (0, 0, 0) for m in scene.materials)


def test_gltf_roughness_comes_from_the_green_channel_through_walter(tmp_path):
    material = {"pbrMetallicRoughness": {"roughnessFactor": 0.8,
                                         "metallicRoughnessTexture": {"index": 0}}}
    mapped = _gltf_scene(tmp_path, material, {"mr.png": uniform_png((255, 64, 255))})
    folder = tmp_path / "plain"
    folder.mkdir()
    plain = _gltf_scene(folder, {"pbrMetallicRoughness": {"roughnessFactor": 0.8 * 64 / 255}},
                        {})
    np.testing.assert_allclose(render_reference(mapped), render_reference(plain), rtol=1e-12,
                               atol=1e-15)
    assert features_for(mapped).maps == ("shininess",)


def test_gltf_specular_texture_s_alpha_weighs_ks(tmp_path):
    rgba = np.broadcast_to(np.array([255, 255, 255, 128], np.uint8), (2, 2, 4)).copy()
    material = {"extensions": {"KHR_materials_specular": {
        "specularFactor": 0.5, "specularTexture": {"index": 0}}}}
    mapped = _gltf_scene(tmp_path, material, {"w.png": iio.imwrite("<bytes>", rgba,
                                                                   extension=".png")})
    assert not mapped.warnings and features_for(mapped).maps == ("specular_weight",)
    folder = tmp_path / "plain"
    folder.mkdir()
    plain = _gltf_scene(folder, {"extensions": {"KHR_materials_specular": {
        "specularFactor": 0.5 * 128 / 255}}}, {})
    np.testing.assert_allclose(render_reference(mapped), render_reference(plain), rtol=1e-12,
                               atol=1e-15)


@requires_device
def test_the_specular_weight_map_alone_matches_the_reference(pocl_renderer, tmp_path):
    weights = np.concatenate([CHECKER, CHECKER[..., 1:2]], axis=-1)
    material = {"extensions": {"KHR_materials_specular": {"specularTexture": {"index": 0}}},
                "pbrMetallicRoughness": {"roughnessFactor": 0.3}}
    scene = _gltf_scene(tmp_path, material, {"w.png": iio.imwrite("<bytes>", weights,
                                                                  extension=".png")})
    assert features_for(scene).maps == ("specular_weight",)
    image = pocl_renderer.render(scene).image.astype(np.float64)  # its own build: that map alone
    ref = render_reference(scene)
    check_surface_image(image, ref, "fp32")
    assert len(np.unique(quad_pixels(ref).round(4), axis=0)) > 20  # the map shows


def test_gltf_specular_extension_scales_ks(tmp_path):
    material = {"extensions": {"KHR_materials_specular": {
        "specularFactor": 0.5, "specularColorFactor": [2, 1, 30],
        "specularColorTexture": {"index": 0}}}}
    scene = _gltf_scene(tmp_path, material, {"s.png": uniform_png((255, 128, 255))})
    m = next(m for m in scene.materials if m.maps)
    np.testing.assert_allclose(m.specular, [0.04, 0.02, 0.5])  # min(0.04 c, 1) * 0.5
    assert [slot for slot, _ in m.maps] == ["specular"]


# --------------------------------------------------------------------------
# The kernels against the reference: each map alone, then all of them with
# transforms, on every device and path


def all_maps_scene(folder, precision: str):
    iio.imwrite(folder / "checker.png", CHECKER)
    iio.imwrite(folder / "grey.png", CHECKER[..., 1])
    return quad_scene(folder, "Kd 0.9 0.9 0.9\nKa 0.5 0.5 0.5\nKs 0.7 0.7 0.7\nNs 60\nKe 0.3 0.2 "
                      "0.1\nmap_Kd -o 0.25 0.5 checker.png\nmap_Ka checker.png\n"
                      "map_Ks -s 1.5 0.75 checker.png\nmap_Ns -imfchan g grey.png\n"
                      "map_Ke -s 0.5 2 -o 0.1 0 checker.png\nnorm -bm 0.5 -o 0.3 0 checker.png\n"
                      "bump -bm 0.005 -s 0.5 1.5 grey.png", ambient=0.3, precision=precision,
                      size=(64, 48))


@requires_device
@pytest.mark.parametrize("slot", ["diffuse", *MTL_MAPS])
def test_each_map_alone_matches_the_reference(pocl_renderer, tmp_path, slot):
    iio.imwrite(tmp_path / "checker.png", CHECKER)
    statement = {"diffuse": "map_Kd", "ambient": "map_Ka", "specular": "map_Ks",
                 "shininess": "map_Ns", "emission": "map_Ke", "normal": "norm",
                 "bump": "bump -bm 0.01"}[slot]
    scene = quad_scene(tmp_path, "Kd 0.8 0.6 0.4\nKa 0.4 0.4 0.4\nKs 0.6 0.6 0.6\nNs 40\n"
                       f"Ke 0.2 0.3 0.4\n{statement} checker.png", ambient=0.3, size=(48, 36))
    features = features_for(scene)
    assert (features.textures, features.maps) == ((True, ()) if slot == "diffuse" else
                                                  (False, (slot,)))
    image = pocl_renderer.render(scene).image.astype(np.float64)  # its own build: that map alone
    ref = render_reference(scene)
    check_surface_image(image, ref, "fp32")
    assert len(np.unique(quad_pixels(ref).round(4), axis=0)) > 20  # the map shows


@requires_device
def test_every_map_with_transforms_matches_on_every_device_and_path(path_renderer, tmp_path):
    scene = all_maps_scene(tmp_path, "fp32")
    f = features_for(scene)
    assert f.textures and f.maps == MTL_MAPS and f.texture_transform
    check_surface_render(path_renderer, scene, "fp32")


@requires_device
def test_every_map_with_transforms_matches_in_fp64(first_renderer, tmp_path):
    skip_without_fp64(first_renderer)
    scene = all_maps_scene(tmp_path, "fp64")
    check_surface_render(first_renderer, scene, "fp64")


@requires_device
def test_a_gltf_with_every_map_and_a_rotation_matches(first_renderer, tmp_path):
    transform = {"KHR_texture_transform": {"offset": [0.2, 0.1], "rotation": 0.7,
                                           "scale": [1.5, 0.8]}}
    material = {"emissiveFactor": [0.5, 0.5, 0.5],
                "emissiveTexture": {"index": 0, "extensions": transform},
                "pbrMetallicRoughness": {"baseColorTexture": {"index": 0},
                                         "metallicRoughnessTexture": {"index": 0},
                                         "roughnessFactor": 0.6},
                "extensions": {"KHR_materials_specular": {"specularColorTexture": {"index": 0},
                                                          "specularTexture": {"index": 1}}}}
    checker = iio.imwrite("<bytes>", CHECKER, extension=".png")
    weights = np.concatenate([CHECKER, CHECKER[..., :1]], axis=-1)  # its alpha varies too
    scene = _gltf_scene(tmp_path, material, {"checker.png": checker, "weights.png": iio.imwrite(
        "<bytes>", weights, extension=".png")})
    assert features_for(scene).maps == ("specular", "shininess", "emission", "specular_weight")
    check_surface_render(first_renderer, scene, "fp32")


def _two_sets_quad(folder, info: dict, second_shift) -> None:
    """The quad glTF with TEXCOORD_1 = TEXCOORD_0 + second_shift (the
    file's convention), its base colour texture the checker by `info`."""
    first = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], "<f4")  # gltf_quad_buffers' TEXCOORD_0
    write_gltf_quad(folder, {"pbrMetallicRoughness": {"baseColorTexture": info}},
                    {"checker.png": iio.imwrite("<bytes>", CHECKER, extension=".png")},
                    {"TEXCOORD_1": first + np.asarray(second_shift, "<f4")})


def _two_sets_scene(folder, info, shift=(0.3, 0.15)):
    _two_sets_quad(folder, info, shift)
    data = {"render": {"width": 40, "height": 30},
            "camera": {"position": [0.2, -0.3, 2.4], "look_at": [0, 0, 0]},
            "ambient": {"intensity": [0.1, 0.1, 0.1]},
            "lights": [{"type": "point", "position": [0.7, 0.9, 2.5]}],
            "objects": [{"type": "mesh", "file": "quad.gltf"}]}
    (folder / "scene.json").write_text(json.dumps(data))
    return load_scene(folder / "scene.json")


def test_a_texture_on_texcoord_1_reads_the_second_set(tmp_path):
    # TEXCOORD_1 is TEXCOORD_0 moved by (0.3, 0.15): a texture on it looks as
    # one on TEXCOORD_0 whose KHR_texture_transform offsets it so.
    second = _two_sets_scene(tmp_path, {"index": 0, "texCoord": 1})
    assert features_for(second).texcoords1
    (tmp_path / "moved").mkdir()
    moved = _two_sets_scene(tmp_path / "moved", {"index": 0, "extensions": {
        "KHR_texture_transform": {"offset": [0.3, 0.15]}}})
    assert not features_for(moved).texcoords1
    # (the file's float32 coordinates round the moved set by ~1e-8: 1e-7 of colour)
    np.testing.assert_allclose(render_reference(second), render_reference(moved), atol=1e-6)
    assert not np.allclose(render_reference(second), render_reference(
        _two_sets_scene(tmp_path / "moved", {"index": 0})), atol=1e-3)  # and not the first set


@requires_device
def test_texcoord_1_matches_the_reference(first_renderer, tmp_path):
    scene = _two_sets_scene(tmp_path, {"index": 0, "texCoord": 1})
    check_surface_render(first_renderer, scene, "fp32")
    own = first_renderer.render(scene).image.astype(np.float64)  # its own build: TEXCOORD_1 alone
    check_surface_image(own, render_reference(scene), "fp32")


@pytest.mark.parametrize("scale", [0.0, 1e30])
def test_a_texture_transform_of_scale_0_or_1e30_renders_finite_or_says_why(tmp_path, scale):
    info = {"index": 0, "extensions": {"KHR_texture_transform": {"scale": [scale, scale]}}}
    material = {"pbrMetallicRoughness": {"baseColorTexture": info}}
    scene = _gltf_scene(tmp_path, material, {"checker.png": iio.imwrite(
        "<bytes>", CHECKER, extension=".png")})
    image = render_reference(scene)
    assert np.isfinite(image).all()
    if scale == 0:  # every point reads the texture at (0, 0): one colour, lit alike
        assert not scene.warnings and scene.materials[-1].maps
    else:  # past the bound: the texture is unusable, said in one line, untextured
        (warning,) = scene.warnings
        assert "KHR_texture_transform: offset, rotation and scale must be at most 1e+12" in \
            warning and warning.endswith("renders untextured")
        assert not any(m.maps for m in scene.materials)
