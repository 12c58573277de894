"""A static scene -> the arrays the kernels read (layout.py's dtypes), and
the cache of BVHs that packing builds."""

from __future__ import annotations

import dataclasses
import hashlib
import math
import threading
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from .. import constants
from ..constants import LIGHT_KINDS
from ..errors import UserError
from ..geometry import unit_vectors
from ..meshes.textures import SRGB_TO_LINEAR
from ..scene.arrays import (
    camera_basis,
    primitive_boxes,
    scene_colours,
    scene_tangents,
    scene_texcoords,
    scene_triangles,
    second_texcoords,
)
from ..scene.model import CHANNELS, MAP_SLOTS, Mesh, Plane, Scene, Sphere, TextureMap, Triangle
from . import bvh
from .layout import STRUCTS, int_bits, real_dtype, struct_dtype, w_ints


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
    bvh_nodes: np.ndarray  # the nodes of `layout` (bvh.NODE_STRUCTS)
    bvh_items: np.ndarray  # int32 sphere ids of the sphere leaves
    accel_s: float = 0.0   # BVH build time spent in this packing (0 for a reused tree)
    bvh: bvh.BVH | None = None
    texcoords: np.ndarray = None  # pr_texcoords of the textured triangles
    texcoords1: np.ndarray = None  # their second set (TEXCOORD_1; uv2.zw unused), or one entry
    tangents: np.ndarray = None   # their pr_tangents (normal maps), or one entry
    textures: np.ndarray = None   # pr_texture per texture
    texmaps: np.ndarray = None    # pr_texmap per map of a material (materials index them)
    vertex_colours: np.ndarray = None  # pr_vertex_colours per triangle (as `triangles`)
    texels: np.ndarray = None     # (N, 4) uint8: every texture's sRGB texels
    srgb: np.ndarray = None       # 256 reals: 8-bit sRGB -> linear (textures.SRGB_TO_LINEAR)
    layout: str = "wide"          # the tree bvh_nodes holds (bvh.LAYOUTS)
    _object_ids: np.ndarray | None = dataclasses.field(default=None, repr=False)

    def kernel_arrays(self) -> list[tuple[str, np.ndarray]]:
        """(name, array) in the order of the kernels' scene parameters
        (PR_SCENE_PARAMS in kernels/render.cl)."""
        return [(name, getattr(self, name)) for name in KERNEL_ARRAYS]

    def triangle_bytes(self) -> int:
        """Device bytes of the triangles and the BVH (the intersection data;
        vertex normals, shading data, are `normal_bytes`)."""
        n = len(self.triangle_order)
        return self.triangles.itemsize * n + (self.bvh.nbytes(self.layout)
                                              if self.bvh is not None else 0)

    def normal_bytes(self) -> int:
        n = len(self.triangle_order)
        smooth = w_ints(np.ascontiguousarray(self.triangles["v1"][:n, 3])) >= 0
        return self.vertex_normals.itemsize * int(smooth.sum())

    def object_ids(self, scene: Scene) -> np.ndarray:
        """(kernel primitives + 1, 2) int32: the (object, face) of each kernel
        primitive id (object_table, through the BVH's triangle order), then
        (-1, -1), which a miss's id -1 picks. Made once per packing."""
        if self._object_ids is None:
            n = int(self.frame["n_spheres"][0] + self.frame["n_planes"][0]) + \
                len(self.triangle_order)
            table = object_table(scene)
            self._object_ids = np.concatenate([table[self.scene_prims(np.arange(n))],
                                               [[-1, -1]]]).astype(np.int32)
        return self._object_ids

    def scene_prims(self, prims: np.ndarray) -> np.ndarray:
        """Kernel primitive ids (triangles in leaf order) -> the scene's numbering:
        spheres, planes, then triangles in scene order; -1 stays -1."""
        first = int(self.frame["n_spheres"][0] + self.frame["n_planes"][0])
        out = np.array(prims, np.int64)
        tri = out >= first
        out[tri] = first + self.triangle_order[out[tri] - first]
        return out


class BvhCache:
    """The trees of the last `capacity` geometries, keyed by a hash of every
    primitive box and by the build parameters, so repeated renders and
    animation frames that move nothing reuse theirs (marked `reused`;
    `build_s` stays the time it took to build). Safe to share between
    threads; each tree costs about 10 bytes per primitive beside the
    scene's own arrays."""

    def __init__(self, capacity: int = 4):
        if capacity < 0:
            raise ValueError(f"capacity must be >= 0, got {capacity}")
        self.capacity = capacity
        self._trees: OrderedDict[tuple, bvh.BVH] = OrderedDict()
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return len(self._trees)

    def clear(self) -> None:
        with self._lock:
            self._trees.clear()

    def tree(self, spheres: list, corners: np.ndarray, params: bvh.BvhParams) -> bvh.BVH:
        """The BVH over `spheres` and triangle `corners`, built or found."""
        boxes = primitive_boxes(spheres, corners)
        digest = hashlib.blake2b(digest_size=16)
        for box in boxes:
            digest.update(f"{box.shape}".encode())
            digest.update(np.ascontiguousarray(box).tobytes())
        key = (digest.digest(), params)
        with self._lock:
            if key in self._trees:
                self._trees.move_to_end(key)
                return dataclasses.replace(self._trees[key], reused=True)
        tree = bvh.build(*boxes, params=params)  # outside the lock: other threads go on
        with self._lock:
            self._trees[key] = tree
            while len(self._trees) > self.capacity:
                self._trees.popitem(last=False)
        return tree


def _vec4(values, w: float = 0.0) -> list[float]:
    return [float(values[0]), float(values[1]), float(values[2]), w]


# The kernels' scene parameters, in order (PR_SCENE_PARAMS in kernels/render.cl).
KERNEL_ARRAYS = ("frame", "spheres", "planes", "triangles", "vertex_normals", "vertex_colours",
                 "materials", "lights", "bvh_nodes", "bvh_items", "texcoords", "texcoords1",
                 "tangents", "textures", "texmaps", "texels", "srgb")
# The kernel arrays that only the objects decide.
# Textures count as geometry: Scene.geometry_fingerprint covers them.
GEOMETRY_BUFFERS = ("spheres", "planes", "triangles", "vertex_normals", "vertex_colours",
                    "bvh_nodes", "bvh_items", "texcoords", "texcoords1", "tangents", "textures",
                    "texels", "srgb")


def pack_scene(scene: Scene, precision: str, bvh_params: bvh.BvhParams | None = None,
               cache: BvhCache | None = None, geometry: PackedScene | None = None,
               layout: str = "wide", uv_pass: bool = False) -> PackedScene:
    """Scene (one frame) -> arrays of layout's dtypes in `precision`; with
    `bvh_params`, the BVH over its spheres and triangles too (from `cache`
    when it has the tree; the triangles then in the order the tree's leaves
    hold them), in the tree `layout` the build reads (bvh.LAYOUTS,
    Features.tree_layout); `uv_pass`: every mesh face's texture coordinates
    packed, textured or not (uv_texcoords). `geometry`: an earlier
    packing of the same objects (equal geometry_fingerprint, precision, BVH
    parameters, path and uv_pass), whose geometry arrays are taken as they
    are; only the frame, materials and lights are packed anew. A binary
    tree deeper than the rays path's walk follows is a UserError (never a
    silent wrong answer; see kernels/bvh_ray.cl)."""
    dt = {name: struct_dtype(name, precision) for name in STRUCTS}

    materials, texmaps = _materials(scene, dt)
    if geometry is not None:
        return dataclasses.replace(geometry, materials=materials, texmaps=texmaps, accel_s=0.0,
                                   **_lights_and_frame(scene, dt, geometry))

    spheres = [o for o in scene.objects if isinstance(o, Sphere)]
    planes = [o for o in scene.objects if isinstance(o, Plane)]
    corners, tri_material, smooth_index, smooth_normals = scene_triangles(scene)
    tex_index, texcoords, shifts = (uv_texcoords(scene) if uv_pass else
                                    (*scene_texcoords(scene), None))
    texcoords1 = second_texcoords(scene, every_face=uv_pass)
    tangents = scene_tangents(scene, every_face=uv_pass)

    sphere_arr = np.zeros(max(len(spheres), 1), dt["pr_sphere"])
    for i, s in enumerate(spheres):
        sphere_arr[i] = (_vec4(s.center, s.radius), s.material)

    plane_arr = np.zeros(max(len(planes), 1), dt["pr_plane"])
    for i, p in enumerate(planes):
        plane_arr[i] = (_vec4(p.point), _vec4(unit_vectors(p.normal)), p.material)

    tree, accel_s = None, 0.0
    binary = layout == "binary"
    # no tree, or an empty one: a root of empty slots
    nodes = np.zeros(1, dt[bvh.NODE_STRUCTS[layout]])
    items = np.full(4, -1, np.int32)
    if bvh_params is not None and len(spheres) + len(corners):
        if cache is not None:
            tree = cache.tree(spheres, corners, bvh_params)
        else:
            tree = bvh.build(*primitive_boxes(spheres, corners), params=bvh_params)
        if binary and tree.ray_levels_need > constants.RAY_LEVELS:
            raise UserError(f"{scene.source}: its BVH is {tree.depth} levels deep, more than "
                            f"the {constants.RAY_LEVELS} levels of inner nodes the rays path's "
                            "walk keeps track of; render it with --kernels packets or "
                            "--ray-bvh wide8")
        nodes, items = tree.layout_nodes(layout), tree.sphere_items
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
        tri_arr["v2"][: len(order), 3] = int_bits(tex_index[order], precision)

    normals_arr = np.zeros(max(len(smooth_normals), 1), dt["pr_vertex_normals"])
    for k, field in enumerate(("n0", "n1", "n2")):
        normals_arr[field][: len(smooth_normals), :3] = smooth_normals[:, k]

    colours = scene_colours(scene)
    colours_arr = np.ones(max(len(order), 1) if colours is not None else 1,
                          dt["pr_vertex_colours"])
    if colours is not None and len(order):
        for k, field in enumerate(("c0", "c1", "c2")):
            colours_arr[field][: len(order)] = colours[order, k]
    packed = PackedScene(None, materials, sphere_arr, plane_arr, tri_arr, order, normals_arr,
                         None, nodes, items, accel_s, tree,
                         **_texture_arrays(scene, texcoords, shifts, texcoords1, tangents, dt,
                                            precision),
                         texmaps=texmaps, vertex_colours=colours_arr, layout=layout)
    return dataclasses.replace(packed, **_lights_and_frame(scene, dt, packed))


def _materials(scene: Scene, dt: dict) -> tuple[np.ndarray, np.ndarray]:
    """The pr_material table, and the pr_texmap table its maps index."""
    materials = np.zeros(max(len(scene.materials), 1), dt["pr_material"])
    maps: list[TextureMap] = []
    for i, m in enumerate(scene.materials):
        index = dict.fromkeys(MAP_SLOTS, -1)
        for slot, texture_map in m.maps:
            index[slot] = len(maps)
            maps.append(texture_map)
        materials[i] = (_vec4(m.diffuse), _vec4(m.ambient), _vec4(m.specular),
                        _vec4(m.emission, m.shininess),
                        -1.0 if m.roughness is None else m.roughness,
                        *(index[slot] for slot in MAP_SLOTS), m.alpha, m.alpha_cutoff)
    texmaps = np.zeros(max(len(maps), 1), dt["pr_texmap"])
    for i, texture_map in enumerate(maps):
        a, b, c, d, e, f = texture_map.transform
        texmaps[i] = ([a, b, c, texture_map.scale], [d, e, f, 0.0], texture_map.texture,
                      CHANNELS[texture_map.channel], texture_map.uv_set)
    return materials, texmaps


def _texture_arrays(scene: Scene, texcoords: np.ndarray, shifts: np.ndarray | None,
                    texcoords1: np.ndarray | None, tangents: np.ndarray | None, dt: dict,
                    precision: str) -> dict:
    """The textured triangles' coordinates (and their tangent frames) and
    every texture's texels; with the uv pass, each face's shift
    (Mesh.texcoord_shift) in uv2.zw."""
    coords = np.zeros(max(len(texcoords), 1), dt["pr_texcoords"])
    if len(texcoords):
        coords["uv01"][: len(texcoords)] = texcoords[:, :2].reshape(-1, 4)
        coords["uv2"][: len(texcoords), :2] = texcoords[:, 2]
        if shifts is not None:
            coords["uv2"][: len(texcoords), 2:] = shifts
    second = np.zeros(max(len(texcoords1) if texcoords1 is not None else 0, 1), dt["pr_texcoords"])
    if texcoords1 is not None and len(texcoords1):
        second["uv01"][: len(texcoords1)] = texcoords1[:, :2].reshape(-1, 4)
        second["uv2"][: len(texcoords1), :2] = texcoords1[:, 2]
    frames = np.zeros(max(len(tangents) if tangents is not None else 0, 1), dt["pr_tangents"])
    if tangents is not None and len(tangents):
        for k, name in enumerate(("t0", "t1", "t2")):
            frames[name][: len(tangents)] = tangents[:, k]
    table = np.zeros(max(len(scene.textures), 1), dt["pr_texture"])
    offset = 0
    for i, t in enumerate(scene.textures):
        table[i] = (offset, t.width, t.height, 0)
        offset += t.width * t.height
    texels = (np.concatenate([t.texels.reshape(-1, 4) for t in scene.textures])
              if scene.textures else np.zeros((1, 4), np.uint8))
    return {"texcoords": coords, "texcoords1": second, "tangents": frames, "textures": table,
            "texels": texels,
            "srgb": SRGB_TO_LINEAR.astype(real_dtype(precision))}


def _lights_and_frame(scene: Scene, dt: dict, geometry: PackedScene) -> dict[str, np.ndarray]:
    """The lights and the frame (camera, counts) of `scene`, whose objects
    `geometry` packed."""
    light_arr = np.zeros(max(len(scene.lights), 1), dt["pr_light"])
    for i, light in enumerate(scene.lights):
        direction = unit_vectors(light.direction) if light.direction is not None else np.zeros(3)
        cos_cutoff = math.cos(math.radians(light.cutoff)) if light.cutoff is not None else -1.0
        light_arr[i] = (_vec4(light.position or (0, 0, 0)), _vec4(direction),
                        _vec4(light.intensity), _vec4(light.attenuation),
                        [cos_cutoff, light.falloff, 0.0, 0.0], LIGHT_KINDS[light.kind])
    n_spheres = sum(isinstance(o, Sphere) for o in scene.objects)
    n_planes = sum(isinstance(o, Plane) for o in scene.objects)
    eye, forward, right, up = camera_basis(scene)
    coloured = any(isinstance(o, Mesh) and o.colours is not None for o in scene.objects)
    frame = np.zeros(1, dt["pr_frame"])
    frame[0] = (_vec4(eye), _vec4(forward), _vec4(right), _vec4(up),
                _vec4(scene.render.background), _vec4(scene.ambient), scene.render.width,
                scene.render.height, n_spheres, n_planes, len(geometry.triangle_order),
                len(scene.lights), scene.render.samples_per_axis,
                len(geometry.triangle_order) if coloured else 0,
                len(geometry.texcoords) if any(isinstance(o, Mesh) and o.texcoords1 is not None
                                              for o in scene.objects) else 0,
                len(geometry.texcoords) if any(isinstance(o, Mesh) and o.tangents is not None
                                              for o in scene.objects) else 0)
    return {"lights": light_arr, "frame": frame}


def object_table(scene) -> np.ndarray:
    """(primitives, 2) int32: each primitive's (index into scene.objects, face
    index within a mesh, else 0), primitives numbered as the kernels' prim
    ids before the BVH's order: spheres, planes, then every triangle (single
    triangles and meshes' faces) in object order."""
    def rows(kind) -> list[np.ndarray]:
        return [np.array([[i, 0]]) for i, o in enumerate(scene.objects) if isinstance(o, kind)]

    triangles = []
    for i, obj in enumerate(scene.objects):
        if isinstance(obj, Triangle):
            triangles.append(np.array([[i, 0]]))
        elif isinstance(obj, Mesh):
            faces = np.arange(len(obj.corners))
            triangles.append(np.stack([np.full_like(faces, i), faces], axis=1))
    parts = rows(Sphere) + rows(Plane) + triangles
    return (np.concatenate(parts).astype(np.int32) if parts else np.zeros((0, 2), np.int32))


def uv_texcoords(scene) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """As scene_texcoords, for the uv pass: every mesh face with
    texture coordinates gets its own, textured or not (a face the file gave
    none holds 0), and (K, 2) the whole numbers that make them the file's."""
    index, coords, shifts, count = [], [], [], 0
    for obj in scene.objects:
        if isinstance(obj, Triangle):
            index.append(np.array([-1]))
        elif isinstance(obj, Mesh):
            faces = np.full(len(obj.corners), -1)
            if obj.texcoords is not None and len(obj.texcoords):
                faces = count + np.arange(len(obj.corners))
                coords.append(np.asarray(obj.texcoords, np.float64))
                shifts.append(np.zeros((len(obj.corners), 2)) if obj.texcoord_shift is None
                              else np.asarray(obj.texcoord_shift, np.float64))
                count += len(obj.corners)
            index.append(faces)
    return (np.concatenate(index) if index else np.zeros(0, np.int64),
            np.concatenate(coords) if coords else np.zeros((0, 3, 2)),
            np.concatenate(shifts) if shifts else np.zeros((0, 2)))
