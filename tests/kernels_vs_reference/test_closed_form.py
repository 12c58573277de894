"""Pixels whose colour follows from the contract by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pycl_render import scene_from_dict
from pycl_render.reference.renderer import render_reference

KD, KA, KS, KE, IA = ([0.6, 0.3, 0.2], [0.2, 0.4, 0.1], [0.5, 0.25, 0.1], [0.01, 0.02, 0.03],
                      [0.1, 0.2, 0.3])
ATT = [0.5, 0.1, 0.02]


def head_on(shininess: float, model: str = "phong", **light) -> dict:
    """A sphere seen and lit head-on: at the centre pixel L = N = V = R = H."""
    return {
        "render": {"width": 9, "height": 7, "model": model, "background": [0.3, 0.2, 0.1]},
        "camera": {"position": [0, 0, 5], "look_at": [0, 0, 0]},
        "ambient": {"intensity": IA},
        "materials": {"m": {"diffuse": KD, "ambient": KA, "specular": KS, "shininess": shininess,
                            "emission": KE}},
        "lights": [{"type": "point", "position": [0, 0, 5], "intensity": [1.5, 1.0, 0.5],
                    "attenuation": ATT, **light}],
        "objects": [{"type": "sphere", "center": [0, 0, 0], "radius": 1, "material": "m"}],
    }


def expected_head_on(fat: float = 1 / (0.5 + 0.1 * 4 + 0.02 * 16), spot: float = 1.0,
                     spec: float = 1.0):
    return (np.array(KE) + np.array(IA) * KA
            + spot * fat * np.array([1.5, 1.0, 0.5]) * (np.array(KD) + np.array(KS) * spec))


def renders(renderer, data):
    """(label, image, rtol): float64 to 1e-12; fp32 to a few ulps (the
    geometry here is exact in fp32, so only the final sums round)."""
    scene = scene_from_dict(data)
    yield "reference", render_reference(scene), 1e-12
    yield "fp64", renderer.render(scene.with_render(precision="fp64")).image, 1e-12
    yield "fp32", renderer.render(scene).image, 2e-6


def fast(renderer, data):
    return renderer.render(scene_from_dict(data).with_render(fast_math=True)).image


def assert_fast_math_within(renderer, data, shininess, **expected):
    # Fast math approximates division and square roots, so the specular base
    # (exactly 1 here) may come out as 1 - delta with delta up to ~1e-6, and
    # base^n loses up to n * delta: the pixel lies between the two bounds.
    image = renderer.render(scene_from_dict(data).with_render(fast_math=True)).image
    low = expected_head_on(spec=(1 - 1e-6) ** shininess, **expected)
    high = expected_head_on(spec=1.0, **expected)
    assert np.all(image[3, 4] >= low * (1 - 1e-5)) and np.all(image[3, 4] <= high * (1 + 1e-5))


@pytest.mark.parametrize("shininess", [0, 1, 32, 1e6])
@pytest.mark.parametrize("model", ["phong", "blinn"])
def test_sphere_centre_pixel(renderer, shininess, model):
    want = expected_head_on()
    assert_fast_math_within(renderer, head_on(shininess, model), shininess)
    for label, image, tol in renders(renderer, head_on(shininess, model)):
        np.testing.assert_allclose(image[3, 4], want, rtol=tol, err_msg=label)
        expected_background = np.array([0.3, 0.2, 0.1], dtype=image.dtype)
        np.testing.assert_array_equal(image[0, 0], expected_background, err_msg=label)  # no ambient


def test_spot_centre_and_cutoff(renderer):
    # Spot from the eye, tilted 20 degrees off the view axis: the centre pixel
    # is 20 degrees off the spot axis, so spot = cos(20)^falloff inside a
    # 30-degree cone and 0 (ambient and emission only) inside a 15-degree one.
    tilt = math.radians(20)
    direction = [math.sin(tilt), 0, -math.cos(tilt)]
    inside = head_on(8, type="spot", direction=direction, cutoff=30, falloff=3)
    outside = head_on(8, type="spot", direction=direction, cutoff=15, falloff=3)
    for label, image, tol in renders(renderer, inside):
        np.testing.assert_allclose(image[3, 4], expected_head_on(spot=math.cos(tilt) ** 3),
                                   rtol=tol, err_msg=label)
    assert_fast_math_within(renderer, inside, 8, spot=math.cos(tilt) ** 3)
    for label, image, tol in [*renders(renderer, outside),
                              ("fast-math", fast(renderer, outside), 2e-6)]:
        np.testing.assert_allclose(image[3, 4], np.array(KE) + np.array(IA) * KA, rtol=tol,
                                   err_msg=label)


def test_directional_and_unattenuated(renderer):
    data = head_on(16)
    data["lights"] = [{"type": "directional", "direction": [0, 0, -3],
                       "intensity": [1.5, 1.0, 0.5]}]
    for label, image, tol in renders(renderer, data):
        np.testing.assert_allclose(image[3, 4], expected_head_on(fat=1.0), rtol=tol, err_msg=label)
    assert_fast_math_within(renderer, data, 16, fat=1.0)


def test_shadowed_point_gets_ambient_only(renderer):
    # A plane lit from straight above, with a sphere between: the point under
    # the sphere's centre is in shadow; a far point is fully lit (L.N = cos).
    data = {
        "render": {"width": 21, "height": 21},
        "camera": {"position": [0, 1, 0], "look_at": [0, 0, 0], "up": [0, 0, -1], "fov": 90},
        "ambient": {"intensity": IA},
        "materials": {"m": {"diffuse": KD, "ambient": KA}},
        "lights": [{"type": "point", "position": [0, 5, 0]}],
        "objects": [{"type": "plane", "point": [0, 0, 0], "normal": [0, 1, 0], "material": "m"},
                    {"type": "sphere", "center": [0, 2.5, 0], "radius": 0.5, "material": "m"}],
    }
    for label, image, tol in [*renders(renderer, data), ("fast-math", fast(renderer, data), 2e-6)]:
        np.testing.assert_allclose(image[10, 10], np.array(IA) * KA, rtol=tol, err_msg=label)


def test_light_on_the_surface_is_finite(renderer):
    # L is undefined where the light sits on the hit point: no contribution, no NaN.
    data = head_on(10)
    data["lights"][0]["position"] = [0, 0, 1]
    for label, image, _ in [*renders(renderer, data), ("fast-math", fast(renderer, data), 0)]:
        assert np.isfinite(image).all(), label
