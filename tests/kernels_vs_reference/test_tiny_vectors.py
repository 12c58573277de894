"""Direction vectors of any finite size: 1e-300
components pass the non-zero checks, so they must render as their
direction, scaled before they are normalised (their squared lengths
underflow), in the reference and the kernels alike."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from conftest import base_scene, generic_features

from pycl_render import scene_from_dict
from pycl_render.errors import SceneError
from pycl_render.kernel.packing import pack_scene
from pycl_render.reference.renderer import render_reference


def lit_scene() -> dict:
    """A sphere on a plane, lit by a spot and a directional light, seen from
    the origin (so that a look_at 1e-300 from the camera is representable)."""
    data = base_scene()
    data["camera"] = {"position": [0, 0, 0], "look_at": [0, -2, -6], "up": [0, 1, 0]}
    data["lights"] = [{"type": "spot", "position": [0, 2, -6], "direction": [0, -1, 0],
                       "cutoff": 40, "intensity": [1, 1, 1]},
                      {"type": "directional", "direction": [1, -1, -1], "intensity": [0.3] * 3}]
    data["objects"][0]["center"] = [0, -2, -6]
    data["objects"].append({"type": "plane", "point": [0, -3, 0], "normal": [0, 1, 0],
                            "material": "m"})
    return data


def tiny(data: dict) -> dict:
    """`data` with every direction-like vector scaled by 1e-300, the view
    direction too (look_at 1e-300 from the camera)."""
    data = copy.deepcopy(data)
    cam = data["camera"]
    cam["up"] = [c * 1e-300 for c in cam["up"]]
    cam["look_at"] = [c * 1e-300 for c in cam["look_at"]]
    for light in data["lights"]:
        light["direction"] = [c * 1e-300 for c in light["direction"]]
    data["objects"][1]["normal"] = [0, 1e-300, 0]
    return data


def test_tiny_vectors_render_as_their_directions_in_the_reference():
    plain = render_reference(scene_from_dict(lit_scene(), source="plain.json"))
    small = render_reference(scene_from_dict(tiny(lit_scene()), source="tiny.json"))
    assert np.isfinite(small).all() and small.max() > 0.1
    np.testing.assert_allclose(small, plain, atol=1e-12)


def test_tiny_vectors_are_packed_as_unit_vectors():
    packed = pack_scene(scene_from_dict(tiny(lit_scene()), source="tiny.json"), "fp64")
    normal = packed.planes["normal"][0, :3]
    np.testing.assert_allclose(normal, [0, 1, 0])


@pytest.mark.parametrize("precision", ["fp32", "fp64"])
def test_tiny_vectors_render_as_their_directions_in_the_kernels(first_renderer, precision):
    features = generic_features(precision, False)
    plain = first_renderer.render(scene_from_dict(lit_scene(), source="p.json"),
                                  features).image
    small = first_renderer.render(scene_from_dict(tiny(lit_scene()), source="t.json"),
                                  features).image
    # The unit vectors packed differ from the plain scene's by an ulp (one
    # normalises 1e-300 * v scaled up, the other v): far below 8-bit steps.
    assert small.max() > 0.1
    np.testing.assert_allclose(small, plain, atol=1e-5)


def test_up_of_1e300_along_the_view_is_still_parallel():
    data = lit_scene()
    data["camera"]["up"] = [0, -2e-300, -6e-300]
    with pytest.raises(SceneError, match="camera.up: must not be parallel"):
        scene_from_dict(data, source="s.json")
