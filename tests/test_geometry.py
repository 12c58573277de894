"""One rule for degenerate triangles: a single triangle is a scene error, a
mesh face is dropped with a count; both decide with the same test."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import base_scene

from pycl_render import SceneError, scene_from_dict
from pycl_render.geometry import DEGENERATE_SINE, degenerate_triangles


# Corners 0, e1 = (1, 0, 0), e2 = (1, sin, 0): the sine of the angle between the edges.
def sliver(sine: float) -> list[list[float]]:
    return [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, sine, 0.0]]


@pytest.mark.parametrize("sine, degenerate", [(0.0, True), (DEGENERATE_SINE / 2, True),
                                              (DEGENERATE_SINE * 4, False), (1.0, False)])
def test_the_rule(sine, degenerate):
    assert bool(degenerate_triangles(np.array(sliver(sine)))) == degenerate
    zero_edge = np.array([[0.0, 0, 0], [0, 0, 0], [0, 1, 0]])
    assert degenerate_triangles(zero_edge)


@pytest.mark.parametrize("scale", [1e-150, 1e-90, 1e-4, 1.0, 1e6, 1e150, 1e200])
def test_the_rule_holds_at_any_scale(scale):
    # Squared lengths of such edges under- or overflow; the rule must not.
    corners = np.array([sliver(1.0), sliver(DEGENERATE_SINE / 2), sliver(DEGENERATE_SINE * 4)])
    assert degenerate_triangles(corners * scale).tolist() == [False, True, False]


@pytest.mark.parametrize("sine, degenerate",
                         [(DEGENERATE_SINE / 2, True), (DEGENERATE_SINE * 4, False)])
def test_single_triangles_and_mesh_faces_share_it(tmp_path, sine, degenerate):
    data = base_scene()
    data["objects"] = [{"type": "triangle", "vertices": sliver(sine), "material": "m"}]
    if degenerate:
        with pytest.raises(SceneError, match=r"objects\[0\]\.vertices: degenerate triangle"):
            scene_from_dict(data)
    else:
        scene_from_dict(data)
    corners = sliver(sine)
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in corners] + ["v 0 1 0", "f 1 2 3", "f 1 2 4"]
    (tmp_path / "m.obj").write_text("\n".join(lines) + "\n")
    data["objects"] = [{"type": "mesh", "file": "m.obj", "material": "m"}]
    scene = scene_from_dict(data, source="s.toml", base_dir=tmp_path)
    assert len(scene.objects[0].corners) == (1 if degenerate else 2)
    assert bool(scene.warnings) == degenerate
