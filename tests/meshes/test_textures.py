"""Diffuse textures: MTL map_Kd with the file's vt,
decoded with imageio from sRGB to linear, sampled bilinear and wrapping
the same way by the kernels and the reference, compiled only into
programs whose scenes have textures; unusable files are warnings."""

from __future__ import annotations

import dataclasses
import io
import json
import re
import struct
import zlib

import imageio.v3 as iio
import numpy as np
import pytest
from conftest import CHECKER, SCENES, fraction_off, requires_device

from pycl_render import load_scene
from pycl_render.errors import SceneError
from pycl_render.kernel.features import features_for
from pycl_render.kernel.layout import struct_dtype
from pycl_render.meshes.textures import (
    SRGB_TO_LINEAR,
    Texture,
    TextureError,
    decode,
    sample,
    to_rgba8,
)
from pycl_render.reference.renderer import render_reference


def test_srgb_decoding_is_the_standard_curve():
    assert SRGB_TO_LINEAR[0] == 0 and SRGB_TO_LINEAR[255] == pytest.approx(1.0, abs=1e-15)
    assert SRGB_TO_LINEAR[10] == pytest.approx(10 / 255 / 12.92)  # the linear toe
    assert SRGB_TO_LINEAR[128] == pytest.approx(0.2158605, abs=1e-7)
    assert (np.diff(SRGB_TO_LINEAR) > 0).all()


def test_sampling_is_bilinear_wrapping_and_v_up():
    t = Texture("t.png", np.concatenate([CHECKER, np.full((2, 3, 1), 255, np.uint8)], axis=2))
    linear = SRGB_TO_LINEAR[CHECKER]
    # Texel centres: u = (x + 0.5) / 3, v = 1 - (y + 0.5) / 2 (row 0 is the image's top).
    for y in range(2):
        for x in range(3):
            uv = np.array([[(x + 0.5) / 3, 1 - (y + 0.5) / 2]])
            np.testing.assert_allclose(sample(t, uv)[0], linear[y, x], atol=1e-15)
            np.testing.assert_allclose(sample(t, uv + [[2, -3]])[0], linear[y, x], atol=1e-14)
    # Halfway between two texels of a row: their mean in linear light.
    np.testing.assert_allclose(sample(t, np.array([[1 / 3, 0.75]]))[0],
                               (linear[0, 0] + linear[0, 1]) / 2, atol=1e-15)
    # Across the wrap: the last column blends with the first.
    np.testing.assert_allclose(sample(t, np.array([[0.0, 0.75]]))[0],
                               (linear[0, 2] + linear[0, 0]) / 2, atol=1e-15)


def _png_of_size(width: int, height: int) -> bytes:
    """A 1x1 PNG whose header claims width x height (its CRC mended)."""
    data = bytearray(iio.imwrite("<bytes>", np.zeros((1, 1, 3), np.uint8), extension=".png"))
    ihdr = data.index(b"IHDR")
    data[ihdr + 4:ihdr + 12] = struct.pack(">II", width, height)
    crc = zlib.crc32(bytes(data[ihdr:ihdr + 17]))
    data[ihdr + 17:ihdr + 21] = struct.pack(">I", crc)
    return bytes(data)


def test_decoding_kinds_of_images_and_refusing_huge_ones():
    rgb = iio.imwrite("<bytes>", CHECKER, extension=".png")
    np.testing.assert_array_equal(decode(rgb, "a.png").texels[..., :3], CHECKER)
    grey = decode(iio.imwrite("<bytes>", CHECKER[..., 0], extension=".png"), "g.png")
    np.testing.assert_array_equal(grey.texels[..., 1], CHECKER[..., 0])
    deep = decode(iio.imwrite("<bytes>", CHECKER[..., 1].astype(np.uint16) * 257,
                              extension=".png"), "d.png")  # 16-bit grey
    np.testing.assert_array_equal(deep.texels[..., 2], CHECKER[..., 1])
    jpeg = decode(iio.imwrite("<bytes>", np.repeat(np.repeat(CHECKER, 8, 0), 8, 1),
                              extension=".jpg"), "j.jpg")
    assert jpeg.width == 24 and jpeg.height == 16
    with pytest.raises(TextureError, match="20000x10 texels: more than the limit"):
        decode(_png_of_size(20000, 10), "wide.png")
    with pytest.raises(TextureError, match="more texels than the limit"):
        decode(_png_of_size(70000, 70000), "bomb.png")
    with pytest.raises(TextureError, match="not an image"):
        decode(b"GIF? no", "x.png")
    # An animated GIF: its first frame only (all frames stacked would pass
    # the size checked from the header).
    frames = np.repeat(np.repeat(CHECKER[None], 40, axis=0), 4, axis=1)
    frames[1:, 0, 0] = 0
    gif = decode(iio.imwrite("<bytes>", frames, extension=".gif"), "a.gif")
    assert gif.texels.shape == (8, 3, 4)


def textured_scene(folder, map_line="map_Kd checker.png", precision="fp32", uv_scale=1.0):
    iio.imwrite(folder / "checker.png", CHECKER)
    (folder / "quad.mtl").write_text(f"newmtl checkered\nKd 1 1 1\nKa 0.5 0.5 0.5\n{map_line}\n")
    s = uv_scale
    (folder / "quad.obj").write_text(
        "mtllib quad.mtl\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\n"
        f"vt 0 0\nvt {s} 0\nvt {s} {s}\nvt 0 {s}\nusemtl checkered\nf 1/1 2/2 3/3 4/4\n")
    data = {"render": {"width": 60, "height": 40, "precision": precision},
            "camera": {"position": [0.3, -0.4, 2.6], "look_at": [0, 0, 0]},
            "ambient": {"intensity": [0.1, 0.1, 0.1]},
            "lights": [{"type": "point", "position": [1, 1, 3]}],
            "objects": [{"type": "mesh", "file": "quad.obj"}]}
    path = folder / "scene.json"
    path.write_text(json.dumps(data))
    return load_scene(path)


def test_a_textured_mesh_has_its_texture_and_the_build_its_code(tmp_path):
    scene = textured_scene(tmp_path)
    assert scene.warnings == () and len(scene.textures) == 1
    material = next(m for m in scene.materials if m.name.endswith("checkered"))
    assert material.texture == 0 and scene.objects[0].texcoords.shape == (2, 3, 2)
    options = dataclasses.replace(features_for(scene), lanes=8).build_options()
    assert "-DPR_HAS_TEXTURES=1" in options
    untextured = dataclasses.replace(features_for(textured_scene(tmp_path, map_line="")), lanes=8)
    assert "-DPR_HAS_TEXTURES=0" in untextured.build_options()


def test_unusable_textures_are_warnings(tmp_path):
    scene = textured_scene(tmp_path, map_line="map_Kd missing.png")
    assert len(scene.warnings) == 1 and "missing.png: no such file" in scene.warnings[0]
    assert "line 4: map_Kd is ignored" in scene.warnings[0]
    assert all(m.texture == -1 for m in scene.materials)
    (tmp_path / "junk.png").write_bytes(b"not an image")
    scene = textured_scene(tmp_path, map_line="map_Kd junk.png")
    assert "map_Kd 'junk.png': not an image" in scene.warnings[0]


def test_an_unlit_material_reads_no_texture(tmp_path):
    # illum 0 draws its colour unlit and no texture (spec): the file is not
    # even read, so a missing one warns of nothing, and nothing is uploaded.
    scene = textured_scene(tmp_path, map_line="illum 0\nmap_Kd missing.png")
    assert scene.warnings == () and scene.textures == ()
    assert features_for(scene).textures is False


def test_texture_coordinates_count_only_where_a_texture_applies(tmp_path):
    from pycl_render.kernel.memory import estimate

    with_texture = estimate(textured_scene(tmp_path), "fp32", band_pixels=1024)
    without = estimate(textured_scene(tmp_path, map_line=""), "fp32", band_pixels=1024)
    # the same mesh with its vt lines: coordinates and texels only with the texture
    assert without.device["scene"] < with_texture.device["scene"]
    assert with_texture.device["scene"] - without.device["scene"] == \
        CHECKER.size // 3 * 4 + 2 * struct_dtype("pr_texcoords", "fp32").itemsize


def test_float_images_are_read_as_zero_to_one():
    texels = to_rgba8(np.full((2, 2, 3), 0.5, np.float32))
    assert (texels[..., :3] == 128).all() and (texels[..., 3] == 255).all()


@requires_device
@pytest.mark.parametrize("precision", ["fp32", "fp64"])
def test_kernels_and_reference_agree_on_a_textured_scene(first_renderer, tmp_path, precision):
    scene = textured_scene(tmp_path, precision=precision, uv_scale=2.5)  # wraps 2.5 times
    ref = render_reference(scene)
    image = first_renderer.render(scene).image.astype(np.float64)
    tolerance = 1e-9 if precision == "fp64" else 1e-4
    assert np.abs(image - ref).max() < tolerance
    # The texture shows: the quad's pixels take many colours, red ones among them.
    quad = ref[ref.sum(axis=-1) > 0]
    assert len(np.unique(quad.round(3), axis=0)) > 50
    assert (quad[:, 0] > 2 * quad[:, 2]).any() and (quad[:, 2] > 2 * quad[:, 0]).any()


@requires_device
def test_the_shipped_textured_scene_matches_the_reference(first_renderer):
    scene = load_scene(SCENES / "mtl_textures.toml").with_render(width=96, height=60,
                                                                  samples=1)
    assert features_for(scene).textures and scene.warnings == ()
    ref = render_reference(scene)
    for precision in ("fp64", "fp32"):
        image = first_renderer.render(scene.with_render(precision=precision)).image
        if precision == "fp64":
            assert np.mean(np.abs(image - ref).max(axis=-1) > 1e-9) <= 0.0005
        else:
            assert fraction_off(image.astype(np.float64), ref) <= 0.001


# Issue 22: decoding after the memory check, corrupt data refused, every
# 16-bit layout rounded, CMYK converted.


def _png(pixels: np.ndarray, interlaced: bool = False) -> bytes:
    """A PNG of (H, W[, C]) uint8 or uint16 pixels (1-4 channels), each row
    unfiltered; Adam7-interlaced on request (Pillow writes neither 16-bit
    colour nor interlacing)."""
    if pixels.ndim == 2:
        pixels = pixels[..., None]
    height, width, channels = pixels.shape
    depth = 16 if pixels.dtype == np.uint16 else 8
    colour = {1: 0, 2: 4, 3: 2, 4: 6}[channels]
    samples = pixels.astype(">u2" if depth == 16 else np.uint8)
    passes = [(0, 0, 8, 8), (4, 0, 8, 8), (0, 4, 4, 8), (2, 0, 4, 4), (0, 2, 2, 4), (1, 0, 2, 2),
              (0, 1, 1, 2)] if interlaced else [(0, 0, 1, 1)]
    raw = b"".join(b"\x00" + row.tobytes() for x0, y0, dx, dy in passes
                   for row in samples[y0::dy, x0::dx] if row.size)

    def chunk(kind: bytes, body: bytes) -> bytes:
        crc = struct.pack(">I", zlib.crc32(kind + body))
        return struct.pack(">I", len(body)) + kind + body + crc

    header = struct.pack(">IIBBBBB", width, height, depth, colour, 0, 0, int(interlaced))
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(raw))
            + chunk(b"IEND", b""))


@pytest.mark.parametrize("channels", [1, 2, 3, 4])
@pytest.mark.parametrize("interlaced", [False, True])
def test_every_16_bit_layout_is_rounded_to_8_bits(channels, interlaced):
    rng = np.random.default_rng(channels)
    deep = rng.integers(0, 65536, (5, 9, channels)).astype(np.uint16)
    deep[0, 0] = 0x80FF  # 128.498 -> 128 (its high byte would say 128 too)
    deep[0, 1] = 0x7F80  # 127.5..: 127.49 -> 127
    deep[0, 2] = 0x8081  # 128.5019 -> 129, where the high byte says 128
    texels = decode(_png(deep, interlaced), "deep.png").texels
    want = np.rint(deep.astype(np.float64) * 255 / 65535).astype(np.uint8)
    colour = want[..., :3] if channels >= 3 else np.repeat(want[..., :1], 3, axis=2)
    np.testing.assert_array_equal(texels[..., :3], colour)
    alpha = want[..., -1] if channels in (2, 4) else 255  # kept, rounded alike (alpha maps)
    np.testing.assert_array_equal(texels[..., 3], np.broadcast_to(alpha, texels.shape[:2]))
    eight = decode(_png(deep.astype(np.uint8), interlaced), "eight.png").texels
    np.testing.assert_array_equal(eight[..., 0], deep[..., 0].astype(np.uint8))


def _jpeg_claiming(width: int, height: int) -> bytes:
    data = bytearray(iio.imwrite("<bytes>", np.full((8, 8, 3), 100, np.uint8), extension=".jpg"))
    frame = data.index(b"\xff\xc0")
    data[frame + 5:frame + 9] = struct.pack(">HH", height, width)
    return bytes(data)


def test_truncated_or_corrupt_pixel_data_is_refused_in_one_line():
    # An 8x8 JPEG whose header claims 16384x4096 decoded silently to grey
    # (917 MB); a PNG whose data is short decoded to black.
    with pytest.raises(SceneError, match=r"^s.toml: map_Kd: its pixel data is truncated "
                                         r"\(\d+ bytes cannot hold 16384x4096 texels\)$"):
        _ = decode(_jpeg_claiming(16384, 4096), "big.jpg", "s.toml: map_Kd").texels
    short = bytearray(_png(CHECKER))
    ihdr = short.index(b"IHDR")
    short[ihdr + 8:ihdr + 12] = struct.pack(">I", 40)  # 40 rows, data for 2
    short[ihdr + 17:ihdr + 21] = struct.pack(">I", zlib.crc32(bytes(short[ihdr:ihdr + 17])))
    with pytest.raises(SceneError, match=r"truncated or corrupt \(20 of 400 bytes\)$"):
        _ = decode(bytes(short), "short.png").texels
    cut = _png(np.repeat(CHECKER, 50, axis=0))
    with pytest.raises(SceneError, match="t.png: its pixel data is truncated or corrupt"):
        _ = decode(cut[:len(cut) // 2], "t.png").texels


def test_a_cmyk_jpeg_is_converted_to_rgb():
    from PIL import Image

    cmyk = np.zeros((16, 16, 4), np.uint8)
    cmyk[:, :8, 0] = 255  # cyan
    cmyk[:, 8:, 1] = 255  # magenta
    out = io.BytesIO()
    Image.fromarray(cmyk, "CMYK").save(out, format="JPEG", quality=100)
    texels = decode(out.getvalue(), "cmyk.jpg").texels.astype(int)
    assert (np.abs(texels[4, 2, :3] - [0, 255, 255]) <= 8).all()
    assert (np.abs(texels[4, 13, :3] - [255, 0, 255]) <= 8).all()


def test_textures_are_counted_from_their_headers_before_any_is_decoded(tmp_path):
    # 1 MB of PNGs took 1.7 GB and 27 s before --max-memory said no: now
    # the estimate counts their header's size and refuses with nothing decoded.
    from pycl_render.kernel.memory import estimate, refusal

    iio.imwrite(tmp_path / "big.png", np.zeros((1024, 2048, 3), np.uint8))
    plain = estimate(textured_scene(tmp_path, map_line=""), "fp32", band_pixels=1024)
    scene = textured_scene(tmp_path, map_line="map_Kd big.png")
    (texture,) = scene.textures
    assert "texels" not in texture.__dict__ and texture.nbytes == 1024 * 2048 * 4
    est = estimate(scene, "fp32", band_pixels=1024)
    assert est.host["textures"] == texture.nbytes and est.host["texture decoding"] > 0
    limit = plain.host_bytes + plain.device_bytes + texture.nbytes
    assert refusal("scene.json", plain, None, None, limit) is None
    why = refusal("scene.json", est, None, None, limit)
    assert why is not None and "more than --max-memory" in why
    assert "texels" not in texture.__dict__  # still not decoded
    assert texture.texels.shape == (1024, 2048, 4)
    assert estimate(scene, "fp32", band_pixels=1024).host["texture decoding"] == 0


def test_a_corrupt_texture_fails_the_render_naming_its_material(tmp_path):
    (tmp_path / "big.jpg").write_bytes(_jpeg_claiming(2048, 2048))
    scene = textured_scene(tmp_path, map_line="map_Kd big.jpg")
    assert scene.warnings == ()  # its header is fine
    with pytest.raises(SceneError) as info:
        render_reference(scene.with_render(width=8, height=6))
    assert re.search(r"scene.json: objects\[0\]\.file: quad.mtl: line 4: map_Kd 'big.jpg': its "
                     r"pixel data is truncated \(\d+ bytes cannot hold 2048x2048 texels\)$",
                     str(info.value))
