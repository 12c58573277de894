"""Packing a scene into the kernels' arrays, and the BVH cache."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SCENES

from pycl_render import load_scene
from pycl_render.kernel.bvh import BvhParams
from pycl_render.kernel.packing import BvhCache, pack_scene


@pytest.fixture(scope="module")
def mesh():
    return load_scene(SCENES / "mesh_smooth.toml").at_frame(1)


def test_pack_scene_with_and_without_a_tree(mesh):
    flat = pack_scene(mesh, "fp32")
    tree = pack_scene(mesh, "fp64", BvhParams())
    assert flat.bvh is None and tree.bvh is not None and tree.accel_s > 0
    assert tree.triangles.dtype["v0"].base == np.float64
    n = len(flat.triangle_order)
    assert sorted(tree.triangle_order.tolist()) == list(range(n)) == flat.triangle_order.tolist()
    names = [name for name, _ in tree.kernel_arrays()]
    assert names == ["frame", "spheres", "planes", "triangles", "vertex_normals",
                     "vertex_colours", "materials", "lights", "bvh_nodes", "bvh_items",
                     "texcoords", "texcoords1", "tangents", "textures", "texmaps", "texels", "srgb"]
    first = int(tree.frame["n_spheres"][0] + tree.frame["n_planes"][0])
    kernel_ids = np.array([-1, first, first + n - 1])
    assert tree.scene_prims(kernel_ids).tolist() == \
        [-1, first + tree.triangle_order[0], first + tree.triangle_order[-1]]


def test_bvh_cache_keys_on_geometry_and_parameters(mesh):
    cache = BvhCache(capacity=2)
    built = pack_scene(mesh, "fp32", BvhParams(), cache).bvh
    again = pack_scene(mesh, "fp64", BvhParams(), cache).bvh  # another precision, the same tree
    assert not built.reused and again.reused and again.build_s == built.build_s
    assert np.array_equal(again.nodes, built.nodes)
    other = pack_scene(mesh, "fp32", BvhParams(leaf_max=2), cache).bvh
    assert not other.reused and other.params.leaf_max == 2 and len(cache) == 2
    pack_scene(mesh, "fp32", BvhParams(leaf_max=3), cache)  # the bound drops the oldest
    assert len(cache) == 2
    assert not pack_scene(mesh, "fp32", BvhParams(), cache).bvh.reused
    cache.clear()
    assert len(cache) == 0
