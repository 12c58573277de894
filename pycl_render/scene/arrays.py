"""A static scene's camera and geometry as float64 arrays: the common ground
of the device packing (kernel/packing.py), the BVH boxes and the NumPy
reference."""

from __future__ import annotations

import math

import numpy as np

from ..geometry import unit_vectors
from .model import IDENTITY_UV, Mesh, Scene, Triangle


def camera_basis(scene: Scene) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(eye, forward, right * half width, up * half height) in float64."""
    cam, render = scene.camera, scene.render
    eye = np.asarray(cam.position, dtype=np.float64)
    forward = unit_vectors(np.subtract(cam.look_at, cam.position))
    right = unit_vectors(np.cross(forward, cam.up))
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
            materials.append(obj.face_materials())
            if obj.normals is not None:
                smooth.append(obj.normals)
                index = np.arange(n_smooth, n_smooth + count)
                if obj.flat_faces is not None:
                    index[obj.flat_faces] = -1
                smooth_index.append(index)
                n_smooth += count
            else:
                smooth_index.append(np.full(count, -1))
    if not corners:
        return (np.zeros((0, 3, 3)), np.zeros(0, np.int32), np.zeros(0, np.int64),
                np.zeros((0, 3, 3)))
    return (np.concatenate(corners), np.concatenate(materials).astype(np.int32),
            np.concatenate(smooth_index), np.concatenate(smooth) if smooth else np.zeros((0, 3, 3)))


def scene_colours(scene: Scene) -> np.ndarray | None:
    """(T, 3, 4) the vertex colours of all triangles (scene_triangles'
    order; white where a triangle has none), or None when no mesh has any."""
    if not any(isinstance(o, Mesh) and o.colours is not None for o in scene.objects):
        return None
    parts = []
    for obj in scene.objects:
        if isinstance(obj, Triangle):
            parts.append(np.ones((1, 3, 4)))
        elif isinstance(obj, Mesh):
            parts.append(np.ones((len(obj.corners), 3, 4)) if obj.colours is None else
                         np.asarray(obj.colours, np.float64))
    return np.concatenate(parts)


def primitive_boxes(spheres: list, corners: np.ndarray):
    """Boxes of triangles and of spheres: (tri_lo, tri_hi, sphere_lo, sphere_hi)."""
    centers = np.array([s.center for s in spheres], dtype=np.float64).reshape(-1, 3)
    radii = np.array([s.radius for s in spheres], dtype=np.float64)[:, None]
    return corners.min(axis=1), corners.max(axis=1), centers - radii, centers + radii


def textured_faces(scene: Scene, mesh: Mesh) -> np.ndarray:
    """The faces of `mesh` that are textured: they have texture coordinates
    and their material a texture map (indices, ascending; none in a scene
    without textures)."""
    if mesh.texcoords is None or not scene.textures:
        return np.zeros(0, np.int64)
    textured = np.array([bool(m.maps) for m in scene.materials] + [False])  # [-1]: none
    return np.flatnonzero(textured[mesh.face_materials()])


def second_texcoords(scene: Scene, every_face: bool = False) -> np.ndarray | None:
    """(K, 3, 2) the second texture coordinates (glTF TEXCOORD_1) of the
    faces scene_texcoords packs (every mesh face with coordinates when
    `every_face`, as packing.uv_texcoords packs them), in the same order;
    zeros where a mesh has none; None when no mesh has any."""
    return _per_packed_face(scene, "texcoords1", 2, every_face)


def scene_tangents(scene: Scene, every_face: bool = False) -> np.ndarray | None:
    """(K, 3, 4) the tangent frames (Mesh.tangents) of the faces
    scene_texcoords packs, as second_texcoords; None when no mesh has any
    (no textured face has a normal map)."""
    return _per_packed_face(scene, "tangents", 4, every_face)


def _per_packed_face(scene: Scene, attribute: str, width: int, every_face: bool
                     ) -> np.ndarray | None:
    """(K, 3, width) a per-corner Mesh attribute of the faces whose texture
    coordinates are packed (see second_texcoords), zeros where a mesh has
    none; None when no mesh has it."""
    if not any(isinstance(o, Mesh) and getattr(o, attribute) is not None for o in scene.objects):
        return None
    parts = []
    for obj in scene.objects:
        if not isinstance(obj, Mesh) or obj.texcoords is None or not len(obj.texcoords):
            continue
        faces = np.arange(len(obj.corners)) if every_face else textured_faces(scene, obj)
        values = getattr(obj, attribute)
        parts.append(np.zeros((len(faces), 3, width)) if values is None else
                     np.asarray(values, np.float64)[faces])
    return np.concatenate(parts) if parts else np.zeros((0, 3, width))


def used_maps(scene: Scene) -> tuple[set[str], bool]:
    """The material parameters (model.MAP_SLOTS) a texture gives on some
    textured face, and whether one of those maps moves the coordinates (a
    transform other than the identity): what the kernels compile."""
    slots, moved = set(), False
    faces_by_material = set()
    for obj in scene.objects:
        if isinstance(obj, Mesh):
            faces = textured_faces(scene, obj)
            faces_by_material.update(np.unique(obj.face_materials()[faces]).tolist())
    for index in faces_by_material:
        for slot, texture_map in scene.materials[index].maps:
            slots.add(slot)
            moved |= texture_map.transform != IDENTITY_UV
            if texture_map.uv_set:
                slots.add("uv_set_1")  # not a slot: that a map reads TEXCOORD_1
    return slots, moved


def scene_texcoords(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """The texture coordinates of the triangles (scene_triangles' order)
    whose material has a texture: an index (T,) into (K, 3, 2) corner
    coordinates, -1 for the others."""
    index, coords, count = [], [], 0
    for obj in scene.objects:
        if isinstance(obj, Triangle):
            index.append(np.array([-1]))
        elif isinstance(obj, Mesh):
            faces = np.full(len(obj.corners), -1)
            has = textured_faces(scene, obj)
            if len(has):
                faces[has] = count + np.arange(len(has))
                coords.append(obj.texcoords[has])
                count += len(has)
            index.append(faces)
    return (np.concatenate(index) if index else np.zeros(0, np.int64),
            np.concatenate(coords) if coords else np.zeros((0, 3, 2)))
