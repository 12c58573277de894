"""Traversal counters: the counting build's per-ray counts
equal those of a NumPy walk of the same tree that follows the kernels'
traversal step for step (kernels/bvh.cl for packets, bvh_ray.cl for rays:
both paths, tree_renderer; the rays' trail and stack builds alike), on a
small scene of
triangles and spheres; a ray that misses the root box visits one node;
and counting changes no pixel."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import DEVICES, renderer_on, requires_device

from pycl_render import scene_from_dict
from pycl_render.constants import FAR
from pycl_render.kernel import bvh
from pycl_render.kernel.features import features_for
from pycl_render.opencl import counters
from pycl_render.reference.renderer import intersect_sphere, intersect_triangle, triangle_setup

BOX_GROW = 1.0000000000000007  # kernels/bvh.cl PR_BOX_GROW in fp64


class PacketWalk:
    """kernels/bvh.cl's pr_bvh_nearest and pr_bvh_any in NumPy float64, one
    packet of rays at a time, counting as the PR_COUNTERS build does (per
    lane: nodes fetched while its ray met the node's box, child boxes
    tested at them, primitives tested for it)."""

    def __init__(self, packed):
        # the rays path's wide8 tree is walked as its kernel decodes it
        quantised = packed.layout == "wide_quantised"
        self.nodes = bvh.decoded_boxes(packed.bvh_nodes) if quantised else packed.bvh_nodes
        self.items = packed.bvh_items
        tri = packed.triangles
        self.corners = np.stack([tri[k][:, :3] for k in ("v0", "v1", "v2")], axis=1)
        self.spheres = packed.spheres["center_radius"]
        from pycl_render.constants import LEAF_COUNT_BITS
        self.count_bits = LEAF_COUNT_BITS

    def _leaf(self, code):
        leaf = -1 - code
        first = leaf >> (1 + self.count_bits)
        count = ((leaf >> 1) & ((1 << self.count_bits) - 1)) + 1
        return bool(leaf & 1), first, first + count

    def _child_hit(self, node, k, o, inv, tmax):
        n = self.nodes[node]
        t0, t1 = [], []
        for axis, name in enumerate("xyz"):
            a = (float(n[f"lo_{name}"][k]) - o[:, axis]) * inv[:, axis]
            b = (float(n[f"hi_{name}"][k]) - o[:, axis]) * inv[:, axis]
            t0.append(np.minimum(a, b))
            t1.append(np.maximum(a, b))
        t_in = np.maximum(np.maximum(t0[0], t0[1]), np.maximum(t0[2], 0.0))
        t_out = np.minimum(np.minimum(t1[0], t1[1]), np.minimum(t1[2], tmax)) * BOX_GROW
        return t_in <= t_out, t_in

    def _test(self, sphere, index, o, d, shear, tmax):
        if sphere:
            c = self.spheres[self.items[index]]
            return intersect_sphere(c[:3], c[3], o, d, tmax)
        return intersect_triangle(self.corners[index:index + 1], o, d, tmax, shear, False)[0][:, 0]

    def walk(self, o, d, tmax=None):
        """Counts (lanes, 4) of one packet: nearest-hit rays, or any-hit rays
        within (0, tmax)."""
        assert not (d == 0).any()  # the exact rule for flat lanes is not emulated
        lanes = len(o)
        inv = 1.0 / d
        shear = triangle_setup(d)
        nearest = tmax is None
        t = np.full(lanes, FAR["fp64"]) if nearest else np.asarray(tmax, float)
        blocked = np.zeros(lanes, bool)
        count = np.zeros((lanes, 4), np.int64)
        stack = []  # (node, lanes that met its box, sort key)
        node, want = 0, np.ones(lanes, bool)
        while True:
            live = want & ~blocked
            count[:, 0] += live
            base = len(stack)
            n = self.nodes[node]
            for k in range(8):
                c = int(n["child"][k])
                if c == 0:
                    break
                count[:, 1] += want & ~blocked
                m, near = self._child_hit(node, k, o, inv, t)
                m &= ~blocked
                if not m.any():
                    continue
                if c < 0:
                    sphere, first, end = self._leaf(c)
                    leaf_want = m & want
                    for i in range(first, end):
                        count[:, 3 if sphere else 2] += leaf_want & ~blocked
                        hit = self._test(sphere, i, o, d, shear, t)
                        if nearest:
                            t = np.where(hit > 0, hit, t)
                        else:
                            blocked |= hit > 0
                            if not sphere and blocked.all():
                                break
                    if not nearest and blocked.all():
                        return count
                    continue
                key = np.where(m, near, FAR["fp64"]).min()
                if nearest:  # the kernels' insertion: the nearest child is popped first
                    j = len(stack)
                    while j > base and stack[j - 1][2] < key:
                        j -= 1
                    stack.insert(j, (c, m & want, key))
                else:
                    stack.append((c, m & want, key))
            if not stack:
                return count
            node, want, _ = stack.pop()


class RayWalk(PacketWalk):
    """kernels/bvh_ray.cl's traversal of the binary tree (the rays path), one
    ray at a time, counting as its PR_COUNTERS build does: each node
    fetched, its non-empty child boxes tested, the primitives tested."""

    def _box(self, node, k, o, inv, tmax):
        n = self.nodes[node]
        xy = n["c0_xy" if k == 0 else "c1_xy"]
        z = n["z"][2 * k: 2 * k + 2]
        lo, hi = np.array([xy[0], xy[2], z[0]], float), np.array([xy[1], xy[3], z[1]], float)
        a, b = (lo - o[0]) * inv[0], (hi - o[0]) * inv[0]
        t_in = max(np.minimum(a, b).max(), 0.0)
        t_out = min(np.maximum(a, b).min(), tmax) * BOX_GROW
        return t_in <= t_out, t_in

    def walk(self, o, d, tmax=None):
        assert len(o) == 1 and not (d == 0).any()
        inv, shear = 1.0 / d, triangle_setup(d)
        nearest = tmax is None
        t = FAR["fp64"] if nearest else float(tmax[0])
        count = np.zeros((1, 4), np.int64)
        stack, node = [], 0
        while True:
            n = self.nodes[node]
            count[0, 0] += 1
            codes = [int(c) for c in n["child"][:2]]
            hits = []
            for k, c in enumerate(codes):
                count[0, 1] += c != 0
                hits.append((False, 0.0) if c == 0 else self._box(node, k, o, inv, t))
            met = [hit for hit, _ in hits]
            for k, c in enumerate(codes):
                if met[k] and c < 0:
                    met[k] = False
                    sphere, first, end = self._leaf(c)
                    blocked = False
                    for i in range(first, end):
                        count[0, 3 if sphere else 2] += not blocked
                        hit = self._test(sphere, i, o, d, shear, t)[0]
                        if nearest and hit > 0:
                            t = hit
                        blocked |= not nearest and hit > 0
                    if blocked:
                        return count
            if met[0] and met[1]:
                first = 0 if nearest and hits[0][1] <= hits[1][1] or not nearest else 1
                stack.append(codes[1 - first])
                node = codes[first]
            elif met[0] or met[1]:
                node = codes[0] if met[0] else codes[1]
            elif stack:
                node = stack.pop()
            else:
                return count


def walk_all(walk, origins, directions, lanes, tmax=None):
    out = []
    for first in range(0, len(origins), lanes):
        s = slice(first, first + lanes)
        out.append(walk.walk(origins[s], directions[s], None if tmax is None else tmax[s]))
    return np.concatenate(out)


@pytest.fixture(scope="module")
def scene():
    rng = np.random.default_rng(11)
    centres = rng.uniform(-1, 1, (300, 3))
    soup = [{"type": "triangle", "vertices": (c + rng.uniform(-0.12, 0.12, (3, 3))).tolist(),
             "material": "m"} for c in centres]
    spheres = [{"type": "sphere", "center": rng.uniform(-1, 1, 3).tolist(),
                "radius": float(rng.uniform(0.03, 0.15)), "material": "m"} for _ in range(40)]
    data = {"camera": {"position": [0, 0.5, 4], "look_at": [0, 0, 0], "fov": 40},
            "render": {"width": 48, "height": 32, "precision": "fp64"},
            "materials": {"m": {}},
            "lights": [{"type": "point", "position": [2, 3, 3]},
                       {"type": "directional", "direction": [-0.3, -1, -0.2]}],
            "objects": [*soup, *spheres]}
    return scene_from_dict(data, source="counters.toml")


def rays(rng, n):
    origins = rng.uniform(-1.5, 1.5, (n, 3))  # inside and outside the root box
    directions = rng.standard_normal((n, 3))
    # A packet of rays leaving the scene away from it: they miss the root box.
    origins[:16] = [3.0, 3.0, 3.0]
    directions[:16] = np.abs(directions[:16]) + 0.1
    return origins, directions / np.linalg.norm(directions, axis=1, keepdims=True)


@requires_device
def test_counts_equal_a_numpy_walk_of_the_same_tree(tree_renderer, scene):
    f = dataclasses.replace(tree_renderer.resolve(features_for(scene)), counters=True)
    assert f.bvh and f.precision == "fp64"  # fp64: the walk's float64 box tests are the kernels'
    packed, _, _ = tree_renderer.upload(scene, f)
    walk = RayWalk(packed) if f.tree_layout == "binary" else PacketWalk(packed)
    rng = np.random.default_rng(3)
    origins, directions = rays(rng, 960)

    nearest = tree_renderer.count_rays(scene, origins, directions, features=f)
    expected = walk_all(walk, origins, directions, f.lanes)
    assert (nearest == expected).all(), np.argwhere(nearest != expected)[:5]
    assert nearest[:, 0].max() > 2 and nearest[:, 2].max() > 0 and nearest[:, 3].max() > 0

    tmax = rng.uniform(0.1, 3.0, len(origins))
    shadow = tree_renderer.count_rays(scene, origins, directions, tmax, features=f)
    expected = walk_all(walk, origins, directions, f.lanes, tmax)
    assert (shadow == expected).all(), np.argwhere(shadow != expected)[:5]
    assert (shadow[:, 0] < nearest[:, 0]).any()  # shadow rays stop at the first blocker


@requires_device
def test_the_rays_stack_build_walks_as_the_trail(scene):
    """bvh_ray.cl's default walk keeps a trail of bits where its stack
    build (PR_RAY_STACKED = 1, kept for a GPU to time the two) keeps a
    stack: both must visit the walk's nodes in the walk's order, so their
    counts, hits and images are the same."""
    renderer = renderer_on(DEVICES[0], kernels="rays")
    trail = dataclasses.replace(renderer.resolve(features_for(scene)), counters=True)
    stacked = dataclasses.replace(trail, extra_defines=(("PR_RAY_STACKED", "1"),))
    packed, _, _ = renderer.upload(scene, trail)
    walk = RayWalk(packed)
    rng = np.random.default_rng(4)
    origins, directions = rays(rng, 256)
    tmax = rng.uniform(0.1, 3.0, len(origins))
    for limit in (None, tmax):
        expected = walk_all(walk, origins, directions, 1, limit)
        for f in (trail, stacked):
            counts = renderer.count_rays(scene, origins, directions, limit, features=f)
            assert (counts == expected).all(), np.argwhere(counts != expected)[:5]
    plain = [dataclasses.replace(f, counters=False) for f in (trail, stacked)]
    images = [renderer.render(scene, f).image for f in plain]
    np.testing.assert_array_equal(images[0], images[1])


@requires_device
def test_a_ray_that_misses_the_root_box_visits_one_node(tree_renderer, scene):
    f = dataclasses.replace(tree_renderer.resolve(features_for(scene)), counters=True)
    packed, _, _ = tree_renderer.upload(scene, f)
    root_children = int((packed.bvh_nodes[0]["child"] != 0).sum())
    origins, directions = rays(np.random.default_rng(5), 64)
    for tmax in (None, np.full(64, 100.0)):
        counts = tree_renderer.count_rays(scene, origins, directions, tmax, features=f)
        assert (counts[:16] == [1, root_children, 0, 0]).all()
        assert (counts[16:, 0] > 1).any()  # the others enter the tree


@requires_device
@pytest.mark.parametrize("bvh,shadows", [(True, True), (False, True), (True, False)])
def test_a_counting_render_is_the_same_image_with_every_ray_counted(tree_renderer, scene, bvh,
                                                                     shadows):
    scene = scene.with_render(shadows=shadows)
    f = dataclasses.replace(tree_renderer.resolve(features_for(scene)), bvh=bvh)
    plain = tree_renderer.render(scene, f)
    counted = tree_renderer.render(scene, dataclasses.replace(f, counters=True))
    assert np.array_equal(plain.image, counted.image) and plain.counters is None
    tally = counted.counters
    assert len(tally["primary"]) == scene.render.width * scene.render.height
    assert len(tally["shadow"]) == counted.rays["shadow"]
    assert (counted.rays["shadow"] > 0) == shadows
    if not bvh:  # the linear loops test every primitive for every primary ray
        assert (tally["primary"] == [0, 0, 300, 40]).all()
    stats = counters.summary(tally)
    assert stats["primary"]["rays"] == len(tally["primary"])
    for name in counters.FIELDS:
        column = tally["primary"][:, counters.FIELDS.index(name)]
        assert stats["primary"][name]["mean"] == pytest.approx(column.mean())
        assert (column <= stats["primary"][name]["p99"]).mean() >= 0.99
        assert stats["primary"][name]["max"] == column.max()


def test_summary_of_no_rays_and_the_p99_rank():
    stats = counters.summary({"primary": np.arange(400).reshape(100, 4) // 4,
                              "shadow": np.zeros((0, 4), np.int32)})
    assert stats["primary"]["nodes"] == {"mean": 49.5, "p99": 98, "max": 99}
    assert stats["shadow"]["rays"] == 0 and stats["shadow"]["boxes"]["p99"] == 0


def test_a_counting_band_keeps_its_counts_within_the_bound():
    row = 1280 * 4
    band = counters.counters_band(1 << 20, row, samples=64, lights=8)
    assert band % row == 0 and band * 64 * 9 * 16 <= counters.COUNTER_BAND_BYTES
    assert counters.counters_band(1 << 20, row, samples=1, lights=0) == (1 << 20) // row * row
    assert counters.counters_band(1 << 20, row, 1024, 1000) == row  # a row at least
