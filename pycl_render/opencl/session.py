"""A renderer's hold on one OpenCL device: its context and queue, the
programs it built, the BVHs it packed and the scene it uploaded last, and
what a build needs resolved (the kernel path, the lanes, the options).
Frames (renderer.py) and ray queries (rays.py) run on it."""

from __future__ import annotations

import concurrent.futures
import contextlib
import dataclasses
import threading
import warnings

import numpy as np
import pyopencl as cl

from ..errors import BuildError, DeviceError, DeviceWarning, UserError
from ..kernel import memory
from ..kernel.bands import LOCAL_SIZE, band_pixels, launch_items
from ..kernel.bvh import BvhParams
from ..kernel.features import Features, features_for
from ..kernel.packing import GEOMETRY_BUFFERS, KERNEL_ARRAYS, BvhCache, PackedScene, pack_scene
from ..kernel.tiles import Tiles
from ..operations import Operation
from ..scene import passes
from ..scene.model import Scene
from ..scene.settings import KernelPath, RayBvh, parsed
from .devices import build_options as device_build_options
from .devices import default_kernels, device_label, has_fp64, packet_lanes
from .program import ProgramCache
from .timeline import Recorder


def _choice(name: str, kind: type, value):
    """A Renderer argument read into its settings enum (settings.parsed),
    its mistake the caller's."""
    try:
        return parsed(kind, value, name)
    except ValueError as exc:
        raise UserError(str(exc)) from None


class DeviceSession:
    """Uploads and caches on `device` (a pyopencl Device): see Renderer,
    which adds frames and ray queries and chooses the device."""

    def __init__(self, device: cl.Device, *, program_cache_size: int = 32,
                 bvh_cache_size: int = 4, local_size: int | None = LOCAL_SIZE,
                 kernels: str | None = None, ray_bvh: str | None = None):
        self.device = device
        # The kernel path of scenes that do not set render.kernels (None: the
        # device's, see resolve), and the rays path's tree where a scene sets
        # none (None: binary).
        self.kernels = _choice("kernels", KernelPath, kernels)
        self.ray_bvh = _choice("ray_bvh", RayBvh, ray_bvh)
        limit = device.max_work_group_size
        if local_size is not None and not (isinstance(local_size, int) and
                                           1 <= local_size <= limit):
            raise UserError(f"local size: must be in [1, {limit}] on {device_label(device)}, "
                            f"or None for the driver's choice, got {local_size!r}")
        self.local_size = local_size  # of every launch; None: the driver's choice
        self.context = cl.Context([device])
        self.queue = cl.CommandQueue(self.context,
                                     properties=cl.command_queue_properties.PROFILING_ENABLE)
        self.programs = ProgramCache(self.context, program_cache_size)
        self.bvh_cache = BvhCache(bvh_cache_size)
        self._lock = threading.RLock()
        self._warm_lock = threading.Lock()
        # Builds a new program while render() packs the scene (not a daemon:
        # the interpreter waits for a build in progress rather than exit under it).
        self._builder = concurrent.futures.ThreadPoolExecutor(
            1, thread_name_prefix="pycl-render-build")
        # Why the device refused tiles of several packets (program), else None.
        self.tiles_refused: str | None = None
        self._warm_queue: cl.CommandQueue | None = None  # for warm_up's launches
        self._warm_buffer: cl.Buffer | None = None
        self._uploaded = None  # (scene, key, packed, buffers) of the last upload
        # The copies of the last upload() (a render's own are in its timeline).
        self.upload_timeline: tuple[Operation, ...] = ()

    @property
    def label(self) -> str:
        return device_label(self.device)

    def resolve(self, features: Features) -> Features:
        """`features` with the kernel path and the lanes filled in where they
        are not set: one ray per work-item on a GPU, else packets of the
        device's native vector width; and with one-packet tiles on a device
        that refused larger ones (see program)."""
        if features.lanes is None:
            kernels = features.kernels or self.kernels or default_kernels(self.device)
            features = features.for_device(kernels, packet_lanes(self.device, features.precision),
                                           self.ray_bvh)
        if self.tiles_refused and features.primary_packets > 1:
            features = dataclasses.replace(features, tile_packets=1)
        return features

    def tiles_and_band(self, scene: Scene, features: Features) -> tuple[Tiles, int]:
        """The image's tiles for `features` (resolved) and the pixels of a band."""
        tiles = Tiles(scene.render.width, scene.render.height, features.tile_pixels,
                      features.tile_width)
        gpu = bool(self.device.type & cl.device_type.GPU)
        return tiles, band_pixels(tiles, features.lanes, self.local_size,
                                  launch_items(gpu, self.device.max_compute_units))

    def memory_estimate(self, scene: Scene, features: Features | None = None, *,
                        streamed: bool = False) -> memory.MemoryEstimate:
        """What rendering `scene` will hold (see memory.estimate); `streamed`:
        its rows go to a `rows` callback, not into a whole image."""
        features = self.resolve(features or features_for(scene))
        _, band = self.tiles_and_band(scene, features)
        return memory.estimate(scene, features.precision, band_pixels=band,
                               streamed=streamed)

    def device_memory(self) -> memory.DeviceMemory:
        unified = bool(self.device.type & cl.device_type.CPU)
        try:
            unified = unified or bool(self.device.host_unified_memory)
        except cl.Error:  # not reported by OpenCL 3.0 drivers that dropped it
            pass
        return memory.DeviceMemory(self.device.global_mem_size, self.device.max_mem_alloc_size,
                                   unified)

    def _check_precision(self, features: Features) -> None:
        if features.precision == "fp64" and not has_fp64(self.device):
            raise UserError(f"device {self.label} has no fp64 support (cl_khr_fp64); "
                            "use --precision fp32")

    def build_options(self, features: Features) -> list[str]:
        """The build options of `features` (resolved) on this device."""
        return features.build_options() + device_build_options(self.device)

    def program(self, features: Features) -> tuple[cl.Program, float]:
        """The built program for `features`, its render kernels compiled, and
        the seconds that took (0 when cached). A new build launches both
        render kernels once over no pixels before it is cached, so that a
        driver that compiles a kernel at its first launch (PoCL does:
        docs/performance.md, "Constants and their figures") does it here,
        and the seconds count it."""
        self._check_precision(features)
        features = self.resolve(features)
        try:
            return self.programs.get("render.cl", self.build_options(features),
                                     lambda program: self.warm_up(program, features))
        except (BuildError, cl.Error) as exc:
            # A tile's packets are one work-item's private arrays: a device
            # whose private memory they exceed fails the build or its first
            # launch. It renders with one packet a work-item from then on
            # (resolve), said once; a failure of that build is the device's.
            if features.primary_packets == 1:
                raise
            reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            self.tiles_refused = reason
            warnings.warn(f"device {self.label}: its build of {features.primary_packets}-packet "
                          f"tiles failed ({reason}); rendering one packet a work-item",
                          DeviceWarning, stacklevel=2)
            return self.program(features)

    def warm_up(self, program: cl.Program, features: Features) -> None:
        """Launch pr_trace_primary and pr_shade of `program` (built for
        `features`) with a count of 0 (every work-item returns at once) in
        one work-group of the renders' size, on a queue of their own, and
        wait for them. Under the driver's choice of size (local_size None)
        the size is not known: nothing is launched."""
        if not self.local_size:
            return
        with self._warm_lock:
            if self._warm_queue is None:
                self._warm_queue = cl.CommandQueue(self.context)
                self._warm_buffer = cl.Buffer(self.context, cl.mem_flags.READ_WRITE, 256)
            queue, dummy = self._warm_queue, self._warm_buffer
            tail = [np.int32(0)] * 3  # first_pixel, count, sample
            counting = [dummy] if features.counters else []
            size = (self.local_size,)
            events = []
            shade_outputs = 3 + passes.has_sums(features.passes) + passes.has_ids(features.passes)
            for name, outputs in (("pr_trace_primary", 1), ("pr_shade", shade_outputs)):
                kernel = cl.Kernel(program, name)
                kernel.set_args(*[dummy] * len(KERNEL_ARRAYS), *tail,
                                *[dummy] * outputs, *counting)
                events.append(cl.enqueue_nd_range_kernel(queue, kernel, size, size))
            cl.wait_for_events(events)

    @contextlib.contextmanager
    def _device_errors(self):
        """An OpenCL error inside (OUT_OF_RESOURCES, a lost device, a launch
        refused) becomes a DeviceError of one line naming the device; the
        buffers kept for the next render are dropped (the device may have
        lost them)."""
        try:
            yield
        except cl.Error as exc:
            self._uploaded = None
            what = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise DeviceError(f"device {self.label} failed: {what}", detail=str(exc)) from None

    def upload(self, scene: Scene, features: Features, bvh_params: BvhParams | None = None
               ) -> tuple[PackedScene, list[cl.Buffer], bool]:
        """The scene packed for `features` and its device buffers, and whether
        this call made them (see `render` for the arguments)."""
        with self._lock:
            recorder = Recorder(self.context, self.queue)
            uploaded = self._upload(scene, self.resolve(features), bvh_params, recorder)
            self.upload_timeline = recorder.operations()
            return uploaded

    def _upload(self, scene: Scene, features: Features, bvh_params: BvhParams | None,
                recorder: Recorder) -> tuple[PackedScene, list[cl.Buffer], bool]:
        # The last scene's buffers are kept: rendering a scene of the same
        # content again (the same object, or a copy sent to a worker) neither
        # packs nor sends its geometry again. Fingerprints
        # (a hash of every mesh array) are taken only for another object.
        params = (bvh_params or BvhParams()) if features.bvh else None
        uv_pass = "uv" in features.passes  # every mesh face's coordinates packed
        key = (features.precision, params, features.tree_layout, uv_pass)
        if self._uploaded is not None:
            last, last_key, packed, buffers = self._uploaded
            if last_key == key and (last is scene or last.fingerprint == scene.fingerprint):
                return packed, buffers, False
            if last_key == key and last.geometry_fingerprint == scene.geometry_fingerprint:
                # Another frame of the same objects (a camera or light moved):
                # the geometry's buffers stay, the few small ones are sent.
                packed = pack_scene(scene, features.precision, params, geometry=packed)
                buffers = [old if name in GEOMETRY_BUFFERS else
                           recorder.upload(name, array, "scene")
                           for (name, array), old in zip(packed.kernel_arrays(), buffers,
                                                         strict=True)]
                self._uploaded = (scene, key, packed, buffers)
                return packed, buffers, True
        self._uploaded = None  # free the previous scene's buffers first
        packed = pack_scene(scene, features.precision, params, self.bvh_cache,
                            layout=features.tree_layout, uv_pass=uv_pass)
        buffers = [recorder.upload(name, array, "scene") for name, array in packed.kernel_arrays()]
        self._uploaded = (scene, key, packed, buffers)
        return packed, buffers, True
