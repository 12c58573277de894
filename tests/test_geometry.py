"""One rule for degenerate triangles: no area in float64. A single triangle
like that is a scene error, a mesh face is dropped with a count; both decide
with the same test. Slivers and needles with any area are kept."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import base_scene

from pycl_render import SceneError, scene_from_dict
from pycl_render.geometry import degenerate_triangles, unit_normals


# Corners 0, e1 = (1, 0, 0), e2 = (1, sin, 0): the sine of the angle between the edges.
def sliver(sine: float) -> list[list[float]]:
    return [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, sine, 0.0]]


@pytest.mark.parametrize("sine, degenerate", [(0.0, True), (1e-300, False), (1e-30, False),
                                              (1e-12, False), (1.0, False)])
def test_the_rule(sine, degenerate):
    assert bool(degenerate_triangles(np.array(sliver(sine)))) == degenerate
    zero_edge = np.array([[0.0, 0, 0], [0, 0, 0], [0, 1, 0]])
    assert degenerate_triangles(zero_edge)
    collinear = np.array([[0.0, 0, 0], [1, 2, 3], [2, 4, 6]])
    assert degenerate_triangles(collinear)
    needle = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1e-30, 0]])  # area 1e-30 of its size
    assert not degenerate_triangles(needle)


@pytest.mark.parametrize("scale", [1e-150, 1e-90, 1e-4, 1.0, 1e6, 1e150, 1e200])
def test_the_rule_and_the_normals_hold_at_any_scale(scale):
    # Products of such edges under- or overflow; the rule and the normals must not.
    corners = np.array([sliver(1.0), sliver(0.0), sliver(1e-30)]) * scale
    assert degenerate_triangles(corners).tolist() == [False, True, False]
    kept = corners[[0, 2]]
    normals = unit_normals(kept[:, 1] - kept[:, 0], kept[:, 2] - kept[:, 0])
    np.testing.assert_array_equal(normals, [[0, 0, 1], [0, 0, 1]])


@pytest.mark.parametrize("sine, degenerate", [(0.0, True), (1e-30, False)])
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
