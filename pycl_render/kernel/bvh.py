"""8-wide bounding volume hierarchy over spheres and triangles, built in NumPy.

Method, vectorised over whole levels of nodes:

1. Primitives are sorted by the 63-bit Morton code of their box centre
   (triangles first, then spheres: the root splits the kinds, so every
   leaf holds one kind).
2. A binary tree, top-down, one level of nodes at a time, each node split
   by the surface area heuristic (SAH) along the Morton order, at the
   boundaries of cells of 2^k consecutive primitives whose boxes come
   pre-reduced (a pyramid over the sorted boxes): up to `candidates` cells
   in big nodes, `mid_candidates` in smaller ones (so every position in
   nodes of up to `mid_candidates`); nodes of up to `sah_min` count leaf
   cost in whole groups of `group` (BvhParams). Leaves hold up to
   `leaf_max` primitives. Levels are shared between two threads. Boxes are
   computed exactly, bottom up, from the primitives' boxes rounded outward
   to float32.
3. Collapse to 8-wide nodes minimising the SAH cost of the wide tree
   (Ylitie, Karras and Laine's dynamic programme, HPG 2017), or greedily
   (Embree's BVH8: open the child of largest area) where the optimum could
   overflow the traversal stack.

Layout (kernels/common.h pr_node8, read by kernels/bvh.cl): node 0 is the
root; a child code c > 0 is inner node c, 0 an empty slot (slots fill from
the front), c < 0 a leaf with L = -1 - c: bit 0 the kind (1: spheres),
the next LEAF_COUNT_BITS bits the primitive count minus one, the rest the
first primitive, in the triangles (stored in `triangle_order`) or in the
sphere items (`leaf_code`, `decode_leaf`).
"""

from __future__ import annotations

import concurrent.futures
import functools
import os
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from ..constants import BVH_STACK, LEAF_COUNT_BITS, LEAF_MAX_PRIMITIVES
from .layout import struct_dtype

WIDTH = 8              # children per node: pr_node8's one real8 box test
MAX_BINARY_DEPTH = 64  # sah_levels (40) + log2 of the most primitives (2^24)
TRAVERSAL_COST = 1.0   # binary SAH cost (a report): a node visit against one primitive test
PARALLEL_MIN = 2048    # nodes in a level worth splitting over two threads
LEAF_FIRST_SHIFT = 1 + LEAF_COUNT_BITS  # a leaf code's bits: kind, count - 1, first
# The trees a build can send (Features.tree_layout), by their node structs:
# the packets' 8-wide tree, the rays path's binary or quantised 8-wide one.
NODE_STRUCTS = {"wide": "pr_node8", "binary": "pr_node2", "wide_quantised": "pr_node8q"}
LAYOUTS = tuple(NODE_STRUCTS)
QUANT_STEPS = 255      # a quantised bound is a byte: 0..255 steps from the node's corner
EXPONENT_BIAS = 127    # the steps' exponents are stored as float32's (2^(b - 127))
MIN_EXPONENT = -126    # the least normal float32 power of two: q * 2^e stays exact


@dataclass(frozen=True)
class BvhParams:
    """The knobs of the build (defaults: the measured choices, see
    docs/performance.md).

    Part of the BVH cache key: a tree is reused only for the same geometry
    built with the same parameters.
    """

    leaf_max: int = LEAF_MAX_PRIMITIVES  # primitives per leaf at most (the kernels' limit)
    group: int = 4            # small nodes count their leaves' cost in groups of this many
    candidates: int = 32      # split positions tried in big nodes (more than 64 mid_candidates
    mid_candidates: int = 16  # primitives), and in smaller ones, along the Morton order
    sah_min: int = 16         # nodes of at most this many count leaf cost in whole groups
    # Deeper levels split at the median: depth <= sah_levels + log2(n). Above
    # 40, deep geometry can pass MAX_BINARY_DEPTH, and the build then raises.
    sah_levels: int = 40
    node_cost: float = 1.0    # wide SAH: cost of a node visit (the collapse minimises node
    leaf_cost: float = 1.0    # areas: the leaves are fixed) and of a primitive test
    split: str = "sah"        # "median": every node at the middle of its Morton range (LBVH-like)

    def __post_init__(self):
        if not 1 <= self.leaf_max <= LEAF_MAX_PRIMITIVES:
            raise ValueError(f"leaf_max must be in [1, {LEAF_MAX_PRIMITIVES}], got {self.leaf_max}")
        for name in ("group", "candidates", "mid_candidates", "sah_min"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.sah_levels < 0 or self.node_cost < 0 or self.leaf_cost <= 0:
            raise ValueError("sah_levels and node_cost must be >= 0, leaf_cost > 0")
        if self.split not in ("sah", "median"):
            raise ValueError(f"split must be 'sah' or 'median', got {self.split!r}")


def leaf_code(first: np.ndarray, count: np.ndarray, spheres: np.ndarray) -> np.ndarray:
    """Child codes (< 0) of leaves of `count` primitives from `first` of a kind."""
    return -1 - ((first << LEAF_FIRST_SHIFT) | ((count - 1) << 1) | spheres.astype(np.int64))


def decode_leaf(code: int) -> tuple[bool, int, int]:
    """(spheres, count, first) of a leaf's child code, as kernels/bvh.cl reads it."""
    leaf = -1 - int(code)
    return bool(leaf & 1), ((leaf >> 1) & (LEAF_MAX_PRIMITIVES - 1)) + 1, leaf >> LEAF_FIRST_SHIFT


@dataclass
class BinaryTree:
    """The binary SAH tree, nodes numbered breadth first by level."""

    lo: np.ndarray        # (N, 3) float32 boxes
    hi: np.ndarray
    left: np.ndarray      # first child (the second is left + 1), -1 for a leaf
    start: np.ndarray     # a leaf's primitives: order[start : start + count]
    count: np.ndarray
    order: np.ndarray     # primitive ids (triangles, then spheres + n_tri) in leaf order
    depth: int            # levels
    offsets: np.ndarray   # first node of each level (and the total)


@dataclass
class BVH:
    nodes: np.ndarray           # (M,) structured: layout's pr_node8
    binary_nodes: np.ndarray    # (B,) structured: layout's pr_node2, the rays path's tree
    triangle_order: np.ndarray  # (T,) the triangles in leaf order
    sphere_items: np.ndarray    # (S,) int32 the spheres in leaf order
    build_s: float
    depth: int                  # levels of the binary tree
    wide_depth: int             # levels of the 8-wide tree
    stack_need: int             # most traversal stack entries any ray can use
    sah_cost: float             # of the binary tree, see binary_sah_cost
    params: BvhParams = field(default_factory=BvhParams)
    reused: bool = False        # served from a BvhCache: built earlier, build_s ago

    @property
    def node_count(self) -> int:
        return len(self.nodes)

    @functools.cached_property
    def quantised_nodes(self) -> np.ndarray:
        """The 8-wide tree as pr_node8q (quantised_nodes), made on first use."""
        return quantised_nodes(self.nodes)

    def layout_nodes(self, layout: str) -> np.ndarray:
        """The nodes of the tree in `layout` (LAYOUTS)."""
        if layout == "wide":
            return self.nodes
        if layout == "binary":
            return self.binary_nodes
        if layout == "wide_quantised":
            return self.quantised_nodes
        raise ValueError(f"layout must be one of {LAYOUTS}, got {layout!r}")

    def nbytes(self, layout: str) -> int:
        """Device bytes of the tree itself (the layout's nodes and sphere items)."""
        return self.layout_nodes(layout).nbytes + self.sphere_items.nbytes

    @property
    def ray_levels_need(self) -> int:
        """The levels of inner nodes of the binary tree, which the rays
        path's walk keeps track of (bvh_ray.cl: a bit of its trail, or an
        entry of its stack build, per level below the root)."""
        return max(self.depth - 1, 0)


def _spread_bits(x: np.ndarray) -> np.ndarray:
    """Insert two zero bits between each of the low 21 bits."""
    x = x.astype(np.uint64) & np.uint64(0x1FFFFF)
    for shift, mask in ((32, 0x1F00000000FFFF), (16, 0x1F0000FF0000FF), (8, 0x100F00F00F00F00F),
                        (4, 0x10C30C30C30C30C3), (2, 0x1249249249249249)):
        x = (x | (x << np.uint64(shift))) & np.uint64(mask)
    return x


def morton_codes(centres: np.ndarray) -> np.ndarray:
    lo, hi = centres.min(axis=0), centres.max(axis=0)
    extent = np.where(hi > lo, hi - lo, 1.0)
    q = np.clip((centres - lo) / extent * 2097151.0, 0, 2097151).astype(np.uint64)
    return (_spread_bits(q[:, 0]) << np.uint64(2)) | (_spread_bits(q[:, 1]) << np.uint64(1)) | \
        _spread_bits(q[:, 2])


def _half_area(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    # In float64: float32 boxes wider than 1.8e19 (fp64 scenes reach 1e30)
    # would overflow their products, and the SAH would compare infinities.
    d = np.maximum(hi - lo, 0.0).astype(np.float64)
    return d[..., 0] * d[..., 1] + d[..., 1] * d[..., 2] + d[..., 2] * d[..., 0]


def build(tri_lo: np.ndarray, tri_hi: np.ndarray, sphere_lo: np.ndarray | None = None,
          sphere_hi: np.ndarray | None = None, params: BvhParams = BvhParams()) -> BVH:
    """The tree over triangles and spheres with boxes (N, 3) lo/hi."""
    start_time = time.perf_counter()
    if sphere_lo is None:
        sphere_lo = sphere_hi = np.zeros((0, 3))
    n_tri = len(tri_lo)
    # Boxes rounded outward to float32 once: every box built from them
    # contains its primitives, and the build moves half the bytes.
    lo = _round_down(np.concatenate([tri_lo, sphere_lo]))
    hi = _round_up(np.concatenate([tri_hi, sphere_hi]))
    if not len(lo):
        raise ValueError("a BVH needs at least one primitive")
    tree = _binary_tree(lo, hi, n_tri, params)

    # Leaves are ranges of `order`, which lists the triangles first: the
    # kernels' triangles (and sphere items) are stored in that order.
    order, leaf = tree.order, tree.left < 0
    start, count = tree.start[leaf], tree.count[leaf]
    spheres = start >= n_tri
    first = np.where(spheres, start - n_tri, start)
    codes = np.zeros(len(tree.left), np.int64)
    codes[leaf] = leaf_code(first, count, spheres)

    nodes, wide_depth, stack_need = _collapse(tree, codes, params)
    # Only past 2^24 primitives, or with sah_levels above 40:
    if tree.depth > MAX_BINARY_DEPTH or stack_need > BVH_STACK:
        raise RuntimeError(f"BVH depth {tree.depth} (stack {stack_need}) exceeds what the "
                           f"kernels allow ({MAX_BINARY_DEPTH}, {BVH_STACK})")
    sphere_items = (order[n_tri:] - n_tri).astype(np.int32)
    if not len(sphere_items):
        sphere_items = np.full(1, -1, np.int32)  # OpenCL has no empty buffers
    return BVH(nodes, binary_nodes(tree, codes), order[:n_tri], sphere_items,
               time.perf_counter() - start_time, tree.depth, wide_depth, stack_need,
               binary_sah_cost(tree), params)


def binary_nodes(tree: BinaryTree, codes: np.ndarray) -> np.ndarray:
    """The pr_node2 array of the binary tree itself (the rays path's,
    kernels/bvh_ray.cl): one node per inner node, the root first, each
    holding its two children's boxes and codes (leaves as in pr_node8: the
    same `codes`, the same leaf order), then its parent and its sibling's
    code. A tree that is one leaf becomes a root whose second slot is empty
    (code 0)."""
    left = tree.left
    inner = np.flatnonzero(left >= 0)
    nodes = np.zeros(max(len(inner), 1), struct_dtype("pr_node2", "fp32"))
    if not len(inner):  # one leaf: the root's first child
        lo, hi = tree.lo[0], tree.hi[0]
        nodes["c0_xy"][0] = (lo[0], hi[0], lo[1], hi[1])
        nodes["z"][0, :2] = (lo[2], hi[2])
        nodes["child"][0, 0] = codes[0]
        return nodes
    index = np.full(len(left), -1, np.int64)
    index[inner] = np.arange(len(inner))  # breadth first: the root is node 0
    children = np.stack([left[inner], left[inner] + 1], axis=1)     # (B, 2) binary ids
    code = np.where(left[children] >= 0, index[children], codes[children])
    lo, hi = tree.lo[children], tree.hi[children]                   # (B, 2, 3) float32
    nodes["c0_xy"] = np.stack([lo[:, 0, 0], hi[:, 0, 0], lo[:, 0, 1], hi[:, 0, 1]], axis=1)
    nodes["c1_xy"] = np.stack([lo[:, 1, 0], hi[:, 1, 0], lo[:, 1, 1], hi[:, 1, 1]], axis=1)
    nodes["z"] = np.stack([lo[:, 0, 2], hi[:, 0, 2], lo[:, 1, 2], hi[:, 1, 2]], axis=1)
    nodes["child"][:, :2] = code
    # The links the walk back up uses (bvh_ray.cl, pr_node2_next): an inner
    # node's parent and its sibling's code; the root's are 0, never read.
    inner_children = index[children] >= 0
    rows = index[children[inner_children]]
    nodes["child"][rows, 2] = np.nonzero(inner_children)[0]
    nodes["child"][rows, 3] = code[:, ::-1][inner_children]
    return nodes


def quantised_nodes(nodes: np.ndarray) -> np.ndarray:
    """The pr_node8q array of the 8-wide tree `nodes` (pr_node8), the rays
    path's "wide8" tree (kernels/bvh.cl): per node and axis, a grid of
    QUANT_STEPS steps of 2^e from the low corner of the node's box, e the
    least that spans the box; each child bound becomes the grid byte below
    (lo) or above (hi) it (Ylitie, Karras and Laine, "Efficient Incoherent
    Ray Traversal on GPUs Through Compressed Wide BVHs", HPG 2017). The
    kernel decodes a bound as origin + q * 2^e in float32: q * 2^e is
    exact (8 bits on a normal power of two), so that one rounding is the
    only one, and each byte here is moved outward until the decoded bound,
    computed so, holds the child's box. The codes are pr_node8's."""
    out = np.zeros(len(nodes), struct_dtype("pr_node8q", "fp32"))
    out["child"] = nodes["child"]
    filled = nodes["child"] != 0
    any_filled = filled.any(axis=1)
    exponents = np.zeros(len(nodes), np.int64)
    for axis, name in enumerate("xyz"):
        lo = nodes[f"lo_{name}"]
        hi = nodes[f"hi_{name}"]
        origin = np.where(any_filled, np.where(filled, lo, np.inf).min(axis=1), 0).astype(
            np.float32)
        top = np.where(any_filled, np.where(filled, hi, -np.inf).max(axis=1), 0).astype(
            np.float32)
        extent = top.astype(np.float64) - origin.astype(np.float64)
        with np.errstate(divide="ignore"):
            e = np.ceil(np.log2(np.maximum(extent, 0) / QUANT_STEPS))
        e = np.clip(np.where(np.isfinite(e), e, MIN_EXPONENT), MIN_EXPONENT, None).astype(np.int64)
        while True:  # the whole grid must reach the top, as the kernel rounds it
            short = _decode(origin, np.full(len(e), QUANT_STEPS), e) < top
            if not short.any():
                break
            e[short] += 1
        exponents |= (e + EXPONENT_BIAS) << (8 * axis)
        step = np.ldexp(1.0, e)[:, None]
        q_lo = np.clip(np.floor((lo - origin[:, None].astype(np.float64)) / step), 0, QUANT_STEPS)
        q_hi = np.clip(np.ceil((hi - origin[:, None].astype(np.float64)) / step), 0, QUANT_STEPS)
        q_lo, q_hi = q_lo.astype(np.int64), q_hi.astype(np.int64)
        e_rows = np.broadcast_to(e[:, None], lo.shape)
        o_rows = np.broadcast_to(origin[:, None], lo.shape)
        while True:  # outward until each decoded bound holds its child's
            low = filled & (_decode(o_rows, q_lo, e_rows) > lo)
            high = filled & (_decode(o_rows, q_hi, e_rows) < hi)
            if not (low.any() or high.any()):
                break
            q_lo[low] -= 1  # q 0 decodes to origin itself, the least bound
            q_hi[high] += 1  # q QUANT_STEPS reaches the top (the exponent loop)
        out[f"origin_{name}"] = origin
        out[f"lo_{name}"] = np.where(filled, q_lo, 0)
        out[f"hi_{name}"] = np.where(filled, q_hi, 0)
    out["exponents"] = exponents
    return out


def _decode(origin: np.ndarray, q: np.ndarray, exponent: np.ndarray) -> np.ndarray:
    """A quantised bound as the kernel computes it: origin + q * 2^e in
    float32 (the product exact, one rounding to nearest)."""
    step = np.ldexp(np.float32(1), exponent).astype(np.float32)
    return origin + q.astype(np.float32) * step


def decoded_boxes(quantised: np.ndarray) -> np.ndarray:
    """pr_node8q -> the pr_node8 of the boxes the kernel decodes from it
    (what a walk of the tree must test: tests/opencl/test_counters.py)."""
    out = np.zeros(len(quantised), struct_dtype("pr_node8", "fp32"))
    out["child"] = quantised["child"]
    for axis, name in enumerate("xyz"):
        e = ((quantised["exponents"].astype(np.int64) >> (8 * axis)) & 255) - EXPONENT_BIAS
        origin = quantised[f"origin_{name}"][:, None]
        for end in ("lo", "hi"):
            out[f"{end}_{name}"] = _decode(origin, quantised[f"{end}_{name}"],
                                           np.broadcast_to(e[:, None], origin.shape[:1] + (8,)))
    return out


def _binary_tree(lo: np.ndarray, hi: np.ndarray, n_tri: int, params: BvhParams) -> BinaryTree:
    """Binary tree over the primitives (triangles first, then spheres),
    leaves of up to params.leaf_max of one kind. Nodes are numbered breadth
    first, the children of node i at left[i], left[i] + 1 (left -1: a leaf
    of order[start[i] : start[i] + count[i]]); boxes lo, hi in float32."""
    n = len(lo)
    codes = morton_codes((lo + hi) * 0.5)
    codes[n_tri:] |= np.uint64(1 << 63)  # spheres after triangles: the root splits the kinds
    order = np.argsort(codes, kind="stable")
    # Per-axis rows (3, N) in Morton order: gathers and scans run on contiguous memory.
    lo_axes = np.ascontiguousarray(lo[order].T)
    hi_axes = np.ascontiguousarray(hi[order].T)

    # Per kind, the rows at every power-of-two coarseness (cells of 2^k
    # consecutive primitives): split candidates are cell boundaries.
    kinds = [(0, n_tri), (n_tri, n)]
    pyramids = [_pyramid(lo_axes[:, b:e], hi_axes[:, b:e]) for b, e in kinds]

    node_start, node_end, children_of = [np.array([0])], [np.array([n])], []
    level = 0
    while True:
        starts, ends = node_start[level], node_end[level]
        count = ends - starts
        split_here = count > params.leaf_max
        if level == 0 and 0 < n_tri < n:
            split_here[:] = True
            pos = np.array([n_tri])
        else:
            s, e = starts[split_here], ends[split_here]
            pos = _group_median(s, e, params.group)
            if params.split == "sah" and level < params.sah_levels:
                splits = functools.partial(_sah_splits, params=params)
                for (base, _), pyramid in zip(kinds, pyramids, strict=True):
                    mine = s >= base if base else s < n_tri
                    if mine.any():
                        pos[mine] = base + _in_parallel(splits, pyramid, s[mine] - base,
                                                        e[mine] - base)
        k = int(split_here.sum())
        first_child = np.full(len(starts), -1)
        first_child[split_here] = 2 * np.arange(k)
        children_of.append(first_child)
        if k == 0:
            break
        s, e = starts[split_here], ends[split_here]
        node_start.append(np.stack([s, pos], axis=1).ravel())
        node_end.append(np.stack([pos, e], axis=1).ravel())
        level += 1

    offsets = np.cumsum([0] + [len(s) for s in node_start])
    total = int(offsets[-1])
    node_lo, node_hi = np.empty((total, 3), np.float32), np.empty((total, 3), np.float32)
    left = np.full(total, -1, np.int64)
    start = np.concatenate(node_start)
    count = np.concatenate(node_end) - start
    for lv in range(len(node_start) - 1, -1, -1):
        base = offsets[lv]
        starts, ends, first_child = node_start[lv], node_end[lv], children_of[lv]
        leaf = first_child < 0
        idx = base + np.arange(len(starts))
        if leaf.any():
            node_lo[idx[leaf]], node_hi[idx[leaf]] = _leaf_boxes(lo_axes, hi_axes,
                                                                 starts[leaf], ends[leaf])
        inner = ~leaf
        if inner.any():
            c = offsets[lv + 1] + first_child[inner]
            node_lo[idx[inner]] = np.minimum(node_lo[c], node_lo[c + 1])
            node_hi[idx[inner]] = np.maximum(node_hi[c], node_hi[c + 1])
            left[idx[inner]] = c
    return BinaryTree(node_lo, node_hi, left, start, count, order, len(node_start), offsets)


def _group_median(starts: np.ndarray, ends: np.ndarray, group: int) -> np.ndarray:
    """The middle of each range, rounded to whole groups from its start."""
    groups = -(-(ends - starts) // group)
    return np.minimum(starts + (groups + 1) // 2 * group, ends - 1)


def _collapse(tree: BinaryTree, codes: np.ndarray, params: BvhParams):
    """8-wide nodes from the binary tree: (pr_node8 array, depth, stack need).
    The SAH-optimal collapse, or where a ray could need more stack than the
    kernels have (deeply nested geometry), the greedy one with a budget."""
    levels = _optimal_children(tree, params)
    nodes, depth, need = _emit(tree, levels, codes)
    if need > BVH_STACK:
        nodes, depth, need = _emit(tree, _greedy_children(tree), codes)
    return nodes, depth, need


# The splits (k to the left, j - 1 - k to the right) of j = 1 .. WIDTH - 1, j by j.
_SPLIT_LEFT = np.array([k for j in range(1, WIDTH) for k in range(j)])
_SPLIT_RIGHT = np.array([j - 1 - k for j in range(1, WIDTH) for k in range(j)])


def _optimal_children(tree: BinaryTree, params: BvhParams = BvhParams()) -> list:
    """Per wide level, the (K, WIDTH) binary ids of each wide node's
    children (-1 empty), chosen to minimise the SAH cost of the wide tree
    (Ylitie, Karras, Laine, "Efficient incoherent ray traversal on GPUs
    through compressed wide BVHs", HPG 2017, here without leaf merging):
    bottom up, cost[n, j] is the least cost of n's subtree given to at most
    j + 1 slots of its wide parent; a node kept as one slot costs
    area * node_cost plus the best split of WIDTH slots between its
    children, a leaf area * primitives * leaf_cost (the same in every
    choice: the leaves are fixed, so the collapse minimises node areas)."""
    left, offsets = tree.left, tree.offsets
    area = _half_area(tree.lo, tree.hi)
    total = len(left)
    cost = np.empty((total, WIDTH))
    fewer = np.zeros((total, WIDTH), bool)       # cost[n, j] is cost[n, j - 1]'s choice
    split = np.zeros((total, WIDTH), np.int8)    # slots (minus one) given to the left child
    for lv in range(len(offsets) - 2, -1, -1):
        idx = np.arange(offsets[lv], offsets[lv + 1])
        leaf = left[idx] < 0
        cost[idx[leaf]] = (area[idx[leaf]] * tree.count[idx[leaf]] * params.leaf_cost)[:, None]
        n = idx[~leaf]
        if not len(n):
            continue
        # dist[:, j]: j + 1 slots split between the children, k + 1 to the
        # left (best[:, j] = k); every split of every j at once.
        every = cost[left[n]][:, _SPLIT_LEFT] + cost[left[n] + 1][:, _SPLIT_RIGHT]
        dist = np.full((len(n), WIDTH), np.inf)
        best = np.zeros((len(n), WIDTH), np.int8)
        rows = np.arange(len(n))
        for j in range(1, WIDTH):
            first = j * (j - 1) // 2
            k = np.argmin(every[:, first:first + j], axis=1)
            best[:, j] = k
            dist[:, j] = every[rows, first + k]
        single = area[n] * params.node_cost + dist[:, WIDTH - 1]
        node_cost = np.empty((len(n), WIDTH))
        node_cost[:, 0] = single
        node_fewer = np.zeros((len(n), WIDTH), bool)
        for j in range(1, WIDTH):
            use_fewer = node_cost[:, j - 1] <= dist[:, j]
            node_cost[:, j] = np.where(use_fewer, node_cost[:, j - 1], dist[:, j])
            node_fewer[:, j] = use_fewer
        cost[n], fewer[n], split[n] = node_cost, node_fewer, best
    # Top down: each wide node spreads WIDTH slots over its binary subtree.
    levels = []
    current = np.array([0]) if left[0] >= 0 else np.zeros(0, np.int64)
    if left[0] < 0:
        slots = np.full((1, WIDTH), -1)
        slots[0, 0] = 0
        levels.append(slots)
    while len(current):
        rows = len(current)
        owner = np.arange(rows)
        k = split[current, WIDTH - 1].astype(np.int64)
        task_row = np.concatenate([owner, owner])
        task_node = np.concatenate([left[current], left[current] + 1])
        task_j = np.concatenate([k, WIDTH - 2 - k])  # slots - 1
        done_row, done_node = [], []
        while len(task_node):
            j = task_j.copy()
            inner = left[task_node] >= 0
            for _ in range(WIDTH):  # drop to the fewest slots the choice needs
                step = inner & (j > 0) & fewer[task_node, np.maximum(j, 0)]
                if not step.any():
                    break
                j[step] -= 1
            slot = ~inner | (j == 0)
            done_row.append(task_row[slot])
            done_node.append(task_node[slot])
            r, n, jj = task_row[~slot], task_node[~slot], j[~slot]
            kk = split[n, jj].astype(np.int64)
            task_row = np.concatenate([r, r])
            task_node = np.concatenate([left[n], left[n] + 1])
            task_j = np.concatenate([kk, jj - 1 - kk])
        rows_all, nodes_all = np.concatenate(done_row), np.concatenate(done_node)
        order = np.argsort(rows_all, kind="stable")
        rows_all, nodes_all = rows_all[order], nodes_all[order]
        position = np.arange(len(rows_all)) - np.searchsorted(rows_all, rows_all)
        slots = np.full((rows, WIDTH), -1)
        slots[rows_all, position] = nodes_all
        levels.append(slots)
        is_inner = (slots >= 0) & (left[np.maximum(slots, 0)] >= 0)
        current = slots[is_inner]
    return levels


def _greedy_children(tree: BinaryTree) -> list:
    """Per wide level, the children of each wide node: its binary node's
    two, then repeatedly the child of largest area opened (as Embree's
    BVH8). The traversal stack a ray can need grows along a path by
    (children - 1) per node; past a budget, nodes keep two children, so the
    need grows by at most one per binary level from there: with the binary
    depth below MAX_BINARY_DEPTH, it always fits BVH_STACK."""
    left, lo, hi = tree.left, tree.lo, tree.hi
    area = _half_area(lo, hi)
    inner_bin = left >= 0
    levels = []
    if inner_bin[0]:
        current, need = np.array([0]), np.ones(1, np.int64)
    else:                 # a single leaf: a root with one child
        slots = np.full((1, WIDTH), -1)
        slots[0, 0] = 0
        levels.append(slots)
        current, need = np.zeros(0, np.int64), np.zeros(0, np.int64)
    while len(current):
        slots = np.full((len(current), WIDTH), -1)
        slots[:, 0], slots[:, 1] = left[current], left[current] + 1
        rows = np.arange(len(current))
        wide = need + WIDTH - 1 <= BVH_STACK - MAX_BINARY_DEPTH
        for k in range(2, WIDTH):
            used = slots[:, :k]
            openable = np.where(inner_bin[used], area[used], -1.0)
            pick = np.argmax(openable, axis=1)
            can = (openable[rows, pick] >= 0) & wide
            r, p = rows[can], pick[can]
            b = slots[r, p]
            slots[r, p], slots[r, k] = left[b], left[b] + 1
        levels.append(slots)
        after = need - 1 + (slots >= 0).sum(axis=1)
        is_inner = (slots >= 0) & inner_bin[np.maximum(slots, 0)]
        need = np.repeat(after, is_inner.sum(axis=1))
        current = slots[is_inner]  # row-major: the next level's order
    return levels


def _emit(tree: BinaryTree, levels: list, codes: np.ndarray):
    """The pr_node8 array of a wide tree given per level as binary ids;
    with its depth and the most stack entries a traversal can need
    (visiting a node pops it and pushes up to its child count)."""
    left, lo, hi = tree.left, tree.lo, tree.hi
    total = sum(len(s) for s in levels)
    nodes = np.zeros(total, struct_dtype("pr_node8", "fp32"))
    base, need, stack_need = 0, np.ones(len(levels[0]), np.int64), 1
    for slots in levels:
        k_count = len(slots)
        valid = slots >= 0
        safe = np.maximum(slots, 0)
        is_inner = valid & (left[safe] >= 0)
        # Inner children are the next level's nodes, in row-major order.
        code = np.zeros(slots.shape, np.int64)
        code[is_inner] = base + k_count + np.arange(int(is_inner.sum()))
        leaf = valid & ~is_inner
        code[leaf] = codes[slots[leaf]]
        rows = slice(base, base + k_count)
        with np.errstate(invalid="ignore"):
            for axis, name in enumerate("xyz"):
                nodes[f"lo_{name}"][rows] = np.where(valid, _round_down(lo[safe, axis]), 0)
                nodes[f"hi_{name}"][rows] = np.where(valid, _round_up(hi[safe, axis]), 0)
        nodes["child"][rows] = code
        after = need - 1 + valid.sum(axis=1)
        stack_need = max(stack_need, int(after.max()))
        need = np.repeat(after, is_inner.sum(axis=1))
        base += k_count
    return nodes, len(levels), stack_need


def _round_down(x: np.ndarray) -> np.ndarray:
    """x rounded to float32 toward -inf (float32 input is returned as is)."""
    if x.dtype == np.float32:
        return x
    f = x.astype(np.float32)
    return np.where(f > x, np.nextafter(f, np.float32(-np.inf)), f)


def _round_up(x: np.ndarray) -> np.ndarray:
    """x rounded to float32 toward +inf (float32 input is returned as is)."""
    if x.dtype == np.float32:
        return x
    f = x.astype(np.float32)
    return np.where(f < x, np.nextafter(f, np.float32(np.inf)), f)


def _leaf_boxes(lo_axes, hi_axes, starts, ends):
    """Boxes (k, 3) of short ranges [starts, ends) of the per-axis rows:
    element by element (at most leaf_max gathers), the last one repeated
    where a range is shorter."""
    last = ends - 1
    lo, hi = lo_axes[:, starts], hi_axes[:, starts]
    for j in range(1, int((ends - starts).max())):
        at = np.minimum(starts + j, last)
        lo = np.minimum(lo, lo_axes[:, at])
        hi = np.maximum(hi, hi_axes[:, at])
    return lo.T, hi.T


_pool_lock = threading.Lock()
_pools: list[concurrent.futures.ThreadPoolExecutor] = []


def _pool() -> concurrent.futures.ThreadPoolExecutor:
    """The build's two threads, started at the first big build and shared by
    every build (also by builds in several threads at once)."""
    with _pool_lock:
        if not _pools:
            _pools.append(concurrent.futures.ThreadPoolExecutor(
                2, thread_name_prefix="pycl-render-bvh"))
        return _pools[0]


def _in_parallel(function, shared, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """function(shared, starts, ends) over halves of the nodes in two threads
    (NumPy releases the GIL inside its loops: measured faster on two cores,
    docs/performance.md, "Constants and their figures")."""
    if len(starts) < PARALLEL_MIN or (os.cpu_count() or 1) < 2:
        return function(shared, starts, ends)
    half = len(starts) // 2
    parts = [_pool().submit(function, shared, starts[a:b], ends[a:b])
             for a, b in ((0, half), (half, None))]
    return np.concatenate([p.result() for p in parts])


def _pyramid(lo_rows: np.ndarray, hi_rows: np.ndarray) -> list:
    """[(lo, hi)]: level k the (3, ceil(N / 2^k)) boxes of cells of 2^k
    consecutive primitives (the last cell may be short)."""
    levels = [(lo_rows, hi_rows)]
    while levels[-1][0].shape[1] > 1:
        lo_k, hi_k = levels[-1]
        if lo_k.shape[1] % 2:  # an odd tail: its own cell
            lo_k = np.concatenate([lo_k, lo_k[:, -1:]], axis=1)
            hi_k = np.concatenate([hi_k, hi_k[:, -1:]], axis=1)
        levels.append((np.minimum(lo_k[:, 0::2], lo_k[:, 1::2]),
                       np.maximum(hi_k[:, 0::2], hi_k[:, 1::2])))
    return levels


def _cell_level(count: np.ndarray, params: BvhParams) -> np.ndarray:
    """log2 of a node's cell size: the smallest power of two that cuts it
    into at most mid_candidates cells, or above mid_candidates * 64
    primitives into at most `candidates` (with the defaults the two rules
    meet there, so the size only shrinks from parent to child: splits fall
    on multiples of a node's cell size, so every node starts on a multiple
    of its own)."""
    mid, big = params.mid_candidates, params.candidates
    per_cell = np.where(count > mid * 64, -(-count // big), -(-count // mid))
    level = np.zeros(len(count), np.int64)
    while True:
        grow = (1 << level) < per_cell
        if not grow.any():
            return level
        level += grow


def _sah_splits(pyramid: list, starts: np.ndarray, ends: np.ndarray,
                params: BvhParams) -> np.ndarray:
    """For each range, the SAH-best split position among the boundaries of
    its cells (see _cell_level): up to `candidates` positions evenly spaced
    along the Morton order in big nodes, up to `mid_candidates` in smaller
    ones (so every position in nodes of up to mid_candidates primitives);
    nodes of up to sah_min primitives count their leaf cost in whole groups
    of `group`, as their leaves will hold them."""
    levels = _cell_level(ends - starts, params)
    out = np.empty(len(starts), np.int64)
    for level in np.unique(levels):
        sel = levels == level
        out[sel] = _sah_cells(*pyramid[int(level)], 1 << int(level), starts[sel], ends[sel], params)
    return out


def _sah_cells(lo_rows, hi_rows, cell: int, starts, ends, params: BvhParams):
    """_sah_splits for nodes sharing a cell size; the rows hold cell boxes."""
    c_start, c_end = starts // cell, -(-ends // cell)
    width = int((c_end - c_start).max())
    j = np.arange(width)
    index = c_start[:, None] + j[None, :]
    valid = index < c_end[:, None]
    index = np.where(valid, index, c_start[:, None])
    box_lo = np.where(valid[..., None], lo_rows[:, index].transpose(1, 2, 0), np.float32(np.inf))
    box_hi = np.where(valid[..., None], hi_rows[:, index].transpose(1, 2, 0), np.float32(-np.inf))
    count = ends - starts
    sizes = np.where(valid, np.minimum((index + 1) * cell, ends[:, None]) -
                     np.maximum(index * cell, starts[:, None]), 0)
    # Prefix (left) and suffix (right) boxes and counts over the cells.
    left_lo = np.minimum.accumulate(box_lo, axis=1)
    left_hi = np.maximum.accumulate(box_hi, axis=1)
    right_lo = np.minimum.accumulate(box_lo[:, ::-1], axis=1)[:, ::-1]
    right_hi = np.maximum.accumulate(box_hi[:, ::-1], axis=1)[:, ::-1]
    left_n = np.cumsum(sizes, axis=1)
    right_n = count[:, None] - left_n
    small = (count <= params.sah_min)[:, None]
    group = params.group
    left_cost = np.where(small, -(-left_n // group), left_n)
    right_cost = np.where(small, -(-right_n // group), right_n)
    with np.errstate(invalid="ignore"):
        cost = (_half_area(left_lo[:, :-1], left_hi[:, :-1]) * left_cost[:, :-1] +
                _half_area(right_lo[:, 1:], right_hi[:, 1:]) * right_cost[:, :-1])
    cost = np.where(valid[:, 1:] & (right_n[:, :-1] > 0), cost, np.inf)
    best = np.argmin(cost, axis=1)
    return starts + left_n[np.arange(len(starts)), best]


def wide_sah_cost(tree: BinaryTree, levels: list, params: BvhParams = BvhParams()) -> float:
    """SAH cost of a wide tree given as `levels` (see _optimal_children),
    relative to the root's area: the areas of its nodes (node_cost each)
    plus its leaves' (leaf_cost per primitive)."""
    area = _half_area(tree.lo, tree.hi)
    left = tree.left
    inner = [0] if left[0] >= 0 else []
    leaf_cost = 0.0
    for slots in levels:
        filled = slots[slots >= 0]
        inner.extend(filled[left[filled] >= 0].tolist())
        leaves = filled[left[filled] < 0]
        leaf_cost += float((area[leaves] * tree.count[leaves]).sum())
    if not area[0] > 0:  # geometry too small for its area to be a number: no cost to tell
        return 0.0
    return float(area[inner].sum() * params.node_cost
                 + leaf_cost * params.leaf_cost) / float(area[0])


def binary_sah_cost(tree: BinaryTree) -> float:
    """SAH cost of the binary tree relative to its root's area: the sum over
    inner nodes of area * traversal cost, plus over leaves of area * their
    primitives."""
    area = _half_area(tree.lo, tree.hi)
    if not area[0] > 0:  # as in wide_sah_cost
        return 0.0
    leaf = tree.left < 0
    return float((area[~leaf].sum() * TRAVERSAL_COST
                  + (area[leaf] * tree.count[leaf]).sum()) / area[0])
