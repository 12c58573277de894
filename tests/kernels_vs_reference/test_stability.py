"""Numerical stability at the extremes: scene scales 1e-4 to 1e6, shininess
0 to 1e6, grazing angles, degenerate geometry. Never NaN or inf, never
shadow acne, never light leaks, in every precision."""

from __future__ import annotations

import copy
import dataclasses
import functools

import numpy as np
import pytest
from conftest import fraction_off, generic_features, psnr
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pycl_render import scene_from_dict
from pycl_render.reference.renderer import render_reference

# Down to the smallest and up to the largest scale each precision accepts
# (scene.EXTENT_RANGE: these scenes' largest coordinate is 5 to 50 x s).
FP32_SCALES = [1e-12, 1e-8, 1e-4, 1e-2, 1.0, 1e3, 1e6, 1e10]
FP64_SCALES = [1e-30, 1e-12, 1e-4, 1.0, 1e6, 1e12, 1e28]
MODES = [("fp32", False), ("fp32", True), ("fp64", False)]
SCALED_MODES = [(s, p, f) for p, f in MODES for s in (FP64_SCALES if p == "fp64" else FP32_SCALES)]


def scaled(data: dict, s: float) -> dict:
    """Every length in the scene times s (attenuation [1, 0, 0] keeps light scale-free)."""
    data = copy.deepcopy(data)
    cam = data["camera"]
    cam["position"] = [c * s for c in cam["position"]]
    cam["look_at"] = [c * s for c in cam["look_at"]]
    for light in data["lights"]:
        if "position" in light:
            light["position"] = [c * s for c in light["position"]]
    for obj in data["objects"]:
        for key in ("center", "point"):
            if key in obj:
                obj[key] = [c * s for c in obj[key]]
        if "radius" in obj:
            obj["radius"] *= s
        if "vertices" in obj:
            obj["vertices"] = [[c * s for c in v] for v in obj["vertices"]]
    return data


def quad(y: float, half: float, material: str) -> list[dict]:
    a, b, c, d = [-half, y, -half], [half, y, -half], [half, y, half], [-half, y, half]
    return [{"type": "triangle", "vertices": [a, b, c], "material": material},
            {"type": "triangle", "vertices": [a, c, d], "material": material}]


CONVEX = {
    # Nothing here can shadow anything: a sphere, and a tessellated floor whose
    # triangles share edges; lit at grazing and steep angles.
    "render": {"width": 48, "height": 36},
    "camera": {"position": [0.3, 3, 6], "look_at": [0, 0, 0]},
    "ambient": {"intensity": [0.05, 0.05, 0.05]},
    "materials": {"m": {"diffuse": [0.7, 0.7, 0.7], "specular": [0.3, 0.3, 0.3], "shininess": 20}},
    "lights": [{"type": "point", "position": [0, 0.05, -9]},       # grazing the floor
               {"type": "point", "position": [1, 0.6, 0.3]},       # close above
               {"type": "directional", "direction": [-1, -0.02, 0.1]}],
    "objects": [*quad(0, 2, "m"),
                {"type": "triangle", "vertices": [[2, 0, -2], [4, 0, -2], [2, 0, 2]],
                 "material": "m"},
                {"type": "sphere", "center": [0, 0.8 + 4, -3], "radius": 0.8, "material": "m"}],
}

LEAK = {
    # A floor under a thin slab (two planes 1e-3 apart, lit from above): no
    # direct light may reach the floor, however close the slab or the scale.
    "render": {"width": 32, "height": 24},
    "camera": {"position": [0, 0.0005, 3], "look_at": [0, 0, 2.9995], "fov": 60},
    "ambient": {"intensity": [0.1, 0.1, 0.1]},
    "materials": {"m": {"diffuse": [0.8, 0.8, 0.8], "specular": [1, 1, 1], "shininess": 5}},
    "lights": [{"type": "point", "position": [0.3, 5, 0.5]},
               {"type": "directional", "direction": [0.1, -1, 0.05]}],
    "objects": [{"type": "plane", "point": [0, 0, 0], "normal": [0, 1, 0], "material": "m"},
                *quad(0.001, 50, "m")],
}


@pytest.mark.parametrize("s,precision,fast_math", SCALED_MODES)
def test_no_shadow_acne_at_any_scale(first_renderer, s, precision, fast_math):
    scene = scene_from_dict(scaled(CONVEX, s)).with_render(precision=precision, fast_math=fast_math)
    shadowed = first_renderer.render(scene, generic_features(precision, fast_math)).image
    unshadowed = first_renderer.render(scene.with_render(shadows=False),
                                       generic_features(precision, fast_math)).image
    assert np.isfinite(shadowed).all()
    np.testing.assert_array_equal(shadowed, unshadowed)


@pytest.mark.parametrize("s,precision,fast_math", SCALED_MODES)
def test_no_light_leaks_at_any_scale(first_renderer, s, precision, fast_math):
    scene = scene_from_dict(scaled(LEAK, s)).with_render(precision=precision, fast_math=fast_math)
    image = first_renderer.render(scene, generic_features(precision, fast_math)).image
    # The camera sits in the gap, looking down at the floor in the slab's
    # shadow: ambient (0.1 * 0.8) only, everywhere.
    np.testing.assert_allclose(image, 0.08, rtol=1e-5)


def test_reference_has_no_acne_or_leaks():
    for s in (1e-30, 1e-4, 1e6, 1e28):
        scene = scene_from_dict(scaled(CONVEX, s))
        np.testing.assert_array_equal(render_reference(scene),
                                      render_reference(scene.with_render(shadows=False)))
        np.testing.assert_allclose(render_reference(scene_from_dict(scaled(LEAK, s))), 0.08,
                                   rtol=1e-9)


SHOWCASE_LIKE = {
    "render": {"width": 64, "height": 48},
    "camera": {"position": [0, 1.5, 5], "look_at": [0, 0.5, 0]},
    "ambient": {"intensity": [0.1, 0.1, 0.1]},
    "materials": {"a": {"diffuse": [0.8, 0.3, 0.2], "specular": [0.5, 0.5, 0.5], "shininess": 30},
                  "b": {"diffuse": [0.5, 0.6, 0.7]}},
    "lights": [{"type": "point", "position": [2, 4, 3]},
               {"type": "spot", "position": [-2, 3, 1], "direction": [0.5, -1, -0.2], "cutoff": 35,
                "falloff": 4}],
    "objects": [{"type": "plane", "point": [0, 0, 0], "normal": [0, 1, 0], "material": "b"},
                {"type": "sphere", "center": [0, 0.7, 0], "radius": 0.7, "material": "a"},
                {"type": "triangle", "vertices": [[1, 0, -1], [2, 0, -0.5], [1.5, 1.2, -0.8]],
                 "material": "a"}],
}


@pytest.mark.parametrize("s,precision,fast_math", SCALED_MODES)
def test_scaled_scene_renders_the_same(first_renderer, s, precision, fast_math):
    # Shadows, highlights and spot cones are scale-free: the image at any
    # scale matches the unscaled reference within the fp32 tolerance.
    reference = render_reference(scene_from_dict(SHOWCASE_LIKE))
    scene = scene_from_dict(scaled(SHOWCASE_LIKE, s)).with_render(precision=precision,
                                                                  fast_math=fast_math)
    image = first_renderer.render(scene, generic_features(precision, fast_math)).image
    image = image.astype(np.float64)
    assert psnr(image, reference) >= 50 and fraction_off(image, reference) <= 0.002


@pytest.mark.parametrize("s", [1e-30, 1e-15, 1e13, 1e28])
@pytest.mark.parametrize("fast_math", [False, True])
def test_fp32_beyond_its_scales_is_refused_and_the_kernels_stay_finite(renderer, s, fast_math,
                                                                       monkeypatch):
    from pycl_render import SceneError
    from pycl_render.opencl import renderer as render_module

    scene = scene_from_dict(scaled(SHOWCASE_LIKE, s)).with_render(fast_math=fast_math)
    with pytest.raises(SceneError, match=r"render\.precision: fp32 renders scenes whose largest "
                                         r"coordinate is in \[1e-12, 1e\+12\].*--precision fp64"):
        renderer.render(scene)
    # Past the check, the image is wrong but never NaN: lengths are scaled
    # before they are squared (at 1e-12 a triangle's normal used to be NaN).
    monkeypatch.setattr(render_module, "check_extent", lambda *args: None)
    generic = generic_features("fp32", fast_math)  # builds shared with the fuzz tests
    assert np.isfinite(renderer.render(scene, generic).image).all()
    exact = renderer.render(scene.with_render(precision="fp64"),
                            generic_features("fp64", fast_math)).image
    np.testing.assert_allclose(exact, render_reference(scene_from_dict(SHOWCASE_LIKE)), atol=1e-6)


colour = st.lists(st.floats(0, 2), min_size=3, max_size=3)
position = st.lists(st.floats(-4, 4), min_size=3, max_size=3)


@st.composite
def random_scene(draw):
    """Random spheres, a plane and a triangle, every light kind, extreme
    shininess; lights may sit on or inside surfaces."""
    materials = {f"m{i}": {"diffuse": draw(colour), "specular": draw(colour),
                           "emission": draw(colour),
                           "shininess": draw(st.one_of(st.sampled_from([0.0, 1e-6, 1.0, 1e6]),
                                                       st.floats(0, 1e6)))} for i in range(3)}
    names = st.sampled_from(sorted(materials))
    spheres = [{"type": "sphere", "center": draw(position), "radius": draw(st.floats(1e-3, 2)),
                "material": draw(names)} for _ in range(draw(st.integers(1, 3)))]
    direction = st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(
        lambda v: sum(x * x for x in v) > 1e-6)
    lights = [{"type": "point",
               "position": draw(st.one_of(position, st.just(spheres[0]["center"]))),
               "attenuation": draw(st.lists(st.floats(0, 3), min_size=3, max_size=3))},
              {"type": "spot", "position": draw(position), "direction": draw(direction),
               "cutoff": draw(st.floats(0.01, 90)), "falloff": draw(st.floats(0, 1e4))},
              {"type": "directional", "direction": draw(direction), "intensity": draw(colour)}]
    return {
        "render": {"width": 16, "height": 12, "model": draw(st.sampled_from(["phong", "blinn"]))},
        "camera": {"position": [0, 1, 8], "look_at": [0, 0, 0], "fov": draw(st.floats(1, 170))},
        "ambient": {"intensity": draw(colour)},
        "materials": materials,
        "lights": lights,
        "objects": [*spheres,
                    {"type": "plane", "point": [0, -3, 0], "normal": draw(direction),
                     "material": "m0"},
                    {"type": "triangle", "vertices": [[-3, -1, -1], [3, -1, -1], [0, 3e-3, -1.2]],
                     "material": "m1"}],
    }


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=random_scene(), fast_math=st.booleans(), precision=st.sampled_from(["fp32", "fp64"]))
def test_random_scenes_are_finite(first_renderer, data, fast_math, precision):
    scene = scene_from_dict(data).with_render(precision=precision, fast_math=fast_math)
    # Generic kernels (every feature compiled in) so every example shares
    # one build per precision, math mode and model with the other tests.
    generic = dataclasses.replace(generic_features(precision, fast_math),
                                  model=scene.render.model)
    image = first_renderer.render(scene, generic).image
    assert np.isfinite(image).all() and (image >= 0).all()
    reference = render_reference(scene)
    assert np.isfinite(reference).all() and (reference >= 0).all()


TOP = [1e12] * 3  # every colour at its limit
BRIGHTEST = {
    "render": {"width": 2, "height": 2, "samples": 1024, "background": TOP},
    "camera": {"position": [0, 0, 5], "look_at": [0, 0, 0], "fov": 30},
    "ambient": {"intensity": TOP},
    "materials": {"m": {"diffuse": TOP, "ambient": TOP, "specular": TOP, "emission": TOP,
                        "shininess": 0}},
    "lights": [{"type": "point", "position": [0.1 * k, 0.2, 4], "intensity": TOP,
                "attenuation": [0, 0, 0]} for k in range(16)],
    "objects": [{"type": "sphere", "center": [0, 0, 0], "radius": 1, "material": "m"}],
}


@functools.cache
def brightest_reference() -> np.ndarray:
    return render_reference(scene_from_dict(BRIGHTEST))


@pytest.mark.parametrize("precision,fast_math", MODES)
def test_the_brightest_valid_scene_stays_finite(first_renderer, precision, fast_math):
    # Every colour at its limit (1e12), 16 unattenuated lights and 1024
    # samples: about 1e29 summed per pixel, inside float32's range with room.
    # 1e39 was accepted before and gave inf and NaN; now it is refused.
    scene = scene_from_dict(BRIGHTEST).with_render(precision=precision, fast_math=fast_math)
    image = first_renderer.render(scene).image.astype(np.float64)
    assert np.isfinite(image).all()
    np.testing.assert_allclose(image, brightest_reference(), rtol=1e-4)
