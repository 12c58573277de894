"""The extreme cases, in all 8 modes (precision x fast math x
triangle test), each held against the float64 reference: shininess from 0
to 1e9, grazing light, a light on the surface, the narrowest and widest
spots, attenuation without its constant term, rays parallel to a plane, a
camera inside a sphere, a triangle seen edge-on, nearly degenerate
triangles, and a mesh 1e6 units from the origin. Every output is finite.

Tolerances: fp64 within 1e-9 of the reference per pixel (the same formula in
the same precision; only the order of operations differs); fp32 and fast
math PSNR >= 50 dB with at most 1 % of pixels off by more than 1/255 (float
decides some silhouette and shadow-edge pixels the other way)."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from conftest import SCENES, fraction_off, generic_features, psnr

from pycl_render import scene_from_dict
from pycl_render.reference.renderer import render_reference

MODES = [(p, f, t) for p in ("fp32", "fp64") for f in (False, True)
         for t in ("watertight", "moller")]

BASE = {
    "render": {"width": 32, "height": 24},
    "camera": {"position": [0, 1.5, 5], "look_at": [0, 0.5, 0]},
    "ambient": {"intensity": [0.05, 0.05, 0.05]},
    "materials": {"m": {"diffuse": [0.6, 0.6, 0.6], "specular": [0.3, 0.3, 0.3],
                        "shininess": 20}},
    "lights": [{"type": "point", "position": [2, 4, 3]}],
    "objects": [{"type": "plane", "point": [0, 0, 0], "normal": [0, 1, 0], "material": "m"},
                {"type": "sphere", "center": [0, 0.7, 0], "radius": 0.7, "material": "m"},
                {"type": "triangle", "vertices": [[1, 0, -1], [2, 0, -0.5], [1.5, 1.2, -0.8]],
                 "material": "m"}],
}


def variant(**changes):
    data = copy.deepcopy(BASE)
    for path, value in changes.items():
        node = data
        *parents, last = path.split("__")
        for key in parents:
            node = node[int(key)] if key.isdigit() else node[key]
        node[int(last) if last.isdigit() else last] = value
    return data


CASES = {
    **{f"shininess {n:g}": variant(materials__m__shininess=n)
       for n in (0, 1e-3, 1, 1e4, 1e6, 1e9)},
    # L.N about 1e-7 on the plane: the light 1e-7 above it, far away.
    "grazing light": variant(lights=[{"type": "directional", "direction": [-1, -1e-7, 0]}]),
    "light on the surface": variant(lights=[{"type": "point", "position": [0, 1.4, 0]}]),
    **{f"spot cutoff {c:g}, falloff {e:g}": variant(lights=[
        {"type": "spot", "position": [0, 4, 0], "direction": [0, -1, 0], "cutoff": c,
         "falloff": e}]) for c in (90, 0.01) for e in (0, 1e3)},
    "attenuation c = 0": variant(lights=[{"type": "point", "position": [2, 4, 3],
                                          "attenuation": [0, 0.5, 0.1]}]),
    "rays parallel to a plane": variant(camera={"position": [0, 0, 5], "look_at": [0, 0, 0]}),
    "camera inside a sphere": variant(
        camera={"position": [0, 0.7, 0], "look_at": [0, 0.7, -1]},
        lights=[{"type": "point", "position": [0.2, 0.9, 0.1]}],
        materials={"m": {"diffuse": [0.6, 0.6, 0.6], "emission": [0.1, 0, 0]}}),
    "triangle seen edge-on": variant(
        camera={"position": [1.5, 0.6, 5], "look_at": [1.5, 0.6, 0]},
        objects=[{"type": "triangle", "vertices": [[1, 0, 0], [2, 0, 0], [1.5, 1.2, 0]],
                  "material": "m"}, {"type": "triangle", "vertices": [[1.5, 0, -1], [1.5, 0, 1],
                                                                     [1.5, 1.2, 0]],
                                     "material": "m"}]),
}


def far_mesh() -> dict:
    # The shipped icosphere 1e6 units from the origin, camera and light with it.
    off = 1e6
    data = variant(camera={"position": [off, off + 1, off + 4], "look_at": [off, off, off]},
                   lights=[{"type": "point", "position": [off + 2, off + 4, off + 3]}],
                   objects=[{"type": "mesh", "file": "meshes/icosphere.obj", "material": "m",
                             "transform": {"translate": [off, off, off]}}])
    return data


CASES["mesh 1e6 from the origin"] = far_mesh()


def slivers() -> list[dict]:
    """Triangles of area 1e-30 relative to their size: caps (corners within
    1e-30 of a line) and needles (one edge 1e-30 long), across the view, in
    the light's way and lying on the floor; kept, not refused
    (docs/scene-format.md, "The implementation's choices"). They cover next
    to no pixel, so the image is the scene's without them, finite, in every
    mode."""
    # 1e-30 offsets sit on zero coordinates, where float64 keeps them.
    caps = [[[0, 0.2, -1], [0, 1.8, 2], [1e-30, 1.0, 0.5]],
            [[-2, 0.5, 0], [2, 0.5, 0], [0, 0.5, 1e-30]],
            [[-3, 0, 0], [3, 0, 0], [0, 0, 1e-30]]]
    needles = [[[0, 1.4, 0], [0, 1.4, 1e-30], [0.5, 1.4, 1]],
               [[0.3, 0, 0], [0.3, 1e-30, 0], [0.3, 0, 2]]]
    return [{"type": "triangle", "vertices": v, "material": "m"} for v in caps + needles]


CASES["nearly degenerate triangles"] = variant(objects=[*BASE["objects"], *slivers()])


@pytest.fixture(scope="module")
def references():
    return {}


@pytest.mark.parametrize("precision,fast_math,triangle_test", MODES)
@pytest.mark.parametrize("case", sorted(CASES))
def test_extreme_case_in_every_mode(tree_renderer, references, case, precision, fast_math,
                                    triangle_test):
    scene = scene_from_dict(CASES[case], source=case, base_dir=SCENES)
    if case not in references:
        references[case] = render_reference(scene)
    reference = references[case]
    moded = scene.with_render(precision=precision, fast_math=fast_math,
                              triangle_test=triangle_test)
    generic = generic_features(precision, fast_math, triangle_test)  # one build per mode
    image = tree_renderer.render(moded, generic).image.astype(np.float64)
    assert np.isfinite(image).all() and (image >= 0).all()
    if case.startswith("shininess"):  # kd + ks + ka*Ia <= 1 with one light of 1
        assert image.max() <= 1 + 1e-6
    if precision == "fp64":
        np.testing.assert_allclose(image, reference, atol=1e-9, rtol=0)
    elif case == "mesh 1e6 from the origin":
        # What fp32 cannot do: at 1e6 its spacing is 1/16 unit, so the unit
        # mesh's vertices themselves move (see test_fp32_far_from_the_origin).
        assert psnr(image, reference) >= 30
    elif case == "light on the surface":
        # Next to the light, L.N is within float rounding of 0 for a few
        # pixels, which fp32 decides lit or unlit the other way (32 of 768).
        assert psnr(image, reference) >= 50 and fraction_off(image, reference) <= 0.05
    else:
        assert psnr(image, reference) >= 50 and fraction_off(image, reference) <= 0.01


@pytest.mark.parametrize("offset, within", [(3e4, True), (1e5, False)])
def test_fp32_far_from_the_origin(renderer, offset, within):
    # Measured, not hidden: a unit sphere renders within 1/255 of the
    # reference in fp32 up to about 3e4 units from the origin (1e5: 0.26 %
    # of its pixels are off by more; 1e6: 13 %). fp64 is exact there.
    data = variant(camera={"position": [offset, offset + 1, offset + 4],
                           "look_at": [offset, offset, offset]},
                   lights=[{"type": "point", "position": [offset + 2, offset + 4, offset + 3]}],
                   objects=[{"type": "sphere", "center": [offset] * 3, "radius": 1,
                             "material": "m"}])
    scene = scene_from_dict(data)
    error = np.abs(renderer.render(scene).image - render_reference(scene)).max()
    assert (error <= 1 / 255) == within, error


def thin_gap(gap: float, at: float) -> dict:
    """A camera between a floor and a slab `gap` above it (1000 gaps wide),
    lit from above, all of it `at` units from the origin on every axis:
    the floor and the slab's underside are in shadow, ambient only."""
    y, w = at + gap, 1000 * gap
    a, b, c, d = ([at + sx * w, y, at + sz * w] for sx, sz in ((-1, -1), (1, -1), (1, 1), (-1, 1)))
    return {
        "render": {"width": 32, "height": 24},
        "camera": {"position": [at, at + gap / 2, at], "look_at": [at, at, at - gap], "fov": 60},
        "ambient": {"intensity": [0.1, 0.1, 0.1]},
        "materials": {"m": {"diffuse": [0.8, 0.8, 0.8], "specular": [1, 1, 1], "shininess": 5}},
        "lights": [{"type": "point", "position": [at + 0.3, at + 5, at + 0.5]},
                   {"type": "directional", "direction": [0.1, -1, 0.05]}],
        "objects": [{"type": "plane", "point": [at, at, at], "normal": [0, 1, 0], "material": "m"},
                    {"type": "triangle", "vertices": [a, b, c], "material": "m"},
                    {"type": "triangle", "vertices": [a, c, d], "material": "m"}],
    }


@pytest.mark.parametrize("precision,fast_math,triangle_test", MODES)
@pytest.mark.parametrize("at", [1.0, 1000.0])
def test_the_smallest_feature_each_precision_resolves(tree_renderer, at, precision, fast_math,
                                                      triangle_test):
    # Measured, not hidden: a gap (or a slab) thinner than the shadow rays'
    # offset, 256 ulps of its coordinates, lets light through. That is
    # 1.5e-5 to 3e-5 of the coordinates' magnitude in fp32 (3e-5 leaks at 1,
    # holds at 1000) and 3e-14 to 6e-14 in fp64; 1e-4 and 1e-12 hold.
    holds, leaks = {"fp32": (1e-4, 1e-5), "fp64": (1e-12, 1e-14)}[precision]
    generic = generic_features(precision, fast_math, triangle_test)
    for gap, dark in ((holds, True), (leaks, False)):
        scene = scene_from_dict(thin_gap(gap * at, at)).with_render(
            precision=precision, fast_math=fast_math, triangle_test=triangle_test)
        image = tree_renderer.render(scene, generic).image
        assert np.isfinite(image).all()
        lit = np.abs(image - 0.08).max(axis=-1) > 1e-4  # ambient 0.1 x kd 0.8 in the shade
        assert (lit.mean() == 0) == dark, (gap, lit.mean())


def test_the_largest_exponents_keep_the_highlights_centre(tree_renderer):
    # R.V = 1 and Vl.D = 1 exactly: camera and spot light on the axis of a
    # plane, at the centre pixel of an odd image. At their bound
    # (limits.MAX_EXPONENT) 1^n is 1; past float32's range an exponent would
    # be inf in fp32, inf * log2(1) NaN, and that one pixel would spoil the image.
    from pycl_render.limits import MAX_EXPONENT

    scene = scene_from_dict({
        "render": {"width": 65, "height": 65},
        "camera": {"position": [0, 0, 5], "look_at": [0, 0, 0]},
        "materials": {"m": {"specular": [1, 1, 1], "shininess": MAX_EXPONENT}},
        "lights": [{"type": "spot", "position": [0, 0, 5], "direction": [0, 0, -1],
                    "cutoff": 30, "falloff": MAX_EXPONENT}],
        "objects": [{"type": "plane", "point": [0, 0, 0], "normal": [0, 0, 1],
                     "material": "m"}]}, source="axis.toml")
    image, reference = tree_renderer.render(scene).image, render_reference(scene)
    assert np.isfinite(image).all()
    assert reference[32, 32, 0] > 1.5  # diffuse and the whole highlight: 0.8 + 1
    np.testing.assert_allclose(image, reference, atol=1e-6)
