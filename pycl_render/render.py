"""The OpenCL renderer: upload a packed scene, launch the kernels, read the image."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import pyopencl as cl

from .device import choose_device, device_label, has_fp64
from .errors import UserError
from .features import Features, features_for
from .layout import pack_scene, real_dtype, struct_dtype
from .program import build_program
from .scene import Scene

LOCAL_SIZE = 64               # one size for every launch: PoCL compiles per local size
MAX_BAND_PIXELS = 1 << 20     # bounds device memory: hits + accum for 1 Mpixel


@dataclass
class RenderResult:
    image: np.ndarray                  # (H, W, 3), float32 or float64 (the precision)
    build_s: float = 0.0               # program build (0 when it was cached)
    accel_s: float = 0.0               # BVH build (part of render_s)
    render_s: float = 0.0              # scene packing, BVH, uploads, launches, read-back
    stage_s: dict[str, float] = field(default_factory=dict)  # kernel time per stage
    rays: dict[str, int] = field(default_factory=dict)       # primary and shadow rays traced


_contexts: dict[int, tuple[cl.Context, cl.CommandQueue]] = {}


def _global_size(rays: int, lanes: int) -> tuple[int]:
    """Work-items for `rays` rays: one per packet, rounded up to the local size."""
    packets = -(-rays // lanes)
    return (-(-packets // LOCAL_SIZE) * LOCAL_SIZE,)


@dataclass(frozen=True)
class Tiles:
    """The order of primary rays: packets are tiles of 4 x (lanes / 4)
    pixels, tiles row by row over the image padded to whole tiles (the
    mapping of pr_tile_pixel in kernels/render.cl)."""

    width: int
    height: int
    lanes: int

    @property
    def shape(self) -> tuple[int, int]:
        return 4, self.lanes // 4

    @property
    def padded_pixels(self) -> int:
        tw, th = self.shape
        return -(-self.width // tw) * tw * -(-self.height // th) * th

    def pixel_order(self) -> np.ndarray:
        """Row-major indices of the image's pixels, in tile order (padding left out)."""
        tw, th = self.shape
        index = np.arange(self.padded_pixels)
        tile, lane = np.divmod(index, self.lanes)
        tile_y, tile_x = np.divmod(tile, -(-self.width // tw))
        px, py = tile_x * tw + lane % tw, tile_y * th + lane // tw
        inside = (px < self.width) & (py < self.height)
        return (py * self.width + px)[inside]

    def to_image(self, values: np.ndarray) -> np.ndarray:
        """(padded_pixels, C) values in tile order -> (height, width, C)."""
        tw, th = self.shape
        tiles_x, tiles_y = -(-self.width // tw), -(-self.height // th)
        grid = values.reshape(tiles_y, tiles_x, th, tw, -1).transpose(0, 2, 1, 3, 4)
        return grid.reshape(tiles_y * th, tiles_x * tw, -1)[: self.height, : self.width]


def packet_lanes(device: cl.Device, precision: str) -> int:
    """Rays per packet: 16 where the device's native vectors hold 16 of the
    precision's numbers (AVX-512 in fp32), else 8. Measured on the showcase
    and a 1M-triangle mesh: 16 lanes 1.07-1.25x faster on AVX-512."""
    width = device.native_vector_width_double if precision == "fp64" else device.native_vector_width_float
    return 16 if width >= 16 else 8


class Renderer:
    """Renders scenes on one OpenCL device.

    `device` is a pyopencl Device or a `--device` spec string (None: the
    default choice, see device.choose_device).
    """

    def __init__(self, device: cl.Device | str | None = None):
        if not isinstance(device, cl.Device):
            device = choose_device(device)
        self.device = device
        if device.int_ptr not in _contexts:
            context = cl.Context([device])
            queue = cl.CommandQueue(
                context, properties=cl.command_queue_properties.PROFILING_ENABLE)
            _contexts[device.int_ptr] = (context, queue)
        self.context, self.queue = _contexts[device.int_ptr]
        self._uploaded = None  # (scene, features, packed, buffers) of the last upload

    @property
    def label(self) -> str:
        return device_label(self.device)

    def program(self, features: Features) -> tuple[cl.Program, float]:
        """The built program for `features` and the seconds the build took."""
        if features.precision == "fp64" and not has_fp64(self.device):
            raise UserError(f"device {self.label} has no fp64 support (cl_khr_fp64); "
                            "use --precision fp32")
        start = time.perf_counter()
        lanes = packet_lanes(self.device, features.precision)
        program = build_program(self.context, "render.cl",
                                [*features.build_options(), f"-DPR_LANES={lanes}"])
        return program, time.perf_counter() - start

    def render(self, scene: Scene, features: Features | None = None) -> RenderResult:
        """Render a static scene (one animation frame: `scene.at_frame(n)`).

        `features` defaults to what the scene needs; a superset (e.g. the
        all-on `Features()`) renders the same image with generic kernels.
        """
        features = features or features_for(scene)
        program, build_s = self.program(features)
        start = time.perf_counter()
        packed, scene_buffers, fresh = self.upload(scene, features)
        mf = cl.mem_flags
        width, height = scene.render.width, scene.render.height
        samples = scene.render.samples
        lanes = packet_lanes(self.device, features.precision)
        tiles = Tiles(width, height, lanes)
        pixels = tiles.padded_pixels  # whole tiles; the padding is cropped below
        band = min(pixels, MAX_BAND_PIXELS)
        real = real_dtype(features.precision)
        hits = cl.Buffer(self.context, mf.READ_WRITE, band * struct_dtype("pr_hit", features.precision).itemsize)
        accum = cl.Buffer(self.context, mf.READ_WRITE, band * 4 * real.itemsize)
        counts = np.zeros(samples, np.int32)  # shadow rays of one band, per sample pass
        counter = cl.Buffer(self.context, mf.READ_WRITE, counts.nbytes)
        shadow_rays = 0
        trace = cl.Kernel(program, "pr_trace_primary")
        shade = cl.Kernel(program, "pr_shade")
        image = np.empty((pixels, 4), real)
        events: dict[str, list[cl.Event]] = {"primary": [], "shade": []}
        for first in range(0, pixels, band):
            count = min(band, pixels - first)
            cl.enqueue_copy(self.queue, counter, np.zeros_like(counts))
            global_size = _global_size(count, lanes)
            for sample in range(samples):
                tail = (np.int32(first), np.int32(count), np.int32(sample))
                trace.set_args(*scene_buffers, *tail, hits)
                events["primary"].append(cl.enqueue_nd_range_kernel(
                    self.queue, trace, global_size, (LOCAL_SIZE,)))
                shade.set_args(*scene_buffers, *tail, hits, accum, counter)
                events["shade"].append(cl.enqueue_nd_range_kernel(
                    self.queue, shade, global_size, (LOCAL_SIZE,)))
            cl.enqueue_copy(self.queue, image[first:first + count], accum)
            cl.enqueue_copy(self.queue, counts, counter, is_blocking=True)
            shadow_rays += int(counts.astype(np.int64).sum())
        render_s = time.perf_counter() - start
        stage_s = {name: sum((e.profile.end - e.profile.start) * 1e-9 for e in evs)
                   for name, evs in events.items()}
        result = tiles.to_image(image[:, :3]) / real.type(samples)
        rays = {"primary": width * height * samples, "shadow": shadow_rays}
        return RenderResult(result, build_s, packed.accel_s if fresh else 0.0, render_s, stage_s, rays)

    def upload(self, scene: Scene, features: Features):
        """The scene packed for `features` and its device buffers, and whether
        this call made them: the last scene's are kept, so rendering the same
        (immutable) Scene again neither packs nor sends 48 MB per million
        triangles again."""
        if self._uploaded is not None and self._uploaded[0] is scene and self._uploaded[1] == features:
            return self._uploaded[2], self._uploaded[3], False
        self._uploaded = None  # free the previous scene's buffers first
        packed = pack_scene(scene, features.precision, with_bvh=features.bvh)
        mf = cl.mem_flags
        buffers = [cl.Buffer(self.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=array)
                   for array in (packed.frame, packed.spheres, packed.planes, packed.triangles,
                                 packed.vertex_normals, packed.materials, packed.lights,
                                 packed.bvh_nodes, packed.bvh_items)]
        self._uploaded = (scene, features, packed, buffers)
        return packed, buffers, True

    def _ray_launch(self, scene, features, origins, directions):
        features = features or features_for(scene)
        program, _ = self.program(features)
        packed, buffers, _ = self.upload(scene, features)
        real = real_dtype(features.precision)
        mf = cl.mem_flags
        count = len(origins)
        rays = []
        for array in (origins, directions):
            padded = np.zeros((count, 4), real)
            padded[:, :3] = array
            rays.append(cl.Buffer(self.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=padded))
        return program, packed, buffers, rays, real, count, _global_size(
            count, packet_lanes(self.device, features.precision))

    def trace_rays(self, scene: Scene, origins: np.ndarray, directions: np.ndarray,
                   features: Features | None = None) -> tuple[np.ndarray, np.ndarray, float]:
        """Nearest hits of arbitrary rays: (t, prim, kernel seconds); prim -1
        for a miss. Primitives are numbered spheres, planes, then triangles."""
        program, packed, buffers, rays, real, count, global_size = self._ray_launch(
            scene, features, origins, directions)
        hit_dtype = struct_dtype("pr_hit", "fp64" if real == np.float64 else "fp32")
        hits = np.zeros(count, hit_dtype)
        out = cl.Buffer(self.context, cl.mem_flags.WRITE_ONLY, hits.nbytes)
        kernel = cl.Kernel(program, "pr_trace_rays")
        kernel.set_args(*buffers, np.int32(count), *rays, out)
        event = cl.enqueue_nd_range_kernel(self.queue, kernel, global_size, (LOCAL_SIZE,))
        cl.enqueue_copy(self.queue, hits, out, wait_for=[event], is_blocking=True)
        return hits["t"], packed.scene_prims(hits["prim"]), (event.profile.end - event.profile.start) * 1e-9

    def occluded_rays(self, scene: Scene, origins: np.ndarray, directions: np.ndarray,
                      tmax: np.ndarray, features: Features | None = None) -> tuple[np.ndarray, float]:
        """Whether anything lies on each ray within (0, tmax), and kernel seconds."""
        program, _, buffers, rays, real, count, global_size = self._ray_launch(
            scene, features, origins, directions)
        far = cl.Buffer(self.context, cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR,
                        hostbuf=np.ascontiguousarray(tmax, real))
        flags = np.zeros(count, np.int32)
        out = cl.Buffer(self.context, cl.mem_flags.WRITE_ONLY, flags.nbytes)
        kernel = cl.Kernel(program, "pr_occluded_rays")
        kernel.set_args(*buffers, np.int32(count), *rays, far, out)
        event = cl.enqueue_nd_range_kernel(self.queue, kernel, global_size, (LOCAL_SIZE,))
        cl.enqueue_copy(self.queue, flags, out, wait_for=[event], is_blocking=True)
        return flags.astype(bool), (event.profile.end - event.profile.start) * 1e-9
