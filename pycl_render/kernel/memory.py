"""Memory a render will take, estimated before it is spent, against what the
machine has and what the user allows (`--max-memory`).

The estimate is built from the scene's counts and the kernels' struct sizes;
the two figures that depend on the BVH builder and NumPy's temporaries were
measured (tracked peak RSS, /proc/self/status VmHWM, on a 1M-triangle smooth
torus; docs/performance.md, "Memory of a render").
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from ..meshes import textures
from ..resources import gib
from ..scene.arrays import textured_faces
from ..scene.model import Mesh, Plane, Scene, Sphere, Triangle
from ..scene.passes import PASS_DTYPES, has_ids, has_sums, pass_dtype, sum_layout
from .layout import real_dtype, struct_dtype

PACK_SCRATCH_PER_TRIANGLE = 320  # BVH build and packing temporaries, beside the packed arrays
BVH_BYTES_PER_TRIANGLE = 16      # above the measured size (docs/performance.md)
BAND_HOST_BYTES_PER_PIXEL = 128  # read-back, tile reordering, the writer's float and 8-bit copies
PROCESS_BYTES = 256 << 20        # Python, NumPy, pyopencl and the OpenCL driver, loaded
_SIZE = re.compile(r"\s*(\d+(?:\.\d*)?|\.\d+)\s*([kmgt]?)(i?b?)\s*", re.IGNORECASE | re.ASCII)


@dataclass(frozen=True)
class MemoryEstimate:
    """Bytes by what holds them; `device` is the OpenCL device's memory
    (the host's own on a CPU device)."""

    host: dict[str, int] = field(default_factory=dict)
    device: dict[str, int] = field(default_factory=dict)
    largest_buffer: int = 0  # the biggest single device allocation

    @property
    def host_bytes(self) -> int:
        return sum(self.host.values())

    @property
    def device_bytes(self) -> int:
        return sum(self.device.values())

    def describe(self, unified: bool) -> str:
        parts = {**self.host, **{f"device {k}": v for k, v in self.device.items()}}
        listed = ", ".join(f"{name} {gib(size)}" for name, size in parts.items() if size)
        total = self.host_bytes + (self.device_bytes if unified else 0)
        return f"about {gib(total)} ({listed})"


def parse_size(text: str) -> int:
    """'8G', '512M', '1.5GiB', '1000000' (bytes) -> bytes; ValueError otherwise."""
    match = _SIZE.fullmatch(text)
    if not match:
        raise ValueError(f"not a size: {text!r} (e.g. 8G, 512M, 1.5GiB)")
    number, unit = float(match.group(1)), match.group(2).lower()
    return int(number * (1 << (10 * " kmgt".index(unit or " "))))


def estimate(scene: Scene, precision: str, *, band_pixels: int, streamed: bool = True,
             reference: bool = False) -> MemoryEstimate:
    """What rendering the static `scene` will hold at its peak: the loaded
    scene, packing and its BVH, the device buffers, a band of pixels, and the
    whole image unless it is `streamed` to a file. `reference`: the NumPy
    reference (no device; its brute force holds a band's rays)."""
    meshes = [o for o in scene.objects if isinstance(o, Mesh)]
    singles = sum(isinstance(o, Triangle) for o in scene.objects)
    triangles = singles + sum(len(m.corners) for m in meshes)
    smooth = sum(len(m.corners) for m in meshes if m.shaded_smooth)
    loaded = sum(a.nbytes for m in meshes for a in (m.corners, m.normals, m.texcoords, m.colours,
                                                      m.texcoords1, m.tangents) if a is not None)
    texels = textures.memory_bytes(scene.textures)  # from the files' headers: decoded later
    # coordinates are uploaded only for faces whose material has a texture,
    # and with the uv pass for every face that has them
    textured = sum(len(m.corners) if "uv" in scene.render.passes and m.texcoords is not None
                   else len(textured_faces(scene, m)) for m in meshes)
    real = real_dtype(precision).itemsize
    width, height = scene.render.width, scene.render.height
    image = 0 if streamed else width * height * 3 * (8 if reference else real)
    host = {"process": PROCESS_BYTES, "scene": loaded}  # held already: see refusal()
    passes = scene.render.passes
    # Per pixel of a band: the float passes' sums and their hit count, and
    # two ids (passes.sum_layout): on the device, read back on the host, and
    # the band's means there; the whole frame's passes unless streamed.
    sums = (sum_layout(passes)[1] + 1) * real if has_sums(passes) else 0
    ids = 8 if has_ids(passes) else 0
    frame_passes = 0 if streamed else width * height * sum(
        PASS_DTYPES[n][1] * pass_dtype(n, real_dtype(precision)).itemsize for n in passes)
    pass_band = band_pixels * (sums + ids)
    # The (object, face) table, 8 bytes a primitive, is built through int64
    # temporaries (arange, stack, concatenate): about 64 bytes a primitive.
    object_table = (triangles + len(scene.objects) + 1) * 64 if "object" in passes else 0
    if passes:
        host["passes"] = frame_passes + (0 if reference else 2 * pass_band + object_table)
    if texels:  # not held yet: decoded at packing, one at a time
        host.update(textures=texels,
                    **{"texture decoding": textures.decode_scratch_bytes(scene.textures)})
    if reference:
        band = 1 << 16  # reference.renderer.RAYS_PER_CHUNK rays, ~40 float64 arrays of 3 each
        host.update(reference=band * 40 * 24 + triangles * 200, image=image)
        return MemoryEstimate(host)
    tri_bytes = triangles * struct_dtype("pr_triangle", precision).itemsize
    normal_bytes = smooth * struct_dtype("pr_vertex_normals", precision).itemsize
    spheres = sum(isinstance(o, Sphere) for o in scene.objects)
    planes = sum(isinstance(o, Plane) for o in scene.objects)
    others = spheres * struct_dtype("pr_sphere", precision).itemsize + \
        planes * struct_dtype("pr_plane", precision).itemsize
    bvh = (triangles + len(scene.objects)) * BVH_BYTES_PER_TRIANGLE
    hits = band_pixels * struct_dtype("pr_hit", precision).itemsize
    texture_bytes = texels + textured * struct_dtype("pr_texcoords", precision).itemsize
    if any(m.texcoords1 is not None for m in meshes):  # a second set beside each of them
        texture_bytes += textured * struct_dtype("pr_texcoords", precision).itemsize
    if any(m.tangents is not None for m in meshes):  # and a tangent frame
        texture_bytes += textured * struct_dtype("pr_tangents", precision).itemsize
    if any(m.colours is not None for m in meshes):  # a colour for every triangle then
        texture_bytes += triangles * struct_dtype("pr_vertex_colours", precision).itemsize
    device = {"scene": tri_bytes + normal_bytes + others + bvh + texture_bytes,
              "band": hits + band_pixels * 4 * real + pass_band}
    host.update(packing=triangles * PACK_SCRATCH_PER_TRIANGLE + device["scene"],
                band=band_pixels * (BAND_HOST_BYTES_PER_PIXEL + 4 * real), image=image)
    return MemoryEstimate(host, device, max(tri_bytes, normal_bytes, bvh, hits))


@dataclass(frozen=True)
class DeviceMemory:
    """What an OpenCL device offers: its global memory, its largest single
    allocation, and whether that memory is the host's (a CPU device)."""

    global_bytes: int
    max_alloc_bytes: int
    unified: bool


def refusal(source: str, est: MemoryEstimate, device: DeviceMemory | None,
            host_available: int | None, limit: int | None) -> str | None:
    """Why `est` cannot run, in one line naming `source`; None when it can."""
    unified = device is None or device.unified
    total = est.host_bytes + (est.device_bytes if unified else 0)
    held = est.host.get("process", 0) + est.host.get("scene", 0)  # spent before the check
    needs = f"{source}: needs {est.describe(unified)}"
    if limit is not None and total > limit:
        return f"{needs}, more than --max-memory {gib(limit)}"
    if host_available is not None and total - held > host_available:
        return f"{needs}; {gib(host_available)} of memory is available"
    if device is not None and not device.unified and est.device_bytes > device.global_bytes:
        return f"{needs}; the device has {gib(device.global_bytes)}"
    if device is not None and est.largest_buffer > device.max_alloc_bytes:
        return (f"{needs}; its largest buffer, {gib(est.largest_buffer)}, is more than the "
                f"device allocates at once ({gib(device.max_alloc_bytes)})")
    return None
