"""Normal and bump maps (docs/scene-format.md, "Normal and bump maps"): MTL
`norm`, `bump` / `map_bump` with -bm, glTF normalTexture with its scale
and TANGENT, and the computed tangent frames (meshes/tangents.py). Each
against closed forms, and the kernels against the reference.

Closed forms use maps of one colour (a constant normal) or of a linear
ramp read inside its texels (a constant slope), on a flat quad, whose
frame is known: the reference within 1e-12 (1e-6 where a file's float32
TANGENT enters). The kernels against
the reference: as test_maps.py, fp32 PSNR >= 60 dB with at most 0.1 % of
pixels off by 1/255 (a lookup on a texel edge may fall to either side in
fp32, and a bump's slope changes there), fp64 within 1e-9.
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
from pycl_render.errors import SceneError
from pycl_render.kernel.features import features_for
from pycl_render.meshes.tangents import mesh_tangents
from pycl_render.reference.renderer import (
    primary_ray,
    render_reference_passes,
)

# A quad facing +z whose texture coordinates run along x and y, inside
# [0.25, 0.75] (no lookup wraps): dP/du = dP/dv = 4 units per unit of uv.
QUAD_OBJ = ("mtllib quad.mtl\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\n"
            "vt 0.25 0.25\nvt 0.75 0.25\nvt 0.75 0.75\nvt 0.25 0.75\nusemtl m\nf 1/1 2/2 3/3 4/4\n")
LIGHT = [0.4, 0.9, 2.5]


def write_scene(folder, mesh: str, *, precision="fp32", size=(40, 30), light=LIGHT,
                passes=("normal",)) -> object:
    data = {"render": {"width": size[0], "height": size[1], "precision": precision,
                       "passes": list(passes)},
            "camera": {"position": [0.1, -0.2, 2.4], "look_at": [0, 0, 0]},
            "lights": [{"type": "point", "position": light}],
            "objects": [{"type": "mesh", "file": mesh}]}
    (folder / "scene.json").write_text(json.dumps(data))
    return load_scene(folder / "scene.json")


def quad_scene(folder, mtl: str, **options):
    (folder / "quad.mtl").write_text("newmtl m\n" + mtl + "\n")
    (folder / "quad.obj").write_text(QUAD_OBJ)
    return write_scene(folder, "quad.obj", **options)


def uniform(folder, name: str, rgb) -> str:
    iio.imwrite(folder / name, np.broadcast_to(np.array(rgb, np.uint8), (2, 2, 3)).copy())
    return name


def on_quad(passes) -> np.ndarray:
    """The normal pass's pixels that see the quad (the misses' normal is 0)."""
    n = passes["normal"].reshape(-1, 3)
    return n[np.abs(n).sum(axis=1) > 0]


def unit(v) -> np.ndarray:
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v)


def decoded(rgb) -> np.ndarray:
    return np.asarray(rgb, np.float64) / 255 * 2 - 1


# --------------------------------------------------------------------------
# Closed forms


def test_a_constant_normal_map_tilts_a_flat_quad_by_its_frame(tmp_path):
    # T = +x (dP/du), B = +y (dP/dv), N = +z: the mapped normal is the
    # texel's (2c - 1), its x and y times -bm, in that frame.
    uniform(tmp_path, "n.png", (200, 90, 230))
    scene = quad_scene(tmp_path, "Kd 0.8 0.8 0.8\nnorm -bm 0.5 n.png")
    assert features_for(scene).maps == ("normal",) and not scene.warnings
    image, passes = render_reference_passes(scene)
    t = decoded((200, 90, 230)) * [0.5, 0.5, 1]
    normals = on_quad(passes)
    assert len(normals) > 500
    np.testing.assert_allclose(normals, np.broadcast_to(unit(t), normals.shape), atol=1e-12)


def test_the_frame_follows_the_map_s_own_transform(tmp_path):
    # -s -1 1: the map's u runs along -x, so its x does: T = -x, and the
    # frame's sign turns with it (B = +y, along v, as before).
    uniform(tmp_path, "n.png", (200, 90, 230))
    scene = quad_scene(tmp_path, "Kd 0.8 0.8 0.8\nnorm -s -1 1 n.png")
    normals = on_quad(render_reference_passes(scene)[1])
    want = unit(decoded((200, 90, 230)) * [-1, 1, 1])
    np.testing.assert_allclose(normals, np.broadcast_to(want, normals.shape), atol=1e-12)


def test_the_mapped_normal_lights_the_colour_without_acne(tmp_path):
    # Strongly tilted, the mapped normal still lights every point that faces
    # the light through it, as kd max(N.L, 0) says: shadow rays leave from
    # the geometric surface, which does not change.
    uniform(tmp_path, "n.png", (250, 128, 140))
    scene = quad_scene(tmp_path, "Kd 1 1 1\nnorm n.png", size=(48, 36))
    image, passes = render_reference_passes(scene)
    hit = np.abs(passes["normal"]).sum(axis=-1) > 0
    n = passes["normal"][hit]
    # each pixel's one sample: its ray meets the quad's plane z = 0
    o, d = primary_ray(scene, np.flatnonzero(hit.ravel()), 0)
    p = o - (o[:, 2] / d[:, 2])[:, None] * d
    to_light = np.asarray(LIGHT) - p
    dist = np.linalg.norm(to_light, axis=1)
    ndotl = np.einsum("ij,ij->i", n, to_light / dist[:, None])
    want = np.maximum(ndotl, 0)  # attenuation 1, intensity 1, no ambient
    np.testing.assert_allclose(image[hit][:, 0], want, atol=1e-9)
    assert (ndotl > 0).mean() > 0.3 and (ndotl < 0).mean() > 0.1  # both sides of the terminator


def test_a_bump_ramp_tilts_the_quad_by_its_slope(tmp_path):
    # A 16-texel ramp in u, 8 grey levels a texel: within the texels the
    # blend's slope is dh/du = 16 * 8 / 255 per unit of u, times -bm. With
    # dP/du = 4 x, dP/dv = 4 y: N = normalize((4, 0, g) x (0, 4, 0)) = (-g, 0, 4).
    row = np.arange(16, dtype=np.uint8)[None, :] * 8 + 40
    iio.imwrite(tmp_path / "ramp.png", np.repeat(row, 4, axis=0))
    bm = 0.3
    scene = quad_scene(tmp_path, f"Kd 0.8 0.8 0.8\nbump -bm {bm} ramp.png")
    assert features_for(scene).maps == ("bump",)
    _, passes = render_reference_passes(scene)
    g = bm * 16 * 8 / 255
    normals = on_quad(passes)
    np.testing.assert_allclose(normals, np.broadcast_to(unit([-g, 0, 4]), normals.shape),
                               atol=1e-12)


def test_map_bump_and_bump_are_one_map_whose_default_strength_is_1(tmp_path):
    row = np.arange(16, dtype=np.uint8)[None, :] * 8
    iio.imwrite(tmp_path / "ramp.png", np.repeat(row, 4, axis=0))
    a = render_reference_passes(quad_scene(tmp_path, "map_bump ramp.png"))[1]["normal"]
    b = render_reference_passes(quad_scene(tmp_path, "bump -bm 1 ramp.png"))[1]["normal"]
    np.testing.assert_array_equal(a, b)
    assert np.abs(on_quad({"normal": a})[:, 0]).min() > 0.1  # tilted


def gltf_scene(folder, material, images, tangents=None, node=None, **options):
    """The glTF quad facing +z (its NORMAL, and TANGENT where given) in
    write_scene's scene."""
    attributes = {"NORMAL": [[0, 0, 1]] * 4}
    if tangents is not None:
        attributes["TANGENT"] = tangents
    return write_scene(folder, write_gltf_quad(folder, material, images, attributes, node),
                       **options)


def test_gltf_normal_texture_with_its_scale_and_computed_tangents(tmp_path):
    # glTF's v runs down the image, this renderer's up: the computed frame
    # is T = +x, B = +y (the image's up, glTF's "+Y is up") on the quad
    # whose file v runs down as its y runs up.
    material = {"normalTexture": {"index": 0, "scale": 0.7}}
    scene = gltf_scene(tmp_path, material, {"n.png": uniform_png((90, 200, 220))})
    assert not scene.warnings and features_for(scene).maps == ("normal",)
    normals = on_quad(render_reference_passes(scene)[1])
    want = unit(decoded((90, 200, 220)) * [0.7, 0.7, 1])
    np.testing.assert_allclose(normals, np.broadcast_to(want, normals.shape), atol=1e-12)


def test_gltf_tangent_attribute_is_the_frame(tmp_path):
    # TANGENT (0, 1, 0, -1): T = +y, B = -(N x T) = -(z x y) = +x.
    material = {"normalTexture": {"index": 0}}
    scene = gltf_scene(tmp_path, material, {"n.png": uniform_png((90, 200, 220))},
                       tangents=[[0, 1, 0, -1]] * 4)
    normals = on_quad(render_reference_passes(scene)[1])
    x, y, z = decoded((90, 200, 220))
    np.testing.assert_allclose(normals, np.broadcast_to(unit([y, x, z]), normals.shape),
                               atol=1e-6)  # the file's float32 tangents


@pytest.mark.parametrize("given", [False, True])
def test_a_mirrored_model_mirrors_its_mapped_normals(tmp_path, given):
    # Mirrored in x by its node's scale, the surface and its bumps are the
    # mirror image: N = M N_unmirrored, whether the frame is the file's
    # TANGENT or computed.
    material = {"normalTexture": {"index": 0}}
    tangents = [[0, 1, 0, -1]] * 4 if given else None
    x, y, z = decoded((90, 200, 220))
    want = unit([y, x, z] if given else [x, y, z]) * [-1, 1, 1]
    scene = gltf_scene(tmp_path, material, {"n.png": uniform_png((90, 200, 220))},
                       tangents=tangents, node={"scale": [-1, 1, 1]})
    normals = on_quad(render_reference_passes(scene)[1])
    np.testing.assert_allclose(normals, np.broadcast_to(want, normals.shape), atol=1e-6)


@pytest.mark.parametrize("tangents, message", [
    ([[1, 0, 0, 1]] * 3, "TANGENT has 3 elements, POSITION 4"),
    ([[1, 0, 0, 1]] * 3 + [[math.nan, 0, 0, 1]], "TANGENT: number 3 is not finite")])
def test_a_bad_tangent_attribute_is_one_line_naming_the_file(tmp_path, tangents, message):
    with pytest.raises(SceneError, match=f"quad.gltf: .*{message}"):
        gltf_scene(tmp_path, {"normalTexture": {"index": 0}},
                   {"n.png": uniform_png((128, 128, 255))}, tangents=tangents)


def test_a_normal_scale_past_its_bound_is_a_warning_and_no_map(tmp_path):
    scene = gltf_scene(tmp_path, {"normalTexture": {"index": 0, "scale": 1e30}},
                       {"n.png": uniform_png((128, 128, 255))})
    (warning,) = scene.warnings
    assert "normalTexture: 'scale' must be a number of at most 1e+06 in size" in warning
    assert not any(m.maps for m in scene.materials)
    (tmp_path / "mtl").mkdir()
    uniform(tmp_path / "mtl", "n.png", (128, 128, 255))
    scene = quad_scene(tmp_path / "mtl", "norm -bm 1e30 n.png")
    assert any("norm: -bm past 1e+06 in size: the map is ignored" in w for w in scene.warnings)


# --------------------------------------------------------------------------
# Tangent frames (MikkTSpace's core)


def grid(n: int = 4, mirror: bool = False):
    """A flat n x n grid of triangles in z = 0 with uv = (x, y) (or (-x, y))."""
    xs = np.arange(n + 1, dtype=np.float64)
    faces = []
    for i in range(n):
        for j in range(n):
            a, b, c, d = (i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)
            faces += [(a, b, c), (a, c, d)]
    corners = np.array([[[xs[x], xs[y], 0.0] for x, y in f] for f in faces])
    uv = corners[..., :2].copy()
    if mirror:
        uv[..., 0] *= -1
    return corners, uv


def test_tangents_follow_du_and_the_sign_follows_the_orientation():
    corners, uv = grid()
    t = mesh_tangents(corners, None, uv)
    np.testing.assert_allclose(t, np.broadcast_to([1, 0, 0, 1], t.shape), atol=1e-12)
    corners, uv = grid(mirror=True)
    t = mesh_tangents(corners, None, uv)  # u runs along -x: B = -(z x -x) = +y, along v
    np.testing.assert_allclose(t, np.broadcast_to([-1, 0, 0, -1], t.shape), atol=1e-12)


def test_tangents_on_a_sphere_are_unit_orthogonal_to_the_normal_and_shared():
    corners, normals, uv = uv_sphere_faces(12, 8)
    t = mesh_tangents(corners, normals, uv)
    frame = t[..., :3]
    lengths = np.linalg.norm(frame, axis=-1)
    ok = lengths > 0
    assert ok.mean() > 0.9  # the poles' corners, whose uv collapse, may have none
    np.testing.assert_allclose(lengths[ok], 1, atol=1e-12)
    assert np.abs(np.einsum("...k,...k->...", frame, normals))[ok].max() < 1e-12
    # along +u: the sphere's east, d/dphi of (sin t cos phi, ., -sin t sin phi) = (z, 0, -x)
    east = np.stack([corners[..., 2], np.zeros(corners.shape[:2]), -corners[..., 0]], axis=-1)
    east_ok = ok & (np.linalg.norm(east, axis=-1) > 0.3)
    cos = np.einsum("ik,ik->i", frame[east_ok], unit_rows(east[east_ok]))
    assert cos.min() > 0.95
    # a vertex shared by faces (same position, normal and uv) has one tangent
    keys = np.concatenate([corners, normals, uv], axis=-1).reshape(-1, 8).round(12)
    _, index = np.unique(keys, axis=0, return_inverse=True)
    flat = frame.reshape(-1, 3)
    for k in np.unique(index.ravel())[:40]:
        rows = flat[index.ravel() == k]
        np.testing.assert_allclose(rows, np.broadcast_to(rows[0], rows.shape), atol=1e-12)


def unit_rows(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def uv_sphere_faces(columns: int, rows: int):
    """A unit UV sphere's faces: corners, their normals (= positions) and uv
    (u = phi / 2 pi around +y, v = theta / pi from the south pole), (T, 3, k)."""
    def point(i, j):
        phi, theta = 2 * math.pi * i / columns, math.pi * j / rows
        p = [math.sin(theta) * math.cos(phi), -math.cos(theta), -math.sin(theta) * math.sin(phi)]
        return p, [i / columns, j / rows]

    corners, uvs = [], []
    for i in range(columns):
        for j in range(rows):
            quad = [point(i, j), point(i + 1, j), point(i + 1, j + 1), point(i, j + 1)]
            for tri in ((0, 1, 2), (0, 2, 3)):
                ps = [quad[k] for k in tri]
                if np.linalg.norm(np.cross(np.subtract(ps[1][0], ps[0][0]),
                                           np.subtract(ps[2][0], ps[0][0]))) < 1e-9:
                    continue  # the poles' collapsed triangles
                corners.append([p for p, _ in ps])
                uvs.append([uv for _, uv in ps])
    corners = np.array(corners)
    return corners, corners / np.linalg.norm(corners, axis=-1, keepdims=True), np.array(uvs)


def numbers(values) -> str:
    """Floats for an OBJ line, exactly (repr of Python floats)."""
    return " ".join(repr(float(v)) for v in values)


def sphere_obj(folder, mtl: str, columns: int = 24, rows: int = 12) -> str:
    corners, normals, uv = uv_sphere_faces(columns, rows)
    lines = ["mtllib sphere.mtl", "usemtl m"]
    for k, (c, n, t) in enumerate(zip(corners, normals, uv, strict=True)):
        lines += ["v " + numbers(p) for p in c] + ["vn " + numbers(p) for p in n]
        lines += ["vt " + numbers(p) for p in t]
        i = 3 * k + 1
        lines.append(f"f {i}/{i}/{i} {i + 1}/{i + 1}/{i + 1} {i + 2}/{i + 2}/{i + 2}")
    (folder / "sphere.obj").write_text("\n".join(lines) + "\n")
    (folder / "sphere.mtl").write_text("newmtl m\n" + mtl + "\n")
    return "sphere.obj"


def test_faces_whose_texture_coordinates_have_no_area_are_counted_and_finite(tmp_path):
    uniform(tmp_path, "n.png", (250, 40, 200))
    (tmp_path / "quad.mtl").write_text("newmtl m\nnorm n.png\nbump n.png\n")
    (tmp_path / "quad.obj").write_text(
        "mtllib quad.mtl\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nvt 0.5 0.5\n"
        "usemtl m\nf 1/1 2/1 3/1 4/1\n")  # every corner at one texture point
    scene = write_scene(tmp_path, "quad.obj")
    (warning,) = scene.warnings
    assert "2 faces with normal or bump maps whose texture coordinates give no tangent " \
           "frame (no area): they use their interpolated normal" in warning
    normals = on_quad(render_reference_passes(scene)[1])
    np.testing.assert_allclose(normals, np.broadcast_to([0, 0, 1], normals.shape), atol=1e-12)


# --------------------------------------------------------------------------
# Bad maps render finite pixels


@pytest.mark.parametrize("image", ["grey", "below", "zero"])
def test_odd_normal_maps_render_finite(tmp_path, image):
    # a one-channel map (x = y = z = 2g - 1), a map pointing below the
    # surface (z = -1), and (128, 128, 128) scaled by 0 (nearly zero)
    if image == "grey":
        iio.imwrite(tmp_path / "n.png", np.full((2, 2), 30, np.uint8))
        mtl = "norm n.png"
    elif image == "below":
        uniform(tmp_path, "n.png", (128, 128, 0))
        mtl = "norm n.png"
    else:
        uniform(tmp_path, "n.png", (128, 128, 128))
        mtl = "norm -bm 0 n.png"
    scene = quad_scene(tmp_path, "Kd 0.8 0.8 0.8\nKs 0.5 0.5 0.5\nNs 20\n" + mtl)
    image_out, passes = render_reference_passes(scene)
    assert np.isfinite(image_out).all() and np.isfinite(passes["normal"]).all()
    lengths = np.linalg.norm(on_quad(passes), axis=1)
    np.testing.assert_allclose(lengths, 1, atol=1e-12)


# --------------------------------------------------------------------------
# The kernels against the reference


def normal_texture(size: int) -> np.ndarray:
    """A size x size normal map of random tilts up to about 45 degrees, as
    bakers write them (z up, blue)."""
    xy = np.random.default_rng(29).uniform(-0.7, 0.7, (size, size, 2))
    z = np.sqrt(np.maximum(1 - (xy ** 2).sum(axis=-1), 0.05))[..., None]
    return np.round((np.concatenate([xy, z], axis=-1) + 1) / 2 * 255).astype(np.uint8)


def sphere_scene(folder, precision="fp32", passes=()):
    """A smooth UV sphere with a normal map and a bump map: computed
    tangents on a curved surface, both maps on one material. Without
    passes, its surfaces_build is the other surface tests' (one build a
    device and path)."""
    iio.imwrite(folder / "normals.png", normal_texture(8))
    iio.imwrite(folder / "grey.png", CHECKER[..., 0])
    mesh = sphere_obj(folder, "Kd 0.8 0.7 0.6\nKs 0.5 0.5 0.5\nNs 30\n"
                              "norm -bm 0.6 normals.png\nbump -bm 0.002 -s 2 1 grey.png")
    return write_scene(folder, mesh, precision=precision, size=(64, 48), passes=passes)


@requires_device
def test_normal_and_bump_maps_match_on_every_device_and_path(path_renderer, tmp_path):
    scene = sphere_scene(tmp_path)
    assert features_for(scene).maps == ("normal", "bump")
    check_surface_render(path_renderer, scene, "fp32")


@requires_device
def test_normal_and_bump_maps_match_in_fp64(first_renderer, tmp_path):
    skip_without_fp64(first_renderer)
    scene = sphere_scene(tmp_path, "fp64")
    check_surface_render(first_renderer, scene, "fp64")


@requires_device
def test_the_kernels_normal_pass_is_the_mapped_normal(pocl_renderer, tmp_path):
    scene = sphere_scene(tmp_path, passes=("normal",))
    _, passes = render_reference_passes(scene)
    out = pocl_renderer.render(scene)  # its own build
    hit = np.abs(passes["normal"]).sum(axis=-1) > 0
    off = np.abs(out.passes["normal"] - passes["normal"]).max(axis=-1)[hit]
    assert (off < 1e-3).mean() > 0.99 and np.isfinite(out.passes["normal"]).all()


@requires_device
def test_a_gltf_normal_texture_on_its_tangents_in_its_own_build(pocl_renderer, tmp_path):
    # (each MTL map alone: test_maps.py's test_each_map_alone_matches_the_reference)
    checker = iio.imwrite("<bytes>", CHECKER, extension=".png")
    scene = gltf_scene(tmp_path, {"normalTexture": {"index": 0, "scale": 0.8}},
                       {"checker.png": checker}, tangents=[[0.6, 0.8, 0, -1]] * 4, size=(48, 36))
    assert features_for(scene).maps == ("normal",)
    ref, passes = render_reference_passes(scene)
    out = pocl_renderer.render(scene)  # its own build: the normal map alone
    check_surface_image(out.image.astype(np.float64), ref, "fp32")
    assert len(np.unique(on_quad(passes).round(4), axis=0)) > 5  # the map shows
