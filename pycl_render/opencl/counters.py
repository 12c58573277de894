"""Traversal counters, like pbrt's statistics: what each ray cost.

A counting build (Features(counters=True), the kernels' PR_COUNTERS) has
every kernel write four counts per ray: BVH nodes fetched for it, child
boxes tested, triangles and spheres tested (kernels/common.h defines them
for packets). A render with it returns them per ray kind, and `summary`
gives each count's mean, 99th percentile and maximum per ray: a bad tree
shows as many nodes, a huge triangle as many triangles per ray.
"""

from __future__ import annotations

import numpy as np
import pyopencl as cl

from ..kernel.tiles import Tiles
from .timeline import Recorder

FIELDS = ("nodes", "boxes", "triangles", "spheres")  # the kernels' order
KINDS = ("primary", "shadow")


COUNTER_BAND_BYTES = 64 << 20  # device memory for one band's counts, at most


def counters_band(band: int, row: int, samples: int, lights: int) -> int:
    """Pixels per band of a counting render: `band` or fewer, whole rows of
    tiles (`row` pixels), so that a band's counts fit COUNTER_BAND_BYTES."""
    per_pixel = samples * (1 + max(1, lights)) * 4 * 4
    return max(row, min(band, COUNTER_BAND_BYTES // per_pixel) // row * row)


class CounterBuffers:
    """The device buffers of a counting render's bands, and the counts read
    back so far. Layout (render.cl): primary rays [sample][pixel][4], shadow
    rays [sample][pixel][light][4], pixels in the band's tile order; a
    shadow ray not traced keeps -1."""

    def __init__(self, context: cl.Context, band: int, samples: int, lights: int):
        self.samples, self.lights = samples, lights
        mf = cl.mem_flags
        self.primary = cl.Buffer(context, mf.READ_WRITE, band * samples * 4 * 4)
        self.shadow = cl.Buffer(context, mf.READ_WRITE, max(1, band * samples * lights) * 4 * 4)
        self._unset = np.full(band * samples * lights * 4, -1, np.int32)
        self._counts: dict[str, list[np.ndarray]] = {kind: [] for kind in KINDS}

    def clear(self, recorder: Recorder) -> None:
        """Before a band: every shadow ray untraced."""
        if self.lights:  # no lights or no shadows: no shadow rays, nothing to clear
            recorder.write("shadow-ray traversal counts", self.shadow, self._unset, "counters")

    def read(self, recorder: Recorder, tiles: Tiles, tile_row: int, count: int) -> None:
        """After a band of `count` pixels from tile row `tile_row`: its counts,
        padding pixels cropped."""
        primary = np.empty((self.samples, count, 4), np.int32)
        recorder.read("primary-ray traversal counts", primary, self.primary, "counters")
        self._counts["primary"] += [tiles.to_rows(p, tile_row).reshape(-1, 4) for p in primary]
        if self.lights:
            shadow = np.empty((self.samples, count, self.lights * 4), np.int32)
            recorder.read("shadow-ray traversal counts", shadow, self.shadow, "counters")
            for per_sample in shadow:
                rays = tiles.to_rows(per_sample, tile_row).reshape(-1, 4)
                self._counts["shadow"].append(rays[rays[:, 0] >= 0])

    def counts(self) -> dict[str, np.ndarray]:
        """(rays, 4) int32 counts per ray kind, columns as FIELDS."""
        return {kind: np.concatenate(parts) if parts else np.zeros((0, 4), np.int32)
                for kind, parts in self._counts.items()}


def summary(counts: dict[str, np.ndarray]) -> dict[str, dict]:
    """Per ray kind: the number of rays and, per count, its mean, 99th
    percentile (the nearest rank: a count some ray really had) and maximum."""
    out = {}
    for kind, rays in counts.items():
        entry: dict = {"rays": len(rays)}
        for column, name in enumerate(FIELDS):
            values = rays[:, column]
            if len(values) == 0:
                entry[name] = {"mean": 0.0, "p99": 0, "max": 0}
                continue
            rank = int(np.ceil(0.99 * len(values))) - 1
            entry[name] = {"mean": float(values.mean(dtype=np.float64)),
                           "p99": int(np.partition(values, rank)[rank]), "max": int(values.max())}
        out[kind] = entry
    return out
