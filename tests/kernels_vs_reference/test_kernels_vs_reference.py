"""OpenCL kernels against the NumPy float64 reference on every feature scene.

Tolerances, and why:
- fp64 kernel: the same algorithm in the same precision, so the only
  differences are operation order and libm (ulps); every pixel agrees to
  1e-9, and at most 0.05 % of pixels may differ more, where a rounding
  decides a silhouette or a shadow edge.
- fp32 and fp32 with fast math: PSNR >= 60 dB, and at most 0.1 % of pixels
  off by more than 1/255 (a silhouette or shadow-edge sample that single
  precision decides the other way flips a whole sample).

Every device and both kernel paths (path_renderer). The scenes render with
their generic build (every primitive and light kind compiled in, the
scene's model and shadows), so that the scenes share a few builds per
mode: that a scene's own, specialised build renders the generic build's
image bit for bit is tests/kernel/test_features.py's.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest
from conftest import SCENES, fraction_off, psnr

from pycl_render import load_scene
from pycl_render.kernel.features import features_for
from pycl_render.reference.renderer import render_reference

FEATURE_SCENES = ["showcase.toml", "point_attenuation.toml", "blinn.toml", "spot.toml",
                  "directional.toml", "triangles.toml", "emission_ambient.toml",
                  "supersample.toml", "animated.toml", "mesh_smooth.toml", "json_scene.json"]
# mtl_textures.toml: tests/meshes/test_textures.py (its texture builds, on one device).


def small(name: str, **changes):
    scene = load_scene(SCENES / name)
    r = scene.render
    # A quarter of the pixels keeps the reference quick; the structure stays.
    scale = 0.5 if r.width * r.height > 160 * 120 else 1.0
    scene = scene.with_render(width=max(16, int(r.width * scale)),
                              height=max(12, int(r.height * scale)), **changes)
    return scene.at_frame(5) if scene.animation else scene


@cache
def reference(name: str, changes: tuple = ()) -> np.ndarray:
    return render_reference(small(name, **dict(changes)))


def generic(renderer, scene):
    """The scene's image from its generic build (see the module's docstring)."""
    return renderer.render(scene, features_for(scene).generic())


def check_fp32(image, ref):
    assert np.isfinite(image).all() and (image >= 0).all()
    assert psnr(image, ref) >= 60.0
    assert fraction_off(image, ref) <= 0.001


@pytest.mark.parametrize("name", FEATURE_SCENES)
def test_fp64_matches_reference(path_renderer, name):
    image = generic(path_renderer, small(name, precision="fp64")).image
    assert image.dtype == np.float64
    diff = np.abs(image - reference(name)).max(axis=-1)
    assert np.mean(diff > 1e-9) <= 0.0005
    assert np.median(diff) <= 1e-12


@pytest.mark.parametrize("name", FEATURE_SCENES)
def test_fp32_matches_reference(path_renderer, name):
    check_fp32(generic(path_renderer, small(name, precision="fp32")).image.astype(np.float64),
               reference(name))


@pytest.mark.parametrize("name", FEATURE_SCENES)
def test_fast_math_matches_reference(path_renderer, name):
    check_fp32(generic(path_renderer, small(name, fast_math=True)).image.astype(np.float64),
               reference(name))


@pytest.mark.parametrize("changes", [(("model", "blinn"),), (("shadows", False),),
                                     (("samples", 1),)], ids=["blinn", "no-shadows", "1spp"])
def test_showcase_variants(path_renderer, changes):
    image = generic(path_renderer, small("showcase.toml", **dict(changes))).image.astype(np.float64)
    check_fp32(image, reference("showcase.toml", changes))


@pytest.mark.parametrize("precision", ["fp32", "fp64"])
def test_moller_trumbore_matches_reference(path_renderer, precision):
    changes = (("triangle_test", "moller"),)
    image = generic(path_renderer, small("triangles.toml", precision=precision,
                                       **dict(changes))).image
    check_fp32(image.astype(np.float64), reference("triangles.toml", changes))


def test_every_animation_frame_differs_and_matches(path_renderer):
    scene = load_scene(SCENES / "animated.toml").with_render(width=48, height=36)
    first, last = (generic(path_renderer, scene.at_frame(f)).image for f in (1, scene.frame_count))
    assert psnr(first, last) < 30  # the camera really moved
    check_fp32(last.astype(np.float64), render_reference(scene.at_frame(scene.frame_count)))


@cache
def mesh_scene():
    scene = load_scene(SCENES / "mesh_torus.toml").with_render(width=80, height=50)
    return scene, render_reference(scene)


@pytest.mark.slow
def test_mesh_scene_through_the_bvh_matches_reference(path_renderer):
    # 7,000 triangles (smooth torus with file normals, flat fan-triangulated
    # quads) through the BVH, against the reference through its grid.
    scene, ref = mesh_scene()
    assert features_for(scene).bvh and features_for(scene).smooth
    for changes in ({"precision": "fp64"}, {}, {"fast_math": True}):
        image = generic(path_renderer, scene.with_render(**changes)).image.astype(np.float64)
        if changes.get("precision") == "fp64":
            assert np.mean(np.abs(image - ref).max(axis=-1) > 1e-9) <= 0.0005
        else:
            check_fp32(image, ref)


@cache
def generated_mesh(shape: str, triangles: int, folder: str):
    """A mesh of real size from scripts/make_mesh.py, its scene at 160x120,
    and the reference's image of it (through the reference's own grid)."""
    import subprocess
    import sys
    from pathlib import Path

    from conftest import REPO

    obj, toml = Path(folder) / f"{shape}.obj", Path(folder) / f"{shape}.toml"
    subprocess.run([sys.executable, str(REPO / "scripts" / "make_mesh.py"), shape,
                    str(triangles), str(obj), "--seed", "3", "--scene", str(toml)], check=True)
    scene = load_scene(toml).with_render(width=160, height=120)
    return scene, render_reference(scene)


@pytest.mark.slow
@pytest.mark.parametrize("shape,triangles", [("torus", 70_000), ("terrain", 50_000)])
def test_meshes_of_real_size_match_the_reference(tree_renderer, tmp_path_factory, shape,
                                                  triangles):
    # On the first device only (both paths): the BVH on every device is the
    # mesh_torus test's.
    renderer = tree_renderer
    scene, ref = generated_mesh(shape, triangles, str(tmp_path_factory.getbasetemp()))
    assert sum(len(o.corners) for o in scene.objects if hasattr(o, "corners")) >= triangles * 0.9
    image = renderer.render(scene.with_render(precision="fp64")).image
    assert np.mean(np.abs(image - ref).max(axis=-1) > 1e-9) <= 0.001
    # fp32: a few shadow rays grazing the terrain's hills decide otherwise
    # than float64 (a pixel or two of 19,200, each a whole light's term), so
    # the count of pixels off is bounded, not the PSNR.
    image = renderer.render(scene).image.astype(np.float64)
    assert np.isfinite(image).all() and fraction_off(image, ref) <= 0.001
    assert psnr(image, ref) >= 45.0
