"""A uniform grid over the reference's triangles, so that it can check
meshes of real size: its own acceleration structure, sharing no code with
the kernels' BVH (kernel/bvh.py, kernels/bvh.cl), so that it still checks
them.

Method (Amanatides and Woo, "A Fast Voxel Traversal Algorithm for Ray
Tracing", Eurographics 1987), vectorised over rays: every ray walks the
cells it crosses, front to back, all rays one step at a time; in each cell
it tests the triangles listed there with the reference's own float64
triangle test. A triangle is listed in every cell its bounding box (grown
by a millionth of a cell) overlaps, so a ray meets each triangle it hits in
some cell it visits. A ray stops once its nearest hit lies before the cell
it is in ends, or at its first blocker for shadow rays.

The result is exactly the brute force's: the same arithmetic per ray and
triangle, and ties between triangles at the same t go to the lower index,
as the brute force's first-found rule does.
"""

from __future__ import annotations

import numpy as np

TRIANGLES_PER_CELL = 2.0   # the grid's resolution: about this many cells per triangle, / 2
MAX_CELLS_PER_AXIS = 256
MAX_ENTRIES = 1 << 25      # triangle-in-cell entries at most (a coarser grid past it)
GROW = 1e-6                # of a cell: how far a triangle's box is grown when listed


class TriangleGrid:
    """Cells over the triangles' bounds and the triangles listed in each
    (`cell_start`, `cell_triangles`: a compressed list, triangles ascending)."""

    def __init__(self, corners: np.ndarray):
        lo, hi = corners.min(axis=(0, 1)), corners.max(axis=(0, 1))
        extent = hi - lo
        pad = np.maximum(extent, extent.max()) * 1e-9 + 1e-300
        self.lo, self.hi = lo - pad, hi + pad
        extent = self.hi - self.lo
        wanted = max(len(corners) / TRIANGLES_PER_CELL, 1.0)
        # Cells close to cubes, about `wanted` of them; an axis thinner than
        # a cell (a flat mesh) gets one, and the others share the count.
        wide = np.ones(3, bool)
        for _ in range(3):
            side = (np.prod(extent[wide]) / wanted) ** (1 / wide.sum())
            wide = extent >= side
            if wide.all() or not wide.any():
                break
        self.shape = np.clip(np.ceil(extent / side), 1, MAX_CELLS_PER_AXIS).astype(np.int64)
        while True:
            self.cell = extent / self.shape
            entries = self._list(corners)
            if entries is not None:
                break
            self.shape = np.maximum(self.shape // 2, 1)

    def _cells_of(self, points: np.ndarray) -> np.ndarray:
        """Integer cell coordinates of points (clamped into the grid)."""
        return np.clip(np.floor((points - self.lo) / self.cell), 0, self.shape - 1).astype(
            np.int64)

    def _list(self, corners: np.ndarray) -> bool | None:
        grow = self.cell * GROW
        first = self._cells_of(corners.min(axis=1) - grow)
        last = self._cells_of(corners.max(axis=1) + grow)
        span = last - first + 1
        counts = np.prod(span, axis=1)
        total = int(counts.sum())
        if total > MAX_ENTRIES and self.shape.max() > 1:
            return None
        tri = np.repeat(np.arange(len(corners)), counts)
        k = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
        sx, sy = np.repeat(span[:, 0], counts), np.repeat(span[:, 1], counts)
        x = np.repeat(first[:, 0], counts) + k % sx
        y = np.repeat(first[:, 1], counts) + (k // sx) % sy
        z = np.repeat(first[:, 2], counts) + k // (sx * sy)
        cell = self._flat(np.stack([x, y, z], axis=1))
        order = np.lexsort((tri, cell))
        self.cell_triangles = tri[order]
        self.cell_start = np.searchsorted(cell[order], np.arange(int(np.prod(self.shape)) + 1))
        return True

    def _flat(self, xyz: np.ndarray) -> np.ndarray:
        return (xyz[:, 2] * self.shape[1] + xyz[:, 1]) * self.shape[0] + xyz[:, 0]

    def walk(self, o: np.ndarray, d: np.ndarray, t_stop: np.ndarray, visit) -> None:
        """Walk every ray through the cells it crosses up to t_stop (per ray,
        which `visit` may lower): visit(rays, triangles, cell_exit) gets
        (ray, triangle) pairs of one step, and returns the rays that are done."""
        n = len(o)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / d
            t0 = (self.lo - o) * inv
            t1 = (self.hi - o) * inv
        # A direction component of 0: the whole line inside that slab, or nothing.
        inside = (o >= self.lo) & (o <= self.hi)
        near = np.where(d == 0, np.where(inside, -np.inf, np.inf), np.minimum(t0, t1))
        far = np.where(d == 0, np.where(inside, np.inf, -np.inf), np.maximum(t0, t1))
        t_enter = np.maximum(near.max(axis=1), 0.0)
        t_leave = far.min(axis=1)
        active = np.flatnonzero((t_enter <= t_leave) & (t_enter < t_stop))
        if not len(active):
            return
        start = o[active] + t_enter[active, None] * d[active]
        cell = self._cells_of(start)
        step = np.where(d[active] > 0, 1, -1)
        with np.errstate(divide="ignore", invalid="ignore"):
            delta = np.where(d[active] != 0, self.cell / np.abs(d[active]), np.inf)
            boundary = self.lo + (cell + (step > 0)) * self.cell
            t_next = np.where(d[active] != 0, (boundary - o[active]) * inv[active], np.inf)
        done = np.zeros(n, bool)
        while len(active):
            cell_exit = t_next.min(axis=1)
            flat = self._flat(cell)
            begin, end = self.cell_start[flat], self.cell_start[flat + 1]
            count = end - begin
            if count.any():
                rays = np.repeat(active, count)
                offsets = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count)
                triangles = self.cell_triangles[np.repeat(begin, count) + offsets]
                finished = visit(rays, triangles, np.repeat(cell_exit, count))
                done[finished] = True
            # Step across the nearest boundary; leave the grid, or stop.
            axis = np.argmin(t_next, axis=1)
            rows = np.arange(len(active))
            cell[rows, axis] += step[rows, axis]
            t_next[rows, axis] += delta[rows, axis]
            inside = ((cell >= 0) & (cell < self.shape)).all(axis=1)
            keep = inside & ~done[active] & (cell_exit < t_stop[active])
            active, cell, step, delta, t_next = (a[keep] for a in (active, cell, step, delta,
                                                                   t_next))
