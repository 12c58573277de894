"""One frame on the device: the buffers of a band of pixels, and the band
loop that launches every sample pass of a band, reads it back and hands
its rows on (into the whole image, or to a `rows` callback as they come).
Bands are whole rows of tiles, sized by the time the band before took
(kernel/bands.py)."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
import pyopencl as cl

from ..kernel import bands
from ..kernel.bands import global_size, next_band
from ..kernel.features import Features
from ..kernel.layout import real_dtype, struct_dtype
from ..kernel.packing import PackedScene
from ..kernel.tiles import Tiles
from ..operations import HostClock
from ..scene import passes
from ..scene.model import Scene
from .counters import CounterBuffers, counters_band
from .timeline import Recorder

Rows = Callable[[np.ndarray, dict[str, np.ndarray]], None]


class PassBuffers:
    """The device buffers of a render's passes (kernels/passes.cl), one band
    of pixels: the float passes' per-pixel sums and the centre sample's ids
    (primitive, material), only those the passes need, in image row order
    (kernels/passes.cl); read back per band."""

    def __init__(self, context: cl.Context, names: tuple[str, ...], band: int, real: np.dtype):
        self.names, self.real = names, real
        _, at_count = passes.sum_layout(names)
        self.planes = at_count + 1
        self.sums = np.empty(band * self.planes, real) if passes.has_sums(names) else None
        self.ids = np.empty(band * 2, np.int32) if passes.has_ids(names) else None
        self.buffers = [cl.Buffer(context, cl.mem_flags.READ_WRITE, host.nbytes)
                        for host in (self.sums, self.ids) if host is not None]

    def read(self, recorder: Recorder, count: int) -> None:
        hosts = [(name, host, planes) for name, host, planes in (
            ("pass sums", self.sums, self.planes), ("pass ids", self.ids, 2)) if host is not None]
        for (name, host, planes), buffer in zip(hosts, self.buffers, strict=True):
            recorder.read(name, host[:planes * count], buffer, "readback")

    def band(self, tiles: Tiles, tile_row: int, count: int, scene: Scene,
             packed: PackedScene) -> dict[str, np.ndarray]:
        """The passes of the band just read, as image rows {name: (n, W[, C])}
        (the kernels wrote them in row order: nothing to reorder)."""
        rows = min(count // tiles.row_pixels * tiles.shape[1],
                   tiles.height - tile_row * tiles.shape[1])
        out: dict[str, np.ndarray] = {}
        if self.sums is not None:
            out.update(passes.mean_passes(self.names, self.sums, count, rows, tiles.width,
                                          self.real))
        if self.ids is not None:
            objects = packed.object_ids(scene) if "object" in self.names else None
            out.update(passes.id_passes(self.names, self.ids, count, rows, tiles.width, objects))
        return {name: out[name] for name in self.names}


class Frame:
    """The render of one static scene with a built program and uploaded
    buffers, band by band; `run` fills `image` and `passes` (None and {}
    when the rows go to `rows`), `shadow_rays` and `output_s` (the seconds
    `rows` took, not the renderer's)."""

    def __init__(self, session, scene: Scene, features: Features, program: cl.Program,
                 packed: PackedScene, scene_buffers: list[cl.Buffer], recorder: Recorder,
                 rows: Rows | None):
        self.session, self.scene, self.features = session, scene, features
        self.packed, self.scene_buffers, self.recorder, self.rows = \
            packed, scene_buffers, recorder, rows
        context = session.context
        width, height, samples = scene.render.width, scene.render.height, scene.render.samples
        self.tiles, band = session.tiles_and_band(scene, features)
        if features.counters:  # a band's counts stay within COUNTER_BAND_BYTES
            band = counters_band(band, self.tiles.row_pixels, samples, len(scene.lights))
        self.band = band
        self.real = real = real_dtype(features.precision)
        mf = cl.mem_flags
        self.hits = cl.Buffer(context, mf.READ_WRITE,
                              band * struct_dtype("pr_hit", features.precision).itemsize)
        self.accum = cl.Buffer(context, mf.READ_WRITE, band * 4 * real.itemsize)
        self.counts = np.zeros(samples, np.int32)  # shadow rays of one band, per sample pass
        self.counter = cl.Buffer(context, mf.READ_WRITE, self.counts.nbytes)
        self.tally = (CounterBuffers(context, band, samples,
                                     len(scene.lights) if features.shadows else 0)
                      if features.counters else None)
        self.pass_out = PassBuffers(context, features.passes, band, real)
        self.trace = cl.Kernel(program, "pr_trace_primary")
        self.shade = cl.Kernel(program, "pr_shade")
        self.readback = np.empty((band, 4), real)
        self.image = None if rows is not None else np.empty((height, width, 3), real)
        self.passes = ({} if rows is not None else
                       {name: np.empty(passes.pass_shape(name, height, width),
                                       passes.pass_dtype(name, real))
                        for name in features.passes})
        self.shadow_rays = 0
        self.output_s = 0.0

    def run(self, measured: dict[tuple, int], clock: HostClock) -> None:
        """Every band, the first sized by `measured` (the renderer's band
        sizes of scenes it has rendered), which learns this one's; the host's
        steps noted on `clock`."""
        tiles, row = self.tiles, self.tiles.row_pixels
        pixels = tiles.padded_pixels  # whole tiles; the padding is cropped
        key = (self.features, self.scene.geometry_fingerprint, self.scene.render.samples)
        next_count = measured.get(key, bands.FIRST_BAND_PIXELS)
        first, next_count = 0, min(self.band, max(1, next_count // row) * row)
        while first < pixels:
            count = min(next_count, pixels - first)
            with clock.step("launches"):
                launched = self._launch(first, count)
            # The kernels' end, apart from the copies after them: the read's
            # own wait would hide which of the two the host waited for.
            with clock.step("waiting for kernels"):
                cl.wait_for_events(launched)
            with clock.step("read-back"):
                self.recorder.read("image", self.readback[:count], self.accum, "readback")
                self.pass_out.read(self.recorder, count)
                self.recorder.read("shadow-ray counts", self.counts, self.counter, "readback")
            with clock.step("post-processing"):
                seconds = sum(e.profile.end - e.profile.start for e in launched) * 1e-9
                next_count = next_band(seconds, count, self.band, row)
                if len(measured) > 256:  # a long batch of distinct scenes
                    measured.clear()
                measured[key] = next_count
                self.shadow_rays += int(self.counts.astype(np.int64).sum())
                self._deliver(first // row, count)
            first += count

    def _launch(self, first: int, count: int) -> list[cl.Event]:
        """Every sample pass of the band of `count` pixels from `first`:
        primary rays, then shading; their events."""
        recorder, tally = self.recorder, self.tally
        recorder.write("shadow-ray counters", self.counter, np.zeros_like(self.counts), "shade")
        if tally is not None:
            tally.clear(recorder)
        local_size = self.session.local_size
        size = global_size(count, self.features.lanes, local_size)
        trace_size = global_size(count, self.features.primary_rays, local_size)
        local = (local_size,) if local_size else None
        launched = []
        for sample in range(self.scene.render.samples):
            tail = (np.int32(first), np.int32(count), np.int32(sample))
            self.trace.set_args(*self.scene_buffers, *tail, self.hits,
                                *([tally.primary] if tally else []))
            launched.append(recorder.launch(self.trace, trace_size, local, "primary"))
            self.shade.set_args(*self.scene_buffers, *tail, self.hits, self.accum, self.counter,
                                *self.pass_out.buffers, *([tally.shadow] if tally else []))
            launched.append(recorder.launch(self.shade, size, local, "shade"))
        return launched

    def _deliver(self, tile_row: int, count: int) -> None:
        """The band just read, as image rows: into the frame, or to `rows`."""
        tiles = self.tiles
        if self.tally is not None:
            self.tally.read(self.recorder, tiles, tile_row, count)
        band_rows = tiles.to_rows(self.readback[:count, :3], tile_row) / \
            self.real.type(self.scene.render.samples)
        passes_band = self.pass_out.band(tiles, tile_row, count, self.scene, self.packed)
        y = tile_row * tiles.shape[1]
        if self.image is not None:
            self.image[y:y + len(band_rows)] = band_rows
            for name, values in passes_band.items():
                self.passes[name][y:y + len(band_rows)] = values
        else:
            handed = time.perf_counter()
            self.rows(band_rows, passes_band)
            self.output_s += time.perf_counter() - handed
