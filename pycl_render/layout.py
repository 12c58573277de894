"""NumPy dtypes mirroring kernels/common.h, and Scene -> device arrays.

The field lists below are the single Python statement of the C structs; the
offsets follow C's rules (each field aligned to its own size, the struct padded
to its largest alignment), where a 4-vector of `real` aligns to 4 * sizeof(real)
in OpenCL C. tests/test_layout.py proves this on the device with probe.cl.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from dataclasses import dataclass

import numpy as np

from .scene import Mesh, Plane, Scene, Sphere, Triangle

# (name, kind) in C declaration order; kind "real4", "real", "int", or
# "float8" / "int8" (fp32 in every precision).
STRUCTS: dict[str, list[tuple[str, str]]] = {
    "pr_material": [("diffuse", "real4"), ("ambient", "real4"), ("specular", "real4"),
                    ("emission_shininess", "real4")],
    "pr_sphere": [("center_radius", "real4"), ("material", "int")],
    "pr_plane": [("point", "real4"), ("normal", "real4"), ("material", "int")],
    # w of v0: material index, w of v1: vertex-normal index (-1 flat), as bits
    "pr_triangle": [("v0", "real4"), ("v1", "real4"), ("v2", "real4")],
    "pr_node8": [(f"{end}_{axis}", "float8") for axis in "xyz" for end in ("lo", "hi")] +
                [("child", "int8")],
    "pr_vertex_normals": [("n0", "real4"), ("n1", "real4"), ("n2", "real4")],
    "pr_light": [("position", "real4"), ("direction", "real4"), ("intensity", "real4"),
                 ("attenuation", "real4"), ("spot", "real4"), ("kind", "int")],
    "pr_frame": [("eye", "real4"), ("forward", "real4"), ("right", "real4"), ("up", "real4"),
                 ("background", "real4"), ("ambient", "real4"), ("width", "int"), ("height", "int"), ("n_spheres", "int"), ("n_planes", "int"),
                 ("n_triangles", "int"), ("n_lights", "int")],
    "pr_hit": [("t", "real"), ("u", "real"), ("v", "real"), ("prim", "int")],
}

LIGHT_KIND = {"point": 0, "spot": 1, "directional": 2}


def real_dtype(precision: str) -> np.dtype:
    return np.dtype(np.float64 if precision == "fp64" else np.float32)


def int_bits(values: np.ndarray, precision: str) -> np.ndarray:
    """Integers as the reals with their bit pattern (as_int / as_long in C)."""
    if precision == "fp64":
        return np.asarray(values, np.int64).view(np.float64)
    return np.asarray(values, np.int32).view(np.float32)


def w_ints(values: np.ndarray) -> np.ndarray:
    """The integers stored by `int_bits`."""
    return values.view(np.int64 if values.dtype == np.float64 else np.int32)


def struct_dtype(name: str, precision: str) -> np.dtype:
    """The NumPy dtype of C struct `name` for `precision` ("fp32" | "fp64")."""
    real = real_dtype(precision)
    names, formats, offsets = [], [], []
    offset = 0
    max_align = 1
    for field, kind in STRUCTS[name]:
        if kind == "real4":
            fmt, size = (real, (4,)), 4 * real.itemsize
        elif kind == "real":
            fmt, size = real, real.itemsize
        elif kind == "int8":
            fmt, size = (np.int32, (8,)), 32
        elif kind == "float8":
            fmt, size = (np.float32, (8,)), 32
        else:
            fmt, size = np.int32, 4
        align = size  # power-of-two sized, so its own alignment
        offset = (offset + align - 1) // align * align
        names.append(field)
        formats.append(fmt)
        offsets.append(offset)
        offset += size
        max_align = max(max_align, align)
    itemsize = (offset + max_align - 1) // max_align * max_align
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": itemsize})


# --------------------------------------------------------------------------
# Packing a (static) scene


@dataclass
class PackedScene:
    """Everything the kernels read, as arrays ready to upload."""

    frame: np.ndarray  # one pr_frame
    materials: np.ndarray
    spheres: np.ndarray
    planes: np.ndarray
    triangles: np.ndarray       # in the BVH's leaf order when there is one
    triangle_order: np.ndarray  # scene triangle index of each entry of `triangles`
    vertex_normals: np.ndarray
    lights: np.ndarray
    bvh_nodes: np.ndarray  # pr_node8 (see bvh.py)
    bvh_items: np.ndarray  # int32 sphere ids of the sphere leaves
    accel_s: float = 0.0   # BVH build time spent in this packing (0 for a reused tree)
    bvh: object = None     # the bvh.BVH, when there is one

    def triangle_bytes(self) -> int:
        """Device bytes of the triangles and the BVH (the intersection data;
        vertex normals, shading data, are `normal_bytes`)."""
        n = len(self.triangle_order)
        return self.triangles.itemsize * n + (self.bvh.nbytes() if self.bvh is not None else 0)

    def normal_bytes(self) -> int:
        n = len(self.triangle_order)
        smooth = w_ints(np.ascontiguousarray(self.triangles["v1"][:n, 3])) >= 0
        return self.vertex_normals.itemsize * int(smooth.sum())

    def scene_prims(self, prims: np.ndarray) -> np.ndarray:
        """Kernel primitive ids (triangles in leaf order) -> the scene's numbering:
        spheres, planes, then triangles in scene order; -1 stays -1."""
        first = int(self.frame["n_spheres"][0] + self.frame["n_planes"][0])
        out = np.array(prims, np.int64)
        tri = out >= first
        out[tri] = first + self.triangle_order[out[tri] - first]
        return out


def _vec4(values, w: float = 0.0) -> list[float]:
    return [float(values[0]), float(values[1]), float(values[2]), w]


def _normalize(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def camera_basis(scene: Scene) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(eye, forward, right * half width, up * half height) in float64."""
    cam, render = scene.camera, scene.render
    eye = np.asarray(cam.position, dtype=np.float64)
    forward = _normalize(np.subtract(cam.look_at, cam.position))
    right = _normalize(np.cross(forward, cam.up))
    up = np.cross(right, forward)
    half_h = math.tan(math.radians(cam.fov) / 2.0)
    half_w = half_h * render.width / render.height
    return eye, forward, right * half_w, up * half_h


def scene_triangles(scene: Scene) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """All triangles, single and mesh, in float64.

    Returns corners (T,3,3), material (T,), smooth index (T,) into the vertex
    normals (S,3,3) of smooth mesh faces, -1 for flat ones, and those normals.
    """
    corners, materials, smooth_index, smooth = [], [], [], []
    n_smooth = 0
    for obj in scene.objects:
        if isinstance(obj, Triangle):
            corners.append(np.asarray(obj.vertices, dtype=np.float64)[None])
            materials.append(np.array([obj.material]))
            smooth_index.append(np.array([-1]))
        elif isinstance(obj, Mesh):
            count = len(obj.corners)
            corners.append(obj.corners)
            materials.append(np.full(count, obj.material))
            if obj.normals is not None:
                smooth.append(obj.normals)
                smooth_index.append(np.arange(n_smooth, n_smooth + count))
                n_smooth += count
            else:
                smooth_index.append(np.full(count, -1))
    if not corners:
        return np.zeros((0, 3, 3)), np.zeros(0, np.int32), np.zeros(0, np.int64), np.zeros((0, 3, 3))
    return (np.concatenate(corners), np.concatenate(materials).astype(np.int32),
            np.concatenate(smooth_index), np.concatenate(smooth) if smooth else np.zeros((0, 3, 3)))


_bvh_cache: dict[bytes, object] = {}


def primitive_boxes(spheres: list, corners: np.ndarray):
    """Boxes of triangles and of spheres: (tri_lo, tri_hi, sphere_lo, sphere_hi)."""
    centers = np.array([s.center for s in spheres], dtype=np.float64).reshape(-1, 3)
    radii = np.array([s.radius for s in spheres], dtype=np.float64)[:, None]
    return corners.min(axis=1), corners.max(axis=1), centers - radii, centers + radii


def scene_bvh(spheres: list, corners: np.ndarray):
    """The BVH over spheres and triangles.

    Trees are kept for the last few geometries (keyed by a hash of every
    box), so repeated renders and animation frames that move nothing reuse
    theirs (marked `reused`; `build_s` stays the time it took to build).
    """
    from .bvh import build

    boxes = primitive_boxes(spheres, corners)
    key = hashlib.blake2b(b"".join(b.tobytes() + bytes(str(b.shape), "ascii") for b in boxes),
                          digest_size=16).digest()
    if key in _bvh_cache:
        return dataclasses.replace(_bvh_cache[key], reused=True)
    tree = build(*boxes)
    if len(_bvh_cache) >= 4:
        _bvh_cache.pop(next(iter(_bvh_cache)))
    _bvh_cache[key] = tree
    return tree


def pack_scene(scene: Scene, precision: str, with_bvh: bool = False) -> PackedScene:
    """Scene (one frame) -> arrays of the dtypes above, in `precision`, and
    the BVH over its spheres and triangles when `with_bvh` (the triangles
    then in the order the tree's leaves hold them)."""
    dt = {name: struct_dtype(name, precision) for name in STRUCTS}

    materials = np.zeros(max(len(scene.materials), 1), dt["pr_material"])
    for i, m in enumerate(scene.materials):
        materials[i] = (_vec4(m.diffuse), _vec4(m.ambient), _vec4(m.specular),
                        _vec4(m.emission, m.shininess))

    spheres = [o for o in scene.objects if isinstance(o, Sphere)]
    planes = [o for o in scene.objects if isinstance(o, Plane)]
    corners, tri_material, smooth_index, smooth_normals = scene_triangles(scene)

    sphere_arr = np.zeros(max(len(spheres), 1), dt["pr_sphere"])
    for i, s in enumerate(spheres):
        sphere_arr[i] = (_vec4(s.center, s.radius), s.material)

    plane_arr = np.zeros(max(len(planes), 1), dt["pr_plane"])
    for i, p in enumerate(planes):
        plane_arr[i] = (_vec4(p.point), _vec4(_normalize(p.normal)), p.material)

    tree, accel_s = None, 0.0
    nodes = np.zeros(1, dt["pr_node8"])  # no tree, or an empty one: a root of empty slots
    items = np.full(4, -1, np.int32)
    if with_bvh and len(spheres) + len(corners):
        tree = scene_bvh(spheres, corners)
        nodes, items = tree.nodes, tree.sphere_items
        accel_s = 0.0 if tree.reused else tree.build_s
        order = tree.triangle_order
    else:
        order = np.arange(len(corners))
    tri_arr = np.zeros(max(len(order), 1), dt["pr_triangle"])
    if len(order):
        for k, field in enumerate(("v0", "v1", "v2")):
            tri_arr[field][: len(order), :3] = corners[order, k]
        tri_arr["v0"][: len(order), 3] = int_bits(tri_material[order], precision)
        tri_arr["v1"][: len(order), 3] = int_bits(smooth_index[order], precision)

    normals_arr = np.zeros(max(len(smooth_normals), 1), dt["pr_vertex_normals"])
    for k, field in enumerate(("n0", "n1", "n2")):
        normals_arr[field][: len(smooth_normals), :3] = smooth_normals[:, k]

    light_arr = np.zeros(max(len(scene.lights), 1), dt["pr_light"])
    for i, light in enumerate(scene.lights):
        direction = _normalize(light.direction) if light.direction is not None else np.zeros(3)
        cos_cutoff = math.cos(math.radians(light.cutoff)) if light.cutoff is not None else -1.0
        light_arr[i] = (_vec4(light.position or (0, 0, 0)), _vec4(direction),
                        _vec4(light.intensity), _vec4(light.attenuation),
                        [cos_cutoff, light.falloff, 0.0, 0.0], LIGHT_KIND[light.kind])

    eye, forward, right, up = camera_basis(scene)
    frame = np.zeros(1, dt["pr_frame"])
    frame[0] = (_vec4(eye), _vec4(forward), _vec4(right), _vec4(up),
                _vec4(scene.render.background), _vec4(scene.ambient), scene.render.width, scene.render.height,
                len(spheres), len(planes), len(order), len(scene.lights))
    return PackedScene(frame, materials, sphere_arr, plane_arr, tri_arr, order, normals_arr, light_arr,
                       nodes, items, accel_s, tree)
