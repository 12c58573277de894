"""The reference's grid: exactly the brute force's hits
and images, on hard rays (inside cells, parallel to axes, grazing faces,
through shared edges) and on the shipped mesh scenes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from bvh_cases import bvh_scene as make_bvh_scene
from bvh_cases import hard_rays
from conftest import SCENES

from pycl_render import load_scene
from pycl_render.reference import renderer as reference
from pycl_render.reference.grid import TriangleGrid
from pycl_render.reference.renderer import any_hit, geometry_of, nearest_hit, render_reference


@pytest.fixture(scope="module")
def bvh_scene(tmp_path_factory):
    return make_bvh_scene(tmp_path_factory.mktemp("bvh"))


def brute(geo):
    return dataclasses.replace(geo, grid=None)


@pytest.mark.parametrize("test", ["watertight", "moller"])
def test_grid_hits_are_the_brute_forces(bvh_scene, test):
    geo = geometry_of(bvh_scene.with_render(triangle_test=test))
    assert geo.grid is not None and len(geo.corners) > 1000
    origins, directions = hard_rays(np.random.default_rng(2), 2000)
    got, want = nearest_hit(geo, origins, directions), nearest_hit(brute(geo), origins, directions)
    for a, b in zip(got, want, strict=True):
        np.testing.assert_array_equal(a, b)
    assert (got[1] >= geo.n_spheres + geo.n_planes).mean() > 0.3  # most hits are triangles
    tmax = np.random.default_rng(3).uniform(0.01, 3, len(origins))
    skip = got[1]
    np.testing.assert_array_equal(any_hit(geo, origins, directions, tmax, skip),
                                  any_hit(brute(geo), origins, directions, tmax, skip))


@pytest.mark.parametrize("name", ["mesh_smooth.toml", "mesh_torus.toml"])
def test_grid_renders_the_brute_forces_image(name, monkeypatch):
    scene = load_scene(SCENES / name).with_render(width=40, height=30)
    fast = render_reference(scene)
    monkeypatch.setattr(reference, "GRID_MIN_TRIANGLES", 1 << 60)
    assert np.array_equal(fast, render_reference(scene))


def test_every_triangle_is_listed_in_the_cells_of_its_corners():
    rng = np.random.default_rng(4)
    corners = rng.uniform(-1, 1, (500, 1, 3)) + rng.uniform(-0.1, 0.1, (500, 3, 3))
    corners[:50, :, 1] = 0.0  # some flat, on a cell plane perhaps
    grid = TriangleGrid(corners)
    for k in range(3):
        cells = grid._flat(grid._cells_of(corners[:, k]))
        for tri, cell in enumerate(cells):
            listed = grid.cell_triangles[grid.cell_start[cell]:grid.cell_start[cell + 1]]
            assert tri in listed


def test_a_flat_mesh_and_a_huge_triangle_keep_the_grid_small():
    flat = np.zeros((2000, 3, 3))
    flat[:, :, [0, 2]] = np.random.default_rng(5).uniform(-1, 1, (2000, 3, 2))
    grid = TriangleGrid(flat)
    assert grid.shape[1] == 1 and np.prod(grid.shape) <= 4000
    huge = np.concatenate([flat, [[[-1e3, 0, -1e3], [1e3, 5, -1e3], [0, 0, 1e3]]]])
    grid = TriangleGrid(huge)
    assert len(grid.cell_triangles) <= 1 << 25
