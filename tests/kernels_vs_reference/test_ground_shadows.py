"""Shadows on a huge ground in fp32 (a third round of hostile files): a
ground of one or two triangles of half-size 1e2..1e6 with a small
occluder 1e-3..1 unit above it, near the origin. The shadow-ray offset
bounded p's error by the ground's largest coordinate on every axis (2^-16
of 1e6: 15 units along y, past the occluder), so the shadow vanished; p's
error on each axis is bounded by that axis's magnitudes alone, and y is
exact on a level ground.

Closed form: a directional light travelling along (1, -1, 0) casts the
occluder's shadow h along +x; a camera h * 5 above looks straight down.
The floor point at x = +h is in shadow (ambient alone), the one at x = -h
lit, with no acne: kd (Ia + cos 45 deg), within fp32's 1e-5.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import requires_device

from pycl_render.kernel.features import features_for
from pycl_render.reference.renderer import render_reference
from pycl_render.scene.load import scene_from_dict

SIZE = 33
AMBIENT, KD = 0.2, 0.5


def ground_scene(half: float, height: float, halves: int) -> dict:
    """A level ground of `halves` triangles (1: one holding the square
    [-half, half]^2; 2: the square cut along a diagonal through the
    origin), an occluder `height` above the origin, fp32."""
    if halves == 1:
        ground = [[[-half, 0, -half], [-half, 0, 3 * half], [3 * half, 0, -half]]]
    else:
        ground = [[[-half, 0, -half], [-half, 0, half], [half, 0, half]],
                  [[-half, 0, -half], [half, 0, half], [half, 0, -half]]]
    h = height
    occluder = [[-h / 2, h, -h / 2], [0, h, h / 2], [h / 2, h, -h / 2]]
    return {"render": {"width": SIZE, "height": SIZE, "precision": "fp32"},
            "camera": {"position": [0, 5 * h, 0], "look_at": [0, 0, 0], "up": [0, 0, -1]},
            "ambient": {"intensity": [AMBIENT] * 3},
            "materials": {"ground": {"diffuse": [KD] * 3}},
            "lights": [{"type": "directional", "direction": [1, -1, 0]}],
            "objects": [{"type": "triangle", "vertices": v, "material": "ground"}
                        for v in ground + [occluder]]}


def floor_pixel(x_over_h: float) -> int:
    """The column of the floor point x = x_over_h * h on the centre row."""
    half_width = 5 * math.tan(math.radians(22.5))  # in units of h, at the floor
    return int(SIZE / 2 + x_over_h / half_width * SIZE / 2)


SHADOWED, LIT = KD * AMBIENT, KD * (AMBIENT + math.cos(math.radians(45)))
CASES = [(half, height, halves) for half in (1e2, 1e4, 1e6) for height in (1e-3, 1e-1, 1.0)
         for halves in (1, 2)]


@pytest.mark.parametrize("half, height, halves", CASES)
def test_the_reference_keeps_the_shadow(half, height, halves):
    image = render_reference(scene_from_dict(ground_scene(half, height, halves)))
    row = image[SIZE // 2]
    assert row[floor_pixel(1.0)] == pytest.approx([SHADOWED] * 3, abs=1e-9)
    assert row[floor_pixel(-1.0)] == pytest.approx([LIT] * 3, abs=1e-9)


@requires_device
@pytest.mark.parametrize("half, height, halves", CASES)
def test_fp32_kernels_keep_the_shadow_at_every_ground_size(tree_renderer, half, height, halves):
    scene = scene_from_dict(ground_scene(half, height, halves))
    image = tree_renderer.render(scene, features_for(scene).generic()).image  # a shared build
    row = image[SIZE // 2]
    np.testing.assert_allclose(row[floor_pixel(1.0)], [SHADOWED] * 3, atol=1e-5)
    np.testing.assert_allclose(row[floor_pixel(-1.0)], [LIT] * 3, atol=1e-5)
    # No acne or lost shadow anywhere else: the image is the reference's
    # (but where fp32 decides the shadow's or occluder's edge the other way).
    ref = render_reference(scene)
    assert np.mean(np.abs(image - ref).max(axis=-1) > 1e-4) <= 0.02
