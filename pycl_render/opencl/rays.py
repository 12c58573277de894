"""Ray queries on a device: nearest hits, occlusion and traversal counts
of rays the caller gives (bench's throughput, peers' comparisons, the
tests), through the same scene buffers and programs as frames."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
import pyopencl as cl

from ..kernel.bands import global_size
from ..kernel.features import Features, features_for
from ..kernel.layout import real_dtype, struct_dtype
from ..operations import stage_seconds
from ..scene.model import Scene
from .session import DeviceSession
from .timeline import Recorder


class RayQueries(DeviceSession):
    """The ray queries of a DeviceSession (Renderer has them)."""

    def _ray_buffers(self, recorder: Recorder, real: np.dtype,
                     **arrays: np.ndarray) -> list[cl.Buffer]:
        buffers = []
        for name, array in arrays.items():
            padded = np.zeros((len(array), 4), real)
            padded[:, :3] = array
            buffers.append(recorder.upload(name, padded, "rays"))
        return buffers

    def _ray_kernel(self, scene: Scene, features: Features | None, entry: str,
                    origins: np.ndarray, directions: np.ndarray, extra: dict[str, np.ndarray],
                    result: Callable[[Features], np.ndarray]):
        """Run kernel `entry` over rays (origins, directions, then the `extra`
        per-ray reals) into the array `result(features)` makes; returns the
        packed scene, that array, the kernel seconds and, for a counting
        build, each ray's traversal counts ((rays, 4), else None)."""
        features = self.resolve(features or features_for(scene))
        with self._device_errors():
            program, _ = self.program(features)
            features = self.resolve(features)  # one-packet tiles, if the device refused more
        real = real_dtype(features.precision)
        count = len(origins)
        with self._lock, self._device_errors():
            recorder = Recorder(self.context, self.queue)
            packed, buffers, _ = self._upload(scene, features, None, recorder)
            rays = self._ray_buffers(recorder, real, origins=origins, directions=directions)
            rays += [recorder.upload(name, np.ascontiguousarray(values, real), "rays")
                     for name, values in extra.items()]
            array = result(features)
            out = cl.Buffer(self.context, cl.mem_flags.WRITE_ONLY, array.nbytes)
            counts = np.zeros((count, 4), np.int32) if features.counters else None
            tally = ([cl.Buffer(self.context, cl.mem_flags.WRITE_ONLY, max(4, counts.nbytes))]
                     if counts is not None else [])
            kernel = cl.Kernel(program, entry)
            kernel.set_args(*buffers, np.int32(count), *rays, out, *tally)
            # A nearest-hit work-item traces a tile of packets (Features.primary_rays).
            per_item = features.primary_rays if entry == "pr_trace_rays" else features.lanes
            recorder.launch(kernel, global_size(count, per_item, self.local_size),
                            (self.local_size,) if self.local_size else None, "rays")
            recorder.read("results", array, out, "readback")
            if counts is not None:
                recorder.read("traversal counts", counts, tally[0], "counters")
            seconds = stage_seconds(recorder.operations())["rays"]
        return packed, array, seconds, counts

    def trace_rays(self, scene: Scene, origins: np.ndarray, directions: np.ndarray,
                   features: Features | None = None) -> tuple[np.ndarray, np.ndarray, float]:
        """Nearest hits of arbitrary rays: (t, prim, kernel seconds); prim -1
        for a miss. Primitives are numbered spheres, planes, then triangles."""
        hits, seconds = self.nearest_hits(scene, origins, directions, features)
        return hits["t"], hits["prim"], seconds

    def nearest_hits(self, scene: Scene, origins: np.ndarray, directions: np.ndarray,
                     features: Features | None = None) -> tuple[np.ndarray, float]:
        """Nearest hits of arbitrary rays as a pr_hit array (t, u, v, prim,
        prim numbered as in trace_rays) and the kernel seconds."""
        packed, hits, seconds, _ = self._ray_kernel(
            scene, features, "pr_trace_rays", origins, directions, {},
            lambda f: np.zeros(len(origins), struct_dtype("pr_hit", f.precision)))
        hits["prim"] = packed.scene_prims(hits["prim"])
        return hits, seconds

    def occluded_rays(self, scene: Scene, origins: np.ndarray, directions: np.ndarray,
                      tmax: np.ndarray,
                      features: Features | None = None) -> tuple[np.ndarray, float]:
        """Whether anything lies on each ray within (0, tmax), and kernel seconds."""
        _, flags, seconds, _ = self._occluded(scene, origins, directions, tmax, features)
        return flags.astype(bool), seconds

    def _occluded(self, scene, origins, directions, tmax, features):
        return self._ray_kernel(scene, features, "pr_occluded_rays", origins, directions,
                                {"tmax": tmax}, lambda f: np.zeros(len(origins), np.int32))

    def count_rays(self, scene: Scene, origins: np.ndarray, directions: np.ndarray,
                   tmax: np.ndarray | None = None,
                   features: Features | None = None) -> np.ndarray:
        """Each ray's traversal counts (nodes, boxes, triangles, spheres; see
        counters.py), as a nearest-hit ray or, given `tmax`, as a shadow
        ray from a counting build of `features`."""
        features = dataclasses.replace(features or features_for(scene), counters=True)
        if tmax is None:
            _, _, _, counts = self._ray_kernel(
                scene, features, "pr_trace_rays", origins, directions, {},
                lambda f: np.zeros(len(origins), struct_dtype("pr_hit", f.precision)))
        else:
            _, _, _, counts = self._occluded(scene, origins, directions, tmax, features)
        return counts
