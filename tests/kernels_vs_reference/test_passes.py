"""Per-pixel passes: the kernels' against the NumPy
reference's, each computed on its own side, and both against closed forms.

Tolerances, and why (those of the colour, tests/kernels_vs_reference/test_kernels_vs_reference.py):
- ids (object, material) are equal at every pixel in fp64 on these scenes,
  none of whose pixel centres sees an edge two faces share at the same t
  (there either face may be named: docs/scene-format.md, "Passes"). In fp32, at most
  0.5 % of pixels may differ: where single precision decides a silhouette
  the other way for the centre sample, its whole id changes (none did on
  these scenes on PoCL and Intel's runtime: the margin is for other devices).
- float passes: fp64 within 1e-9 (depth and z relative, the others
  absolute) at all but 0.05 % of pixels; fp32 and fast math within 1e-4
  relative (depth, z; single precision's t carries a few ulps of the eye
  distance) and 1/255 absolute (normal, albedo, uv, as the colour) at all
  but 0.1 %: a silhouette sample decided the other way moves a mean by a
  whole sample's share. A pixel whose samples all miss is inf (depth, z)
  on both sides or counts as off.
"""

from __future__ import annotations

import dataclasses
from functools import cache

import numpy as np
import pytest
from conftest import SCENES, base_scene

from pycl_render import load_scene
from pycl_render.errors import SceneError
from pycl_render.kernel.features import features_for
from pycl_render.reference.renderer import ReferenceRenderer, primary_ray, render_reference_passes
from pycl_render.scene.arrays import camera_basis
from pycl_render.scene.load import scene_from_dict
from pycl_render.scene.passes import MISS_VALUES, PASS_DTYPES, PASSES, normalise, sum_layout

# spheres + plane + a triangle; a textured OBJ mesh; a smooth mesh
PASS_SCENES = ["showcase.toml", "mtl_textures.toml", "mesh_smooth.toml"]


def small(name: str, **changes):
    return load_scene(SCENES / name).with_render(width=96, height=60, passes=PASSES, **changes)


@cache
def reference(name: str) -> dict[str, np.ndarray]:
    return render_reference_passes(small(name))[1]


def shared_build(scene):
    """One build per mode for all three scenes: textures compiled in for all
    (a scene without them renders the same), the scene's model (phong)."""
    return dataclasses.replace(features_for(scene).generic(), textures=True)


def off_fraction(name: str, got: np.ndarray, want: np.ndarray, precision: str) -> float:
    """The fraction of pixels where pass `name` is off (module docstring)."""
    got = got.astype(np.float64)
    if got.ndim == 2:
        got, want = got[..., None], want[..., None]
    if name in ("object", "material"):
        return float(np.mean((got != want).any(axis=-1)))
    finite = np.isfinite(got) & np.isfinite(want)
    same_miss = np.isfinite(got) == np.isfinite(want)
    diff = np.abs(np.where(finite, got, 0) - np.where(finite, want, 0))
    if name in ("depth", "z"):
        diff = diff / np.where(finite, np.abs(want), 1.0)
    limit = 1e-9 if precision == "fp64" else 1e-4 if name in ("depth", "z") else 1 / 255
    return float(np.mean(((diff > limit) | ~same_miss).any(axis=-1)))


def check_against_reference(result, ref, precision: str) -> None:
    assert set(result.passes) == set(PASSES)
    for name in PASSES:
        got = result.passes[name]
        dtype, channels = PASS_DTYPES[name]
        assert got.dtype == (result.image.dtype if dtype is None else dtype)
        assert got.shape == ref[name].shape == (result.image.shape[:2] +
                                                 (() if channels == 1 else (channels,)))
        allowed = {"fp64": 0.0 if name in ("object", "material") else 0.0005}.get(
            precision, 0.005 if name in ("object", "material") else 0.001)
        assert off_fraction(name, got, ref[name], precision) <= allowed, name


@pytest.mark.parametrize("precision", ["fp32", "fp64"])
@pytest.mark.parametrize("name", PASS_SCENES)
def test_every_pass_matches_the_reference(path_renderer, name, precision):
    scene = small(name, precision=precision)
    check_against_reference(path_renderer.render(scene, shared_build(scene)), reference(name),
                            precision)


@pytest.mark.parametrize("name", PASS_SCENES)
def test_every_pass_matches_the_reference_with_fast_math(first_renderer, name):
    scene = small(name, fast_math=True)
    check_against_reference(first_renderer.render(scene, shared_build(scene)), reference(name),
                            "fp32")


def test_the_scenes_exercise_every_pass():
    # Each pass holds more than its miss value somewhere, and the ids more
    # than one value: a pass written as zeros could not pass the comparison.
    refs = [reference(name) for name in PASS_SCENES]
    for name in PASSES:
        values = np.concatenate([r[name].reshape(-1, PASS_DTYPES[name][1]) for r in refs])
        assert (values != MISS_VALUES[name]).any(), name
        assert len(np.unique(values, axis=0)) > 2, name
    textured = reference("mtl_textures.toml")
    assert len(np.unique(textured["object"][..., 1])) > 4  # faces of the mesh
    assert (textured["uv"] != 0).any()


# ---- closed forms ------------------------------------------------------------


def sphere_scene(triangle: bool = True, **render):
    d = base_scene(width=33, height=25, precision="fp64", passes=list(PASSES), **render)
    d["materials"] = {"m": {"diffuse": [0.2, 0.4, 0.6]}, "floor": {"diffuse": [0.5, 0.5, 0.5]}}
    d["objects"] = [
        {"type": "sphere", "center": [0, 0, 0], "radius": 1, "material": "m"},
        {"type": "plane", "point": [0, -1, 0], "normal": [0, 1, 0], "material": "floor"},
        {"type": "sphere", "center": [1.6, 0.9, 0], "radius": 0.3, "material": "floor"},
    ]
    if triangle:
        d["objects"].append({"type": "triangle", "material": "m",
                             "vertices": [[-2.2, 0.5, 0], [-1.4, 0.5, 0], [-1.8, 1.3, 0]]})
    return scene_from_dict(d)


def centre_rays(scene, sample: int):
    """Origins and unit directions of every pixel's sample `sample`, (H, W, 3)."""
    r = scene.render
    o, d = primary_ray(scene, np.arange(r.width * r.height), sample)
    return o.reshape(r.height, r.width, 3), d.reshape(r.height, r.width, 3)


def sphere_t(o, d, center, radius):
    """The nearer positive root of |o + t d - c| = r, inf where none."""
    f = o - np.asarray(center, float)
    b = np.einsum("...k,...k", f, d)
    disc = b * b - (np.einsum("...k,...k", f, f) - radius * radius)
    root = np.sqrt(np.where(disc >= 0, disc, 0.0))
    t = np.where(-b - root > 0, -b - root, -b + root)
    return np.where((disc >= 0) & (t > 0), t, np.inf)


def plane_t(o, d, y):
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (y - o[..., 1]) / d[..., 1]
    return np.where(t > 0, t, np.inf)


def test_depth_of_a_sphere_ahead_is_its_distance_less_its_radius(path_renderer):
    scene = sphere_scene(samples=1)
    result = path_renderer.render(scene)
    # The middle pixel of an odd-sized image looks straight down the axis.
    assert result.passes["depth"][12, 16] == pytest.approx(5 - 1, rel=1e-12)
    assert result.passes["z"][12, 16] == pytest.approx(5 - 1, rel=1e-12)
    np.testing.assert_allclose(result.passes["normal"][12, 16], [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(result.passes["albedo"][12, 16], [0.2, 0.4, 0.6], atol=1e-15)
    assert np.isinf(result.passes["depth"][0, 0]) and result.passes["material"][0, 0] == -1
    assert (result.passes["object"][0, 0] == -1).all()


def test_z_is_depth_times_the_cosine_to_the_camera_axis(path_renderer):
    scene = sphere_scene(samples=1)
    passes = path_renderer.render(scene).passes
    _, d = centre_rays(scene, 0)
    _, forward, _, _ = camera_basis(scene)
    hit = np.isfinite(passes["depth"])
    assert hit.mean() > 0.3
    np.testing.assert_allclose(passes["z"][hit], (passes["depth"] * (d @ forward))[hit],
                               rtol=1e-12)
    assert (passes["z"][hit] < passes["depth"][hit]).sum() > 0.9 * hit.sum()


def test_the_plane_has_its_normal_and_each_object_its_index(path_renderer):
    scene = sphere_scene(samples=1)
    passes = path_renderer.render(scene).passes
    o, d = centre_rays(scene, 0)
    expected_t = np.stack([sphere_t(o, d, [0, 0, 0], 1), plane_t(o, d, -1.0),
                           sphere_t(o, d, [1.6, 0.9, 0], 0.3)])
    nearest = np.argmin(expected_t, axis=0)
    # the triangle (index 3) is left out of the closed forms: pixels it covers too
    triangle = passes["object"][..., 0] == 3
    assert 0 < triangle.sum() < 0.1 * triangle.size
    sure = np.isfinite(expected_t.min(axis=0)) & ~triangle
    on_plane = sure & (nearest == 1)
    assert on_plane.sum() > 20
    np.testing.assert_allclose(passes["normal"][on_plane], np.broadcast_to([0, 1, 0], (
        int(on_plane.sum()), 3)), atol=1e-12)
    for index, material in ((0, 0), (1, 1), (2, 1)):
        where = sure & (nearest == index) & (np.sort(expected_t, axis=0)[1] > expected_t.min(0)
                                             + 1e-6)
        assert where.sum() > 2
        assert (passes["object"][where] == [index, 0]).all()
        assert (passes["material"][where] == material).all()
    np.testing.assert_allclose(passes["depth"][sure], expected_t.min(0)[sure], rtol=1e-12)


def quad_scene(tmp_path, samples=1, offset=(0.0, 0.0)):
    """Two objects, the second a mesh of two faces (one quad in its plane z = 0),
    its texture coordinates (x + 1) / 2, (y + 1) / 2 plus `offset`."""
    du, dv = offset
    (tmp_path / "quad.obj").write_text("v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\n" + "".join(
        f"vt {u + du!r} {v + dv!r}\n" for u, v in ((0, 0), (1, 0), (1, 1), (0, 1))) +
        "f 1/1 2/2 3/3\nf 1/1 3/3 4/4\n")
    d = base_scene(width=33, height=25, precision="fp64", samples=samples,
                   passes=["object", "uv", "depth"])
    d["camera"] = {"position": [0, 0, 3], "look_at": [0, 0, 0]}
    d["objects"] = [{"type": "sphere", "center": [5, 5, -9], "radius": 0.1, "material": "m"},
                    {"type": "mesh", "file": "quad.obj", "material": "m"}]
    return scene_from_dict(d, base_dir=tmp_path)


# Coordinates outside [0, 1) too: the loader moves each face's by whole
# numbers (the texture wraps, and fp32 keeps their fraction); the pass gives
# the file's back.
@pytest.mark.parametrize("offset", [(0.0, 0.0), (1.25, -3.5), (1000.0, 7.75)])
def test_a_mesh_face_has_its_object_and_face_index_and_uv(path_renderer, tmp_path, offset):
    scene = quad_scene(tmp_path, offset=offset)
    passes = path_renderer.render(scene).passes
    o, d = centre_rays(scene, 0)
    t = -o[..., 2] / d[..., 2]
    p = o + t[..., None] * d
    inside = (np.abs(p[..., :2]) < 0.98).all(axis=-1)
    off_diagonal = np.abs(p[..., 0] - p[..., 1]) > 0.02
    sure = inside & off_diagonal
    assert sure.sum() > 50
    face = np.where(p[..., 0] > p[..., 1], 0, 1)  # face 0 below the diagonal x = y
    assert (passes["object"][sure][:, 0] == 1).all()
    assert (passes["object"][sure][:, 1] == face[sure]).all()
    # the file's texture coordinates are (x + 1) / 2, (y + 1) / 2 + offset at the corners
    np.testing.assert_allclose(passes["uv"][inside], (p[inside][:, :2] + 1) / 2 + offset,
                               atol=1e-9)


def test_k_by_k_samples_average_the_hits_and_take_ids_from_the_centre(path_renderer):
    scene = sphere_scene(triangle=False, samples=9)
    passes = path_renderer.render(scene).passes
    k = 3
    depths, ids = [], []
    for sample in range(k * k):
        o, d = centre_rays(scene, sample)
        t = np.stack([sphere_t(o, d, [0, 0, 0], 1), plane_t(o, d, -1.0),
                      sphere_t(o, d, [1.6, 0.9, 0], 0.3)])
        depths.append(t.min(axis=0))
        ids.append(np.where(np.isfinite(t.min(axis=0)), np.argmin(t, axis=0), -1))
    depths, ids = np.array(depths), np.array(ids)
    hits = np.isfinite(depths)
    some = hits.any(axis=0)
    assert (some & ~hits.all(axis=0)).sum() > 10  # pixels on the sphere's edge against the sky
    mean = np.where(hits, depths, 0).sum(axis=0) / np.maximum(hits.sum(axis=0), 1)
    np.testing.assert_allclose(passes["depth"][some], mean[some], rtol=1e-9)
    assert np.isinf(passes["depth"][~some]).all()
    centre = (k // 2) * k + k // 2
    assert centre == 4
    mixed = (ids != ids[0]).any(axis=0)
    assert mixed.sum() > 10  # pixels where the samples see different objects
    assert (passes["object"][..., 0] == ids[centre]).all()
    assert (passes["object"][..., 0][mixed] != ids[0][mixed]).any()


# ---- a pass costs nothing where it is not asked for -----------------------------


def test_a_render_without_passes_has_no_pass_code_and_the_same_colour(path_renderer):
    plain = sphere_scene(samples=4).with_render(passes=())
    features = features_for(plain)
    assert features.passes == ()
    assert all(value == "0" for name, value in path_renderer.resolve(features).defines().items()
               if name.startswith("PR_PASS_"))
    depth_only = path_renderer.resolve(features_for(plain.with_render(passes=("depth",))))
    assert {name for name, value in depth_only.defines().items()
            if name.startswith("PR_PASS_") and value == "1"} == {"PR_PASS_DEPTH"}
    result = path_renderer.render(plain)
    assert result.passes == {}
    with_passes = path_renderer.render(plain.with_render(passes=PASSES))
    np.testing.assert_array_equal(with_passes.image, result.image)
    shade = [op for op in result.timeline if op.name.startswith("pass")]
    assert shade == [] and any(op.name == "pass sums" for op in with_passes.timeline)


def test_passes_come_with_their_bands_to_the_rows_callback(path_renderer, monkeypatch):
    from pycl_render.kernel import bands as render

    scene = sphere_scene(samples=4).with_render(width=45, height=29)
    whole = path_renderer.render(scene)
    monkeypatch.setattr(render, "MAX_BAND_PIXELS", 300)
    bands = []
    result = path_renderer.render(scene, rows=lambda band, passes_band:
                                  bands.append((band, passes_band)))
    assert result.image is None and result.passes == {} and len(bands) > 3
    np.testing.assert_array_equal(np.concatenate([b for b, _ in bands]), whole.image)
    for name in PASSES:
        assert all(len(p[name]) == len(b) for b, p in bands)
        np.testing.assert_array_equal(np.concatenate([p[name] for _, p in bands]),
                                      whole.passes[name])


def test_the_reference_renderer_hands_passes_to_rows_too():
    scene = sphere_scene(samples=4)
    whole = ReferenceRenderer().render(scene)
    bands = []
    ReferenceRenderer().render(scene, rows=lambda band, passes_band: bands.append(passes_band))
    for name in PASSES:
        np.testing.assert_array_equal(np.concatenate([p[name] for p in bands]), whole.passes[name])
        assert whole.passes[name].dtype == (np.float64 if PASS_DTYPES[name][0] is None
                                            else np.int32)


# ---- names ---------------------------------------------------------------------


def test_passes_are_kept_in_order_and_bad_names_list_the_valid_ones():
    assert scene_from_dict(base_scene(passes=["uv", "depth"])).render.passes == ("depth", "uv")
    assert scene_from_dict(base_scene()).render.passes == ()
    with pytest.raises(SceneError, match=r'render\.passes\[1\]: must be one of "depth", "z", '
                       r'"normal", "albedo", "object", "material", "uv", got \'deph\' '
                       r'\(did you mean "depth"\?\)'):
        scene_from_dict(base_scene(passes=["z", "deph"]))
    with pytest.raises(SceneError, match=r'render\.passes\[1\]: "z" is listed twice'):
        scene_from_dict(base_scene(passes=["z", "z"]))
    with pytest.raises(SceneError, match="render.passes: must be a list of pass names"):
        scene_from_dict(base_scene(passes="depth"))
    with pytest.raises(ValueError, match="valid passes are depth, z, normal"):
        normalise(["depth", "colour"])


def test_the_sum_layout_mirrors_the_kernels_offsets():
    # kernels/common.h: PR_PASS_AT_* in the order depth, z, normal, albedo, uv
    assert sum_layout(PASSES) == ({"depth": (0, 1), "z": (1, 1), "normal": (2, 3),
                                   "albedo": (5, 3), "uv": (8, 2)}, 10)
    assert sum_layout(("normal", "uv", "object")) == ({"normal": (0, 3), "uv": (3, 2)}, 5)


@pytest.mark.slow
@pytest.mark.parametrize("name", PASSES)
def test_each_pass_alone_builds_with_warnings_as_errors(pocl_renderer, name):
    from pycl_render.opencl.program import build_program

    features = pocl_renderer.resolve(features_for(sphere_scene().with_render(passes=(name,))))
    werror = (["-Werror"] if "portable computing" in pocl_renderer.device.platform.name.lower()
              else [])
    build_program(pocl_renderer.context, "render.cl", features.build_options() + werror)
