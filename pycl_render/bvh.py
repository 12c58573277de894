"""Bounding volume hierarchy over spheres and triangles, built in NumPy.

Method: primitives are sorted by the 63-bit Morton code of their box
centre; then the tree is split top-down, one level of nodes at a time
(vectorised over every node of the level), each node's split chosen by the
surface area heuristic (SAH) among 16 candidate positions along the Morton
order. The candidates' boxes come from `reduceat` over chunks, so a level
costs a few passes over the primitives. Node boxes are then computed
exactly, bottom up, and rounded outward to float32.

Layout (mirrored by kernels/bvh.cl): node i is two float4,
    lo = (min x, min y, min z, as_float(child or first item))
    hi = (max x, max y, max z, as_float(count, or -1 - split axis))
A leaf (count > 0) covers items[first : first + count], each a primitive id
as the kernels number them (spheres, then planes, then triangles); an inner
node's children are nodes child and child + 1.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

LEAF_MAX = 16         # primitives per leaf at most
CANDIDATES = 16      # split positions tried per node (SAH along the Morton order)
SAH_MIN = 16         # smaller nodes split at their Morton median: SAH gains little there
SAH_LEVELS = 40      # deeper levels split at the median, which halves: depth <= 40 + log2(n)
MAX_DEPTH = 64       # the traversal stack of kernels/bvh.cl
TRAVERSAL_COST = 1.0  # SAH: cost of a node visit relative to one primitive test


@dataclass
class BVH:
    nodes: np.ndarray   # (M, 8) float32: lo.xyzw, hi.xyzw (w: int bits)
    items: np.ndarray   # (N,) int32 primitive ids in leaf order
    build_s: float
    depth: int
    reused: bool = False  # served from layout's cache: built earlier, build_s ago

    @property
    def node_count(self) -> int:
        return len(self.nodes)

    def nbytes(self) -> int:
        return self.nodes.nbytes + self.items.nbytes

    def sah_cost(self) -> float:
        return sah_cost(self.nodes)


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
    d = np.maximum(hi - lo, 0.0)
    return d[..., 0] * d[..., 1] + d[..., 1] * d[..., 2] + d[..., 2] * d[..., 0]


def build(lo: np.ndarray, hi: np.ndarray, ids: np.ndarray, split: str = "sah") -> BVH:
    """BVH over primitives with boxes lo/hi (N, 3) and kernel ids `ids`.

    split="median" splits every node in the middle of its Morton range (an
    LBVH-like object median), for comparison of SAH cost.
    """
    start_time = time.perf_counter()
    n = len(lo)
    order = np.argsort(morton_codes((lo + hi) * 0.5), kind="stable")
    # Per-axis rows (3, N) in Morton order: reduceat runs on contiguous memory.
    lo_axes = np.ascontiguousarray(lo[order].T)
    hi_axes = np.ascontiguousarray(hi[order].T)

    # Level by level: the active segments [start, end) of the sorted order.
    node_start = [np.array([0])]
    node_end = [np.array([n])]
    children_of = []          # per level: index of first child in the next level, -1 for leaves
    level = 0
    while True:
        starts, ends = node_start[level], node_end[level]
        count = ends - starts
        split_here = count > LEAF_MAX
        pos = (starts[split_here] + ends[split_here]) // 2
        if split == "sah" and level < SAH_LEVELS:
            big = (count[split_here] > SAH_MIN)
            if big.any():
                pos[big] = _sah_splits(lo_axes, hi_axes, starts[split_here][big], ends[split_here][big])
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

    # Number the nodes breadth first; children of a node are consecutive.
    # Node 1 is padding, so each child pair (2 x 32 bytes) fills one 64-byte
    # cache line instead of straddling two.
    offsets = np.cumsum([0, 2] + [len(s) for s in node_start[1:]])
    total = int(offsets[-1])
    node_lo = np.empty((total, 3))
    node_hi = np.empty((total, 3))
    child = np.zeros(total, np.int64)
    cnt = np.zeros(total, np.int64)
    for lv in range(len(node_start) - 1, -1, -1):
        base = offsets[lv]
        starts, ends, first_child = node_start[lv], node_end[lv], children_of[lv]
        leaf = first_child < 0
        idx = base + np.arange(len(starts))
        if leaf.any():
            node_lo[idx[leaf]] = _range_reduce(np.minimum, lo_axes, starts[leaf], ends[leaf])
            node_hi[idx[leaf]] = _range_reduce(np.maximum, hi_axes, starts[leaf], ends[leaf])
            child[idx[leaf]] = starts[leaf]
            cnt[idx[leaf]] = ends[leaf] - starts[leaf]
        inner = ~leaf
        if inner.any():
            c = offsets[lv + 1] + first_child[inner]
            node_lo[idx[inner]] = np.minimum(node_lo[c], node_lo[c + 1])
            node_hi[idx[inner]] = np.maximum(node_hi[c], node_hi[c + 1])
            child[idx[inner]] = c
            extent = node_hi[idx[inner]] - node_lo[idx[inner]]
            cnt[idx[inner]] = -1 - np.argmax(extent, axis=1)

    node_lo[1], node_hi[1] = np.inf, -np.inf  # the padding node: an empty box, never visited
    nodes = np.empty((total, 8), np.float32)
    # Outward rounding: a float32 box always contains its float64 contents.
    with np.errstate(invalid="ignore"):
        nodes[:, :3] = _round_down(node_lo)
        nodes[:, 4:7] = _round_up(node_hi)
    nodes[:, 3] = child.astype(np.int32).view(np.float32)
    nodes[:, 7] = cnt.astype(np.int32).view(np.float32)
    items = ids[order].astype(np.int32)
    if len(node_start) > MAX_DEPTH:  # cannot happen below 2^24 primitives; the kernels rely on it
        raise RuntimeError(f"BVH depth {len(node_start)} exceeds {MAX_DEPTH}")
    return BVH(nodes, items, time.perf_counter() - start_time, len(node_start))


def _range_reduce(ufunc, rows: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """(k, 3): ufunc.reduce of the per-axis rows (3, N) over [starts[i], ends[i])
    for non-empty, sorted, disjoint ranges."""
    bounds = np.stack([starts, ends], axis=1).ravel()
    if bounds[-1] == rows.shape[1]:
        bounds = bounds[:-1]
    return ufunc.reduceat(rows, bounds, axis=1)[:, ::2].T


def _round_down(x: np.ndarray) -> np.ndarray:
    f = x.astype(np.float32)
    return np.where(f > x, np.nextafter(f, np.float32(-np.inf)), f)


def _round_up(x: np.ndarray) -> np.ndarray:
    f = x.astype(np.float32)
    return np.where(f < x, np.nextafter(f, np.float32(np.inf)), f)


def _sah_splits(lo_axes, hi_axes, starts, ends):
    """For each segment, the SAH-best split position among CANDIDATES
    positions along the Morton order (nodes split down to LEAF_MAX)."""
    count = ends - starts
    chunks = np.minimum(CANDIDATES, count)
    j = np.arange(CANDIDATES)
    # Chunk boundaries: start + floor(j * n / chunks), padded past `chunks`.
    cut = starts[:, None] + (j[None, :] * count[:, None]) // chunks[:, None]
    valid = j[None, :] < chunks[:, None]
    cut_end = np.where(j[None, :] + 1 < chunks[:, None],
                       starts[:, None] + ((j[None, :] + 1) * count[:, None]) // chunks[:, None],
                       ends[:, None])
    flat_start = cut[valid]
    flat_end = cut_end[valid]
    box_lo = np.full((len(starts), CANDIDATES, 3), np.inf)
    box_hi = np.full((len(starts), CANDIDATES, 3), -np.inf)
    box_lo[valid] = _range_reduce(np.minimum, lo_axes, flat_start, flat_end)
    box_hi[valid] = _range_reduce(np.maximum, hi_axes, flat_start, flat_end)
    sizes = np.where(valid, cut_end - cut, 0)
    # Prefix (left) and suffix (right) boxes and counts over the chunks.
    left_lo = np.minimum.accumulate(box_lo, axis=1)
    left_hi = np.maximum.accumulate(box_hi, axis=1)
    right_lo = np.minimum.accumulate(box_lo[:, ::-1], axis=1)[:, ::-1]
    right_hi = np.maximum.accumulate(box_hi[:, ::-1], axis=1)[:, ::-1]
    left_n = np.cumsum(sizes, axis=1)
    right_n = count[:, None] - left_n
    with np.errstate(invalid="ignore"):
        cost = (_half_area(left_lo[:, :-1], left_hi[:, :-1]) * left_n[:, :-1] +
                _half_area(right_lo[:, 1:], right_hi[:, 1:]) * right_n[:, :-1])
    cost = np.where((j[None, :-1] + 1 < chunks[:, None]) & (right_n[:, :-1] > 0), cost, np.inf)
    best = np.argmin(cost, axis=1)
    return starts + left_n[np.arange(len(starts)), best]


def sah_cost(nodes: np.ndarray) -> float:
    """SAH cost of a tree, relative to its root's area: sum over inner nodes
    of area * traversal cost plus over leaves of area * primitive count."""
    lo = nodes[:, :3].astype(np.float64)
    hi = nodes[:, 4:7].astype(np.float64)
    area = _half_area(lo, hi)
    count = nodes[:, 7].view(np.int32)
    leaf = count > 0
    return float((area[~leaf].sum() * TRAVERSAL_COST + (area[leaf] * count[leaf]).sum()) / area[0])
