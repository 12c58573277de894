"""The BVH: same nearest hits as the linear loops and the reference, any hit
consistent with nearest hit, on rays chosen to be hard (starting inside
boxes, parallel to axes, grazing faces, through shared edges)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from bvh_cases import bvh_scene, hard_rays
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pycl_render import UserError, constants, scene_from_dict
from pycl_render.constants import BVH_STACK, LEAF_MAX_PRIMITIVES
from pycl_render.kernel import bvh
from pycl_render.kernel.features import features_for
from pycl_render.reference.renderer import geometry_of, nearest_hit


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    return bvh_scene(tmp_path_factory.mktemp("bvh"))


def _tree_and_linear(renderer, scene, origins, directions):
    """(t, prim) of the rays through the BVH and through the linear loops."""
    with_tree = features_for(scene)
    assert with_tree.bvh
    t_bvh, prim_bvh, _ = renderer.trace_rays(scene, origins, directions, with_tree)
    t_lin, prim_lin, _ = renderer.trace_rays(scene, origins, directions,
                                             dataclasses.replace(with_tree, bvh=False))
    return (t_bvh, prim_bvh), (t_lin, prim_lin)


@pytest.mark.parametrize("precision", ["fp32", "fp64"])
def test_bvh_matches_linear_loops(path_renderer, scene, precision):
    scene = scene.with_render(precision=precision)
    origins, directions = hard_rays(np.random.default_rng(1))
    (t_bvh, prim_bvh), (t_lin, prim_lin) = _tree_and_linear(path_renderer, scene, origins,
                                                            directions)
    # The same primitive tests in another order: identical t. The primitive
    # may differ only where two are hit at exactly the same t (a shared edge
    # or vertex), which both orders resolve by whichever came first.
    np.testing.assert_array_equal(t_bvh, t_lin)
    differ = prim_bvh != prim_lin
    assert differ.mean() < 0.01
    hit_rate = np.mean(prim_bvh >= 0)
    assert 0.3 < hit_rate < 0.99


def test_bvh_matches_reference(path_renderer, scene):
    origins, directions = hard_rays(np.random.default_rng(2), 3000)
    t, prim, _ = path_renderer.trace_rays(scene.with_render(precision="fp64"), origins, directions)
    t_ref, prim_ref, _, _ = nearest_hit(geometry_of(scene), origins, directions)
    hit = prim_ref >= 0
    assert np.array_equal(prim >= 0, hit)
    np.testing.assert_allclose(t[hit], t_ref[hit], rtol=1e-9)
    assert np.mean(prim[hit] != prim_ref[hit]) < 0.01  # ties at shared edges only


def test_any_hit_agrees_with_nearest_hit(path_renderer, scene):
    origins, directions = hard_rays(np.random.default_rng(3))
    t, prim, _ = path_renderer.trace_rays(scene, origins, directions)
    hit = prim >= 0
    far = np.where(hit, t * (1 + 1e-5), 1e30)
    near = np.where(hit, t * (1 - 1e-5), 1e30)
    blocked_far, _ = path_renderer.occluded_rays(scene, origins, directions, far)
    blocked_near, _ = path_renderer.occluded_rays(scene, origins, directions, near)
    assert np.array_equal(blocked_far, hit)
    assert not blocked_near[hit].any()


def _walk(tree: bvh.BVH):
    """Every (node, slot, child code) of the wide tree, and each node's
    number of references."""
    child = tree.nodes["child"]
    refs = np.zeros(len(child), int)
    for node in range(len(child)):
        codes = child[node]
        filled = np.flatnonzero(codes != 0)
        assert filled.tolist() == list(range(len(filled)))  # slots are filled from the front
        for slot in filled:
            if codes[slot] > 0:
                refs[codes[slot]] += 1
            yield node, slot, int(codes[slot])
    assert refs[0] == 0 and (refs[1:] == 1).all()  # a tree: one parent each, the root none


def _box(tree, node, slot):
    n = tree.nodes[node]
    return (np.array([n["lo_x"][slot], n["lo_y"][slot], n["lo_z"][slot]]),
            np.array([n["hi_x"][slot], n["hi_y"][slot], n["hi_z"][slot]]))


def _check_layout(tree, lo, hi, s_lo, s_hi):
    """Every primitive in exactly one leaf of its kind, leaves within
    leaf_max, every box holding what is below it."""
    assert sorted(tree.triangle_order.tolist()) == list(range(len(lo)))
    if len(s_lo):
        assert sorted(tree.sphere_items.tolist()) == list(range(len(s_lo)))
    assert tree.depth <= bvh.MAX_BINARY_DEPTH and tree.stack_need <= BVH_STACK
    covered = {0: np.zeros(len(lo), int), 1: np.zeros(len(s_lo), int)}
    for node, slot, code in _walk(tree):
        box_lo, box_hi = _box(tree, node, slot)
        if code > 0:  # the box holds every box of the child node
            inner = tree.nodes[code]
            filled = inner["child"] != 0
            for axis in "xyz":
                assert (inner[f"lo_{axis}"][filled] >= box_lo["xyz".index(axis)]).all()
                assert (inner[f"hi_{axis}"][filled] <= box_hi["xyz".index(axis)]).all()
            continue
        kind, count, first = bvh.decode_leaf(code)
        assert count <= tree.params.leaf_max
        covered[kind][first:first + count] += 1
        members = (tree.sphere_items if kind else tree.triangle_order)[first:first + count]
        member_lo, member_hi = (s_lo, s_hi) if kind else (lo, hi)
        assert (member_lo[members] >= box_lo).all() and (member_hi[members] <= box_hi).all()
    assert (covered[0] == 1).all() and (covered[1] == 1).all()
    _check_binary_layout(tree, lo, hi, s_lo, s_hi)


def _check_binary_layout(tree, lo, hi, s_lo, s_hi):
    """The rays path's binary nodes: the root first, every inner node one
    parent's child, each child box holding what is below it, every
    primitive in exactly one leaf (the same leaves as the wide tree's)."""
    nodes = tree.binary_nodes
    refs = np.zeros(len(nodes), int)
    covered = {0: np.zeros(len(lo), int), 1: np.zeros(len(s_lo), int)}

    def box(n, k):
        xy = nodes[n]["c0_xy" if k == 0 else "c1_xy"]
        z = nodes[n]["z"][2 * k: 2 * k + 2]
        return np.array([xy[0], xy[2], z[0]]), np.array([xy[1], xy[3], z[1]])

    assert (nodes[0]["child"][2:] == 0).all()  # the root: no parent, no sibling
    for n in range(len(nodes)):
        for k in range(2):
            code = int(nodes[n]["child"][k])
            if code == 0:
                assert len(nodes) == 1 and k == 1  # only a root that is one leaf
                continue
            box_lo, box_hi = box(n, k)
            if code > 0:
                refs[code] += 1
                # the links the rays path walks back up by (bvh_ray.cl)
                assert nodes[code]["child"][2] == n
                assert nodes[code]["child"][3] == nodes[n]["child"][1 - k]
                for j in range(2):
                    if nodes[code]["child"][j] != 0:
                        inner_lo, inner_hi = box(code, j)
                        assert (inner_lo >= box_lo).all() and (inner_hi <= box_hi).all()
                continue
            kind, count, first = bvh.decode_leaf(code)
            covered[kind][first:first + count] += 1
            members = (tree.sphere_items if kind else tree.triangle_order)[first:first + count]
            member_lo, member_hi = (s_lo, s_hi) if kind else (lo, hi)
            assert (member_lo[members] >= box_lo).all() and (member_hi[members] <= box_hi).all()
    assert refs[0] == 0 and (refs[1:] == 1).all()
    assert (covered[0] == 1).all() and (covered[1] == 1).all()
    assert tree.ray_levels_need <= constants.RAY_LEVELS


def test_build_quality_and_layout():
    rng = np.random.default_rng(4)
    centres = rng.uniform(-1, 1, (20000, 3))
    lo, hi = centres - 0.01, centres + 0.01
    s_centres = rng.uniform(-1, 1, (300, 3))
    s_lo, s_hi = s_centres - 0.05, s_centres + 0.05
    tree = bvh.build(lo, hi, s_lo, s_hi)
    assert tree.sah_cost < bvh.build(lo, hi, s_lo, s_hi,
                                     params=bvh.BvhParams(split="median")).sah_cost
    _check_layout(tree, lo, hi, s_lo, s_hi)


@pytest.mark.parametrize("triangles, spheres", [(1, 0), (0, 1), (3, 2), (9, 0), (17, 5), (1031, 0),
                                                (5000, 4097)])
def test_layout_at_any_size(triangles, spheres):
    rng = np.random.default_rng(triangles + 7 * spheres)
    lo = rng.uniform(-1, 1, (triangles, 3))
    s_lo = rng.uniform(-1, 1, (spheres, 3))
    hi, s_hi = lo + rng.uniform(0, 0.1, lo.shape), s_lo + 0.05
    _check_layout(bvh.build(lo, hi, s_lo, s_hi), lo, hi, s_lo, s_hi)


@pytest.mark.parametrize("leaf_max", [1, 4, LEAF_MAX_PRIMITIVES])
def test_leaf_codes_round_trip(leaf_max):
    first = np.array([0, 5, 123456])
    for count in range(1, leaf_max + 1):
        for spheres in (False, True):
            codes = bvh.leaf_code(first, np.full(3, count), np.full(3, spheres))
            assert (codes < 0).all()
            assert [bvh.decode_leaf(c) for c in codes] == [(spheres, count, f) for f in first]


def test_build_parameters_are_knobs():
    # Parameters go to the build (no module constants to patch): smaller
    # leaves give more nodes, and every tree keeps the layout's invariants.
    rng = np.random.default_rng(8)
    lo = rng.uniform(-1, 1, (3000, 3))
    hi = lo + 0.02
    default = bvh.build(lo, hi)
    small = bvh.build(lo, hi, params=bvh.BvhParams(leaf_max=2, mid_candidates=32))
    assert small.params.leaf_max == 2 and small.node_count > default.node_count
    _check_layout(small, lo, hi, np.zeros((0, 3)), np.zeros((0, 3)))
    with pytest.raises(ValueError, match="leaf_max"):
        bvh.BvhParams(leaf_max=LEAF_MAX_PRIMITIVES + 1)


def test_optimal_collapse_beats_greedy():
    rng = np.random.default_rng(5)
    centres = rng.uniform(-1, 1, (30000, 3))
    tree = bvh._binary_tree(centres.astype(np.float32) - 0.01, centres.astype(np.float32) + 0.01,
                            len(centres), bvh.BvhParams())
    optimal, greedy = bvh._optimal_children(tree), bvh._greedy_children(tree)
    assert bvh.wide_sah_cost(tree, optimal) < bvh.wide_sah_cost(tree, greedy)
    assert sum(map(len, optimal)) < sum(map(len, greedy))


def test_deep_nesting_stays_within_the_kernel_stack():
    # Nested boxes shrinking geometrically: SAH splits off the biggest few
    # at every level, which alone would go hundreds of levels deep, and a
    # ray in the smallest box meets every box.
    n = 20000
    size = 0.9 ** np.arange(n)
    lo, hi = np.zeros((n, 3)), np.stack([size, size, size], axis=1)
    tree = bvh.build(lo, hi)
    assert tree.depth <= bvh.MAX_BINARY_DEPTH and tree.stack_need <= BVH_STACK
    with pytest.raises(RuntimeError, match="exceeds"):  # without the median fallback
        bvh.build(lo, hi, params=bvh.BvhParams(sah_levels=10**6))


def test_nested_spheres_through_the_kernels(path_renderer):
    # 400 concentric spheres, rays from the centre: every ray passes every
    # box, the traversal's deepest stack; the tree must give the linear answer.
    spheres = [{"type": "sphere", "center": [0, 0, 0], "radius": 1.02 ** k, "material": "m"}
               for k in range(400)]
    scene = scene_from_dict({"camera": {"position": [0, 0, 5], "look_at": [0, 0, 0]},
                             "materials": {"m": {}}, "objects": spheres}, source="nested.toml")
    rng = np.random.default_rng(6)
    directions = rng.standard_normal((2000, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    origins = rng.uniform(-0.5, 0.5, (2000, 3))
    (t_bvh, prim_bvh), (t_lin, prim_lin) = _tree_and_linear(path_renderer, scene, origins,
                                                            directions)
    np.testing.assert_array_equal(t_bvh, t_lin)
    np.testing.assert_array_equal(prim_bvh, prim_lin)


def test_a_tree_deeper_than_the_rays_walk_is_refused_in_one_line(path_renderer, monkeypatch):
    """The rays path's overflow policy: no tree the builder makes needs more
    than the 64 levels its walk keeps track of (the nested spheres above
    need the most); a tree that would is refused before anything runs,
    never traced wrong."""
    from pycl_render import constants as shared

    if path_renderer.kernels != "rays":
        return  # the packets' stack bound is test_deep_nesting_stays_within_the_kernel_stack's
    spheres = [{"type": "sphere", "center": [0, 0, 0], "radius": 1.02 ** k, "material": "m"}
               for k in range(400)]
    scene = scene_from_dict({"camera": {"position": [0, 0, 5], "look_at": [0, 0, 0]},
                             "render": {"width": 8, "height": 8},
                             "materials": {"m": {}}, "objects": spheres}, source="nested.toml")
    packed, _, _ = path_renderer.upload(scene, features_for(scene))
    assert 4 < packed.bvh.ray_levels_need <= shared.RAY_LEVELS
    monkeypatch.setattr(shared, "RAY_LEVELS", packed.bvh.ray_levels_need - 1)
    fresh = type(path_renderer)(path_renderer.device, kernels="rays")  # nothing uploaded yet
    with pytest.raises(UserError, match=r"nested.toml: its BVH is \d+ levels deep, more than "
                                        r"the \d+ levels of inner nodes the rays path's walk "
                                        r"keeps track of; render it with --kernels packets or "
                                        r"--ray-bvh wide8"):
        fresh.render(scene)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scale=st.sampled_from([1e-30, 1e-4, 1.0, 1e6, 1e30]),
       offset=st.sampled_from([0.0, 1.0, -3e4, 1e6]), flat_axis=st.sampled_from([None, 0, 1, 2]),
       seed=st.integers(0, 2**16))
def test_quantised_boxes_hold_their_children(scale, offset, flat_axis, seed):
    """The rays path's wide8 tree (bvh.quantised_nodes): every box the
    kernel decodes holds the child's float32 box (so no hit is lost), at
    scene scales from 1e-30 to 1e30, far from the origin, on flat boxes;
    and it is tight: each bound within one step of its node's grid (plus
    float32's own spacing there) of the child's."""
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-1, 1, (600, 3)) * scale + offset * max(scale, 1.0)
    half = rng.uniform(0, 0.02, (600, 3)) * scale
    if flat_axis is not None:
        half[:, flat_axis] = 0.0
    tree = bvh.build(centres - half, centres + half)
    q = tree.quantised_nodes
    assert q.dtype.itemsize == 96 and len(q) == len(tree.nodes)
    decoded, nodes = bvh.decoded_boxes(q), tree.nodes
    filled = nodes["child"] != 0
    assert (q["child"] == nodes["child"]).all()
    for k, axis in enumerate("xyz"):
        lo, hi = nodes[f"lo_{axis}"][filled], nodes[f"hi_{axis}"][filled]
        d_lo, d_hi = decoded[f"lo_{axis}"][filled], decoded[f"hi_{axis}"][filled]
        assert (d_lo <= lo).all() and (d_hi >= hi).all()
        assert np.isfinite(d_lo).all() and np.isfinite(d_hi).all()
        exponent = ((q["exponents"].astype(np.int64) >> (8 * k)) & 255) - bvh.EXPONENT_BIAS
        step = np.broadcast_to(np.ldexp(1.0, exponent)[:, None], filled.shape)[filled]
        slack = step + np.spacing(np.maximum(np.abs(lo), np.abs(hi))).astype(np.float64)
        assert (lo - d_lo.astype(np.float64) <= slack).all()
        assert (d_hi.astype(np.float64) - hi <= slack).all()
