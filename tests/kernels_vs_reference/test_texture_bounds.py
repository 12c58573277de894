"""A kernel never reads outside the texel buffer, whatever the texture
coordinates (`vt 1e+39 1` overflowed fp32 and indexed
the texels with NaN, a SIGSEGV). The loader reduces coordinates per face
and fp32 refuses what it cannot hold; this tests the kernels' own guard,
with coordinates no loader would pass on."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import SCENES

from pycl_render import load_scene
from pycl_render.errors import SceneError
from pycl_render.reference.renderer import render_reference
from pycl_render.scene.extent import check_extent
from pycl_render.scene.model import Mesh

SCENE = SCENES / "mtl_textures.toml"


def with_texcoords(value: float):
    """The textured scene, small, with every texture coordinate `value`."""
    scene = load_scene(SCENE).with_render(width=40, height=24, samples=1)
    objects = tuple(dataclasses.replace(o, texcoords=np.full_like(o.texcoords, value))
                    if isinstance(o, Mesh) and o.texcoords is not None else o
                    for o in scene.objects)
    return dataclasses.replace(scene, objects=objects)


@pytest.mark.parametrize("precision", ["fp32", "fp64"])
def test_nan_texture_coordinates_sample_the_first_texel(first_renderer, precision):
    scene = with_texcoords(np.nan).with_render(precision=precision)
    image = first_renderer.render(scene).image  # its own build: textures compiled in
    # u, v pinned to 0, as the reference does (its texel at u = 0, v = 0).
    expected = render_reference(scene)
    assert np.isfinite(image).all()
    np.testing.assert_allclose(image, expected, atol=2e-3)  # fp32's shading, not the texel


@pytest.mark.parametrize("value", [np.inf, 1e39])
def test_fp32_refuses_texture_coordinates_it_cannot_hold(value):
    scene = with_texcoords(value)
    with pytest.raises(SceneError, match=r"objects\[1\].file: texture coordinates up to "
                                         r"(inf|1e\+39) are beyond fp32.s range"):
        check_extent(scene, "fp32")
