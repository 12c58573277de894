"""The OpenCL renderer: upload a packed scene, launch the kernels, read the image.

Every launch and copy goes through a timeline.Recorder; the result carries
that timeline, and the stage times are derived from it.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import dataclasses
import os
import threading
import time
from collections.abc import Callable

import numpy as np
import pyopencl as cl

from ..errors import DeviceError, UserError
from ..kernel import memory
from ..kernel.bvh import BvhParams
from ..kernel.features import Features, features_for
from ..kernel.layout import real_dtype, struct_dtype
from ..kernel.packing import GEOMETRY_BUFFERS, KERNEL_ARRAYS, BvhCache, PackedScene, pack_scene
from ..kernel.tiles import Tiles
from ..result import Operation, RenderResult, stage_seconds
from ..scene import passes
from ..scene.extent import check_extent
from ..scene.model import Scene
from ..scene.settings import KernelPath, RayBvh
from .calibration import (
    DESCRIPTION,
    cache_file,
    cached_calibration,
    calibration_scene,
    calibration_timer,
    fastest_with_seconds,
)
from .choice import device_candidates
from .counters import CounterBuffers, counters_band
from .devices import (
    all_devices,
    default_kernels,
    device_label,
    device_spec,
    has_fp64,
    packet_lanes,
    signature,
)
from .devices import build_options as device_build_options
from .program import ProgramCache
from .timeline import Recorder

__all__ = ["Renderer", "RenderResult", "Operation", "default_device", "packet_lanes"]

# One work-group size for every launch (PoCL compiles a kernel per local
# size): 64, measured against the driver's choice and 8 to 128 (README,
# "Work-group size"). Renderer(local_size=...) and --local-size override it.
LOCAL_SIZE = 64
MAX_BAND_PIXELS = 1 << 20     # bounds device and host memory: a band's hits and sums
# PoCL compiles a kernel once for grids of fewer than 65535 work-items (its
# "smallgrid" variant, which the warm-up launch compiles) and again for any
# wider grid: a band of more work-items (fp64's 8-ray packets, 1M pixels)
# compiled that second variant in the middle of the render (0.8 s of the
# first render_s of the showcase at 1920x1080 in fp64). No launch on a CPU
# device is wider.
MAX_LAUNCH_ITEMS = 65534
# A GPU needs far wider launches to fill (65,534 items are some 2,000 warps:
# a data-centre GPU holds 132 x 64 at once): its cap is this many work-items
# per compute unit, four times what an NVIDIA SM or an AMD CU keeps resident.
GPU_ITEMS_PER_UNIT = 8192
# A band's launches (every sample pass of its pixels) are sized from the time
# per pixel that the band before measured, to about BAND_SECONDS: no launch
# runs long enough for a display GPU's watchdog (about 1-2 s) to kill it, and
# Ctrl-C, which waits for the band in flight, stops soon. The first band is
# small, as nothing is measured yet.
BAND_SECONDS = 0.25
FIRST_BAND_PIXELS = 1 << 18   # unless the renderer has measured this scene before
BAND_GROWTH = 8               # at most this factor from one band to the next


def _global_size(rays: int, lanes: int, local_size: int | None = LOCAL_SIZE) -> tuple[int]:
    """Work-items for `rays` rays: one per packet, rounded up to the local
    size (to LOCAL_SIZE when the driver chooses it: the same work either way)."""
    multiple = local_size or LOCAL_SIZE
    packets = -(-rays // lanes)
    return (-(-packets // multiple) * multiple,)


def _next_band(launched: list[cl.Event], count: int, most: int, row: int) -> int:
    """Pixels of the next band: as many as BAND_SECONDS of the kernel time
    per pixel just measured (the band's events, finished) allows, whole rows
    of tiles, at most `most` and BAND_GROWTH times `count`."""
    seconds = sum(e.profile.end - e.profile.start for e in launched) * 1e-9
    fit = most if seconds <= 0 else int(BAND_SECONDS * count / seconds)
    return max(row, min(most, fit, BAND_GROWTH * count) // row * row)


def launch_items(device: cl.Device) -> int:
    """The most work-items one launch has on `device` (see MAX_LAUNCH_ITEMS)."""
    if device.type & cl.device_type.GPU:
        return max(MAX_LAUNCH_ITEMS, device.max_compute_units * GPU_ITEMS_PER_UNIT)
    return MAX_LAUNCH_ITEMS


def band_pixels(tiles: Tiles, lanes: int, local_size: int | None = LOCAL_SIZE,
                most_items: int = MAX_LAUNCH_ITEMS) -> int:
    """Pixels rendered per launch: whole rows of tiles (so each band is whole
    image rows), as many as fit MAX_BAND_PIXELS and a grid of `most_items`
    work-items (launch_items) of `lanes` rays each (rounded to
    `local_size`), at least one row."""
    multiple = local_size or LOCAL_SIZE
    most = min(MAX_BAND_PIXELS, most_items // multiple * multiple * lanes)
    per_row = tiles.row_pixels
    return min(tiles.padded_pixels, max(1, most // per_row) * per_row)


def default_choice(progress: Callable[[str], None] = lambda message: None
                   ) -> tuple[cl.Device, str]:
    """The device a render uses when no --device is given, and why (for
    `pycl-render devices`); calibrates several CPU devices if not yet done,
    saying so to `progress` first."""
    devices = device_candidates(None)
    if len(devices) == 1:
        device = devices[0]
        if os.environ.get("PYOPENCL_CTX"):
            return device, f"named by PYOPENCL_CTX={os.environ['PYOPENCL_CTX']}"
        if device.type & cl.device_type.GPU:
            return device, "the first GPU that can render"
        alone = len(all_devices()) == 1
        return device, "the only device" if alone else "the only device that can render"
    if cached_calibration(devices) is None:
        progress("finding the fastest CPU device (once per machine: a few seconds)...")
    device, seconds = _fastest(devices)

    def took(d: cl.Device) -> str:
        s = seconds.get(signature(d))
        return "failed" if s is None else f"{1e3 * s:.1f} ms"

    others = ", ".join(f"{took(d)} on {device_spec(d)}" for d in devices if d != device)
    return device, (f"of {len(devices)} CPU devices, the fastest on the calibration scene "
                    f"({DESCRIPTION}): {took(device)} a render, "
                    f"against {others}; measured once, remembered in {cache_file()}")


def default_device(spec: str | None = None) -> cl.Device:
    """The device of a `--device` spec or PYOPENCL_CTX, else the first GPU,
    else of several CPU devices the fastest by calibration (calibration.py)."""
    devices = device_candidates(spec)
    return devices[0] if len(devices) == 1 else _fastest(devices)[0]


def _fastest(devices: list[cl.Device]) -> tuple[cl.Device, dict[str, float]]:
    """calibration.fastest_with_seconds, the calibration scene built (only
    when it is measured) once for all devices."""
    scene: list[Scene] = []

    def make_timer(device: cl.Device) -> Callable[[], float]:
        if not scene:
            scene.append(calibration_scene())
        return calibration_timer(Renderer(device), scene[0])

    return fastest_with_seconds(devices, make_timer)


def _choice(name: str, kind: type, value):
    """A Renderer argument parsed into its settings enum (None stays None)."""
    if value is None or isinstance(value, kind):
        return value
    try:
        return kind(value)
    except ValueError:
        raise UserError(f"{name}: must be one of {', '.join(kind)}, got {value!r}") from None


class _PassBuffers:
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


class Renderer:
    """Renders scenes on one OpenCL device.

    `device` is a pyopencl Device or a `--device` spec string (None: the
    default choice, see `default_device`). The renderer owns its context and
    queue, the programs it built (at most `program_cache_size`), the BVHs of
    the last `bvh_cache_size` geometries, and the device buffers of the last
    scene it rendered (reused for a scene of equal content). One renderer may
    be shared by threads; its renders then run one at a time. `kernels` and
    `ray_bvh` are the kernel path and the rays path's tree of scenes that
    set none (render.kernels, render.ray_bvh; None: the device's path, the
    binary tree).
    """

    kind = "opencl"

    def __init__(self, device: cl.Device | str | None = None, *, program_cache_size: int = 32,
                 bvh_cache_size: int = 4, local_size: int | None = LOCAL_SIZE,
                 kernels: str | None = None, ray_bvh: str | None = None):
        if device is not None and not isinstance(device, (cl.Device, str)):
            raise UserError(f"Renderer: device must be a pyopencl Device or a --device spec "
                            f"string, got {type(device).__name__}")
        if not isinstance(device, cl.Device):
            device = default_device(device)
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
        self._warm_queue: cl.CommandQueue | None = None  # for _warm_up's launches
        self._warm_buffer: cl.Buffer | None = None
        self._uploaded = None  # (scene, key, packed, buffers) of the last upload
        # The band size the last render of a scene's geometry and features
        # measured (see BAND_SECONDS): its next render starts with it.
        self._band_pixels: dict[tuple, int] = {}
        # The copies of the last upload() (a render's own are in its timeline).
        self.upload_timeline: tuple[Operation, ...] = ()

    @property
    def label(self) -> str:
        return device_label(self.device)

    def resolve(self, features: Features) -> Features:
        """`features` with the kernel path and the lanes filled in where they
        are not set: one ray per work-item on a GPU, else packets of the
        device's native vector width."""
        if features.lanes is not None:
            return features
        kernels = features.kernels or self.kernels or default_kernels(self.device)
        return features.for_device(kernels, packet_lanes(self.device, features.precision),
                                   self.ray_bvh)

    def _tiles_and_band(self, scene: Scene, features: Features) -> tuple[Tiles, int]:
        """The image's tiles for `features` (resolved) and the pixels of a band."""
        tiles = Tiles(scene.render.width, scene.render.height, features.tile_pixels,
                      features.tile_width)
        return tiles, band_pixels(tiles, features.lanes, self.local_size,
                                  launch_items(self.device))

    def memory_estimate(self, scene: Scene, features: Features | None = None, *,
                        streamed: bool = False) -> memory.MemoryEstimate:
        """What rendering `scene` will hold (see memory.estimate); `streamed`:
        its rows go to a `rows` callback, not into a whole image."""
        features = self.resolve(features or features_for(scene))
        _, band = self._tiles_and_band(scene, features)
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
        driver that compiles a kernel at its first launch (PoCL: 0.3 s and
        1.0 s for the showcase) does it here, and the seconds count it."""
        self._check_precision(features)
        features = self.resolve(features)
        return self.programs.get("render.cl", self.build_options(features),
                                 lambda program: self.warm_up(program, features))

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

    def render(self, scene: Scene, features: Features | None = None,
               bvh_params: BvhParams | None = None, *,
               rows: Callable[[np.ndarray, dict[str, np.ndarray]], None] | None = None
               ) -> RenderResult:
        """Render a static scene (one animation frame: `scene.at_frame(n)`).

        `features` defaults to what the scene needs; a superset (e.g. the
        all-on `Features()`, for a scene without textures) renders the same image
        with generic kernels.
        `bvh_params` sets how the BVH is built (default: BvhParams()).
        `rows`, when given, receives the image as it is made: successive
        (n, width, 3) bands of rows, top to bottom, each with the same rows
        of the passes the features ask for ({name: (n, width[, C])}, {}
        without passes; passes.py), as rows(band, passes_band) (an
        image.ImageWriter's write_rows), and the result's image and passes
        are None and {}; the time it takes is left out of render_s. Without
        it the whole image and passes are the result's.
        """
        if not isinstance(scene, Scene):
            raise UserError(f"Renderer.render: needs a Scene (load_scene, scene_from_dict), "
                            f"got {type(scene).__name__}")
        with self._device_errors():
            return self._render(scene, features, bvh_params, rows)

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

    def _render(self, scene: Scene, features: Features | None, bvh_params: BvhParams | None,
                rows: Callable[[np.ndarray, dict[str, np.ndarray]], None] | None
                ) -> RenderResult:
        features = self.resolve(features or features_for(scene))
        check_extent(scene, features.precision)
        self._check_precision(features)
        # A new program builds (and its kernels compile) on the build thread
        # while this one packs the scene: the driver's compiler releases the GIL.
        building = (None if self.programs.has("render.cl", self.build_options(features))
                    else self._builder.submit(self.program, features))
        with self._lock:
            start = time.perf_counter()
            recorder = Recorder(self.context, self.queue)
            # (should the upload fail, its error is the one raised; a build in
            # flight finishes on its thread and is cached for the next render)
            packed, scene_buffers, fresh = self._upload(scene, features, bvh_params, recorder)
            waiting = time.perf_counter()
            program, build_s = building.result() if building is not None else \
                self.program(features)
            start += time.perf_counter() - waiting  # the build's time, not the render's
            width, height, samples = scene.render.width, scene.render.height, scene.render.samples
            lanes = features.lanes
            tiles, band = self._tiles_and_band(scene, features)
            pixels = tiles.padded_pixels  # whole tiles; the padding is cropped
            if features.counters:  # a band's counts stay within COUNTER_BAND_BYTES
                band = counters_band(band, tiles.row_pixels, samples, len(scene.lights))
            real = real_dtype(features.precision)
            mf = cl.mem_flags
            hits = cl.Buffer(self.context, mf.READ_WRITE,
                             band * struct_dtype("pr_hit", features.precision).itemsize)
            accum = cl.Buffer(self.context, mf.READ_WRITE, band * 4 * real.itemsize)
            counts = np.zeros(samples, np.int32)  # shadow rays of one band, per sample pass
            counter = cl.Buffer(self.context, mf.READ_WRITE, counts.nbytes)
            shadow_rays = 0
            tally = (CounterBuffers(self.context, band, samples,
                                    len(scene.lights) if features.shadows else 0)
                     if features.counters else None)
            pass_out = _PassBuffers(self.context, features.passes, band, real)
            trace = cl.Kernel(program, "pr_trace_primary")
            shade = cl.Kernel(program, "pr_shade")
            readback = np.empty((band, 4), real)
            image = None if rows is not None else np.empty((height, width, 3), real)
            frame_passes = ({} if rows is not None else
                            {name: np.empty(passes.pass_shape(name, height, width),
                                            passes.pass_dtype(name, real))
                             for name in features.passes})
            output_s = 0.0  # spent in `rows`: not the renderer's time
            row = tiles.row_pixels
            measured = (features, scene.geometry_fingerprint, samples)
            next_count = self._band_pixels.get(measured, FIRST_BAND_PIXELS)
            first, next_count = 0, min(band, max(1, next_count // row) * row)
            while first < pixels:
                count = min(next_count, pixels - first)
                recorder.write("shadow-ray counters", counter, np.zeros_like(counts), "shade")
                if tally is not None:
                    tally.clear(recorder)
                global_size = _global_size(count, lanes, self.local_size)
                local = (self.local_size,) if self.local_size else None
                launched = []
                for sample in range(samples):
                    tail = (np.int32(first), np.int32(count), np.int32(sample))
                    trace.set_args(*scene_buffers, *tail, hits,
                                   *([tally.primary] if tally else []))
                    launched.append(recorder.launch(trace, global_size, local, "primary"))
                    shade.set_args(*scene_buffers, *tail, hits, accum, counter,
                                   *pass_out.buffers, *([tally.shadow] if tally else []))
                    launched.append(recorder.launch(shade, global_size, local, "shade"))
                recorder.read("image", readback[:count], accum, "readback")
                pass_out.read(recorder, count)
                next_count = _next_band(launched, count, band, row)
                if len(self._band_pixels) > 256:  # a long batch of distinct scenes
                    self._band_pixels.clear()
                self._band_pixels[measured] = next_count
                recorder.read("shadow-ray counts", counts, counter, "readback")
                shadow_rays += int(counts.astype(np.int64).sum())
                tile_row = first // tiles.row_pixels
                if tally is not None:
                    tally.read(recorder, tiles, tile_row, count)
                band_rows = tiles.to_rows(readback[:count, :3], tile_row) / real.type(samples)
                passes_band = pass_out.band(tiles, tile_row, count, scene, packed)
                y = tile_row * tiles.shape[1]
                if image is not None:
                    image[y:y + len(band_rows)] = band_rows
                    for name, values in passes_band.items():
                        frame_passes[name][y:y + len(band_rows)] = values
                else:
                    handed = time.perf_counter()
                    rows(band_rows, passes_band)
                    output_s += time.perf_counter() - handed
                first += count
            timeline = recorder.operations()
            render_s = time.perf_counter() - start - output_s
        rays = {"primary": width * height * samples, "shadow": shadow_rays}
        return RenderResult(image, build_s, packed.accel_s if fresh else 0.0, render_s, timeline,
                            rays, features, tally.counts() if tally else None, frame_passes)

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
        # packs nor sends 48 MB per million triangles again. Fingerprints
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
            recorder.launch(kernel, _global_size(count, features.lanes, self.local_size),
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
