"""Mesh files -> world-space triangles, with their shading normals, texture
coordinates and per-face material names. The file's extension picks its
reader (formats.py: OBJ, PLY, STL, glTF); each gives MeshArrays, so
everything below applies to them all.

Shading normals (the mesh's `smooth` key, docs/scene-format.md):
- unset: per face, the file's `vn` where the face has one on every corner,
  else flat;
- false: flat;
- true: the file's `vn`, or area-weighted vertex normals where a corner has
  none;
- a number ANGLE in degrees: area-weighted normals computed for every
  corner (the file's `vn` ignored), a corner averaging only the faces
  around its vertex whose normals lie within ANGLE of its own face's, so
  edges sharper than ANGLE stay sharp.
Computed normals honour the file's `s` smoothing groups when it has any:
faces share normals only within one group, and `s off` faces are flat.

Texture coordinates are reduced per face by whole numbers (the texture
wraps, so the colour is the same) so that a file's vt of 1e6 reach the fp32
kernels as small numbers.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..geometry import (
    edges_and_normals,
    is_degenerate,
    length2,
    transform_matrix,
    unit_normals,
    unit_vectors,
)
from ..resources import available_host_bytes, gib
from ..text import display
from .arrays import PEAK_BYTES_PER_TRIANGLE, MeshArrays, MeshError
from .formats import parse_mesh
from .tangents import world_tangents

# Corner pairs compared at once by the crease-angle normals (bounds memory).
_PAIR_BATCH = 1 << 22
# A vertex with this many corners or more is compared as one matrix product
# (far cheaper a pair than the gathers of the batched pairs, which suit the
# many vertices of ordinary valence; docs/performance.md, "Constants and
# their figures").
_MATRIX_VALENCE = 48
# A vertex shared by more faces than this (a fan of a million, in a hostile
# file) is not compared pair by pair, which would take their count squared:
# its corners take the area-weighted sum of all its faces.
CREASE_MAX_VALENCE = 1024
# The crease test's pairs in all: this many per corner (a closed mesh of
# valence 6 needs 6), so that many vertices each just under the valence
# cap cannot square the work either. Vertices past it, the most crowded
# first, take the plain area-weighted sum too (a warning counts them).
CREASE_PAIRS_PER_CORNER = 64
CREASE_MIN_PAIRS = 1 << 20


@dataclass
class PlacedMesh:
    """A mesh file's triangles placed in the world, as a scene's mesh object renders them."""

    corners: np.ndarray                # (T, 3, 3) float64, world space
    normals: np.ndarray | None         # (T, 3, 3) unit shading normals, None: flat
    texcoords: np.ndarray | None       # (T, 3, 2) per corner, None: the file has none
    face_material: np.ndarray | None   # (T,) index into file.material_names, -1 without
    dropped: int                       # degenerate faces left out
    file: MeshArrays                   # what the file said (names, mtllib lines, materials)
    shading: str                       # "flat", "file", "computed" or "crease"
    warnings: tuple[str, ...] = ()     # for the scene to show after the file's name
    texcoord_shift: np.ndarray | None = None  # (T, 2): each face's texcoords + it = the file's
    colours: np.ndarray | None = None  # (T, 3, 4) linear RGBA per corner (white without)
    texcoords1: np.ndarray | None = None  # (T, 3, 2) the second set (glTF TEXCOORD_1), unmoved
    # (T,) bool: faces shaded flat although the mesh has normals (`smooth`
    # unset, and some of their corners without a file normal); None: none
    flat: np.ndarray | None = None
    # (T, 3, 4) the file's tangents (glTF TANGENT) in world space, zeros
    # where a corner has none; None: the file has none
    tangents: np.ndarray | None = None


def load_mesh(path: Path, transform, smooth: bool | float | None = None,
              data: bytes | None = None, read_sibling=None) -> PlacedMesh:
    """The mesh of the file at `path` (its extension picks the format), or
    of its bytes `data` (already read by the scene's files.ReadPolicy),
    placed by `transform`; `smooth` as the module says. `read_sibling`
    reads the files a glTF names (formats.parse_mesh); without it a
    glTF's external buffers and images cannot be read."""
    return place_mesh(read_mesh(path, data, read_sibling), display(path.name), transform, smooth)


def read_mesh(path: Path, data: bytes | None = None, read_sibling=None) -> MeshArrays:
    """The parsed file (as load_mesh reads it), its triangles checked
    against the memory their loading takes. A scene parses each file once
    however many objects place it (scene/mesh_files.py)."""
    if data is None:
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            raise MeshError(f"{display(path)}: no such file") from None
        except OSError as exc:
            raise MeshError(f"{display(path)}: cannot read: {exc.strerror}") from None
    name = display(path.name)
    try:
        parsed = parse_mesh(data, name, read_sibling)
        _check_memory(parsed, name)
    except MemoryError:  # an address-space limit the OS's figures do not show
        raise MeshError(f"{name}: not enough memory to read it") from None
    return parsed


def file_warnings(parsed: MeshArrays, name: str) -> tuple[str, ...]:
    """What the file's reader said, and what it had that is not rendered as
    written, each without the file's name (the scene puts it in front)."""
    return tuple(w.removeprefix(f"{name}: ") for w in parsed.warnings) + _file_warnings(parsed)


def place_mesh(parsed: MeshArrays, name: str, transform, smooth: bool | float | None = None
               ) -> PlacedMesh:
    """The parsed file `name` placed by `transform`, shaded as `smooth`
    says; its warnings are the file's (file_warnings) and the placing's."""
    try:
        mesh = _build(parsed, name, transform, smooth)
    except MemoryError:
        raise MeshError(f"{name}: not enough memory to read it") from None
    return dataclasses.replace(mesh, warnings=file_warnings(parsed, name) + mesh.warnings)


def placed_bytes(parsed: MeshArrays, smooth) -> int:
    """What one placement of `parsed` holds once loaded (world corners, and
    the shading normals, texture coordinates, colours and per-face tables
    it has), for the scene's memory check before any is placed."""
    per_face = 72 + 16  # corners, material and flags
    if smooth is not False and (len(parsed.normals) or smooth is not None):
        per_face += 72
    if len(parsed.texcoords):
        per_face += 48 + 16
    if parsed.colours is not None:
        per_face += 96
    return per_face * len(parsed.faces)


def _check_memory(parsed: MeshArrays, name: str) -> None:
    need = len(parsed.faces) * PEAK_BYTES_PER_TRIANGLE
    available = available_host_bytes()
    if available is not None and need > available:
        raise MeshError(f"{name}: its {len(parsed.faces):,} triangles need about {gib(need)}, "
                       f"more than the {gib(available)} of memory available")


def _file_warnings(parsed: MeshArrays) -> tuple[str, ...]:
    """What the file had that is not rendered as written, each kind counted in one line."""
    out = []
    if parsed.dropped:
        counts = " and ".join(f"{count:,} {kind}" for kind, (count, _) in parsed.dropped.items())
        first = min(line for _, line in parsed.dropped.values())
        out.append(f"line {first}: {counts} indices out of range (the first on this line) "
                   "dropped: those face corners have no vt or vn")
    if parsed.subdivision_tags:
        out.append(f"{parsed.subdivision_tags:,} subdivision tags (t) ignored: the polygons "
                   "render as they are")
    return tuple(out)


def _build(parsed: MeshArrays, name: str, transform, smooth) -> PlacedMesh:
    world_from_object = transform_matrix(transform)
    positions = parsed.positions
    if not np.array_equal(world_from_object, np.eye(4)):
        positions = positions @ world_from_object[:3, :3].T + world_from_object[:3, 3]
    faces, face_normals = parsed.faces, parsed.face_normals
    corners = positions[faces]  # (T, 3, 3)
    e1, e2, cross = edges_and_normals(corners)
    keep = ~is_degenerate(e1, e2, cross)  # dropped, and counted in a warning
    dropped = int(np.count_nonzero(~keep))
    face_texcoords, face_material, groups = (parsed.face_texcoords, parsed.face_material,
                                             parsed.face_smoothing)
    if dropped:
        faces, face_normals, face_texcoords, face_material, groups, corners, cross, e1, e2 = (
            a[keep] for a in (faces, face_normals, face_texcoords, face_material, groups,
                              corners, cross, e1, e2))
    if len(faces) == 0:
        raise MeshError(f"{name}: no usable triangles")
    texcoords, shift = _face_texcoords(parsed.texcoords, face_texcoords)
    materials = face_material if parsed.material_names else None
    mesh = _shaded(parsed, smooth, world_from_object, faces, face_normals, groups, corners,
                   cross, e1, e2, texcoords, shift, materials, dropped)
    def per_corner(values, indices, missing: float) -> np.ndarray:
        """(T, 3, k) a per-vertex attribute at the kept faces' corners,
        `missing` where a corner has none."""
        indices = indices[keep] if dropped else indices
        return np.where((indices >= 0)[..., None], values[np.maximum(indices, 0)], missing)

    if parsed.colours is not None:
        mesh.colours = per_corner(parsed.colours, parsed.face_colours, 1.0)
    if parsed.texcoords1 is not None:  # not moved by whole numbers: few maps use them
        mesh.texcoords1 = per_corner(parsed.texcoords1, parsed.face_texcoords1, 0.0)
        if mesh.texcoords is None:  # the first set stands for "has coordinates": zeros
            mesh.texcoords = np.zeros_like(mesh.texcoords1)
            mesh.texcoord_shift = np.zeros((len(mesh.texcoords1), 2))
    if parsed.tangents is not None:
        tangents = per_corner(world_tangents(parsed.tangents, world_from_object[:3, :3]),
                              parsed.face_tangents, 0.0)
        if mesh.normals is not None and len(parsed.normals):
            # A face whose normals were turned to agree with its winding
            # (_oriented: a mirroring transform, or the file's own winding)
            # turns N x T: its sign turns back, so B stays the file's.
            given = per_corner(_file_normals(parsed.normals,
                                             np.linalg.inv(world_from_object[:3, :3]).T),
                               parsed.face_normals, 0.0)
            turned = np.einsum("tk,tk->t", given.sum(axis=1), mesh.normals.sum(axis=1)) < 0
            tangents[turned, :, 3] *= -1
        mesh.tangents = tangents
    return mesh


def _shaded(parsed: MeshArrays, smooth, world_from_object, faces, face_normals, groups,
            corners, cross, e1, e2, texcoords, shift, materials, dropped) -> PlacedMesh:
    """The placed mesh with the shading normals `smooth` asks for (see the
    module's docstring)."""
    full_vn = ((face_normals >= 0).all(axis=1) if len(parsed.normals) else
               np.zeros(len(faces), bool))  # faces with a file normal at every corner
    has_vn = bool(full_vn.all())
    if smooth is False or (smooth is None and not full_vn.any()):
        return PlacedMesh(corners, None, texcoords, materials, dropped, parsed, "flat",
                        texcoord_shift=shift)
    # File normals transform by the inverse transpose.
    normal_from_object = np.linalg.inv(world_from_object[:3, :3]).T
    if smooth is not True and smooth is not None:
        normals, plain = _crease_normals(faces, cross, e1, e2, groups, float(smooth))
        warnings = () if not plain else (
            f"{plain:,} vertices shared by too many faces for the crease test take the plain "
            "area-weighted normal (their edges are smoothed)",)
        return PlacedMesh(corners, _oriented(normals, cross), texcoords, materials, dropped, parsed,
                        "crease", warnings, texcoord_shift=shift)
    if has_vn:
        # Every corner has a file normal (the usual case): normalise each
        # file normal once, then gather; no computed normals are needed.
        given = _file_normals(parsed.normals, normal_from_object)
        length = np.sqrt(length2(given))
        if (length > 0).all():
            return PlacedMesh(corners, _oriented((given / length[:, None])[face_normals], cross),
                            texcoords, materials, dropped, parsed, "file", texcoord_shift=shift)
    if smooth is None:
        # Per face, as the file gives them: a face with a normal at every
        # corner uses them, the others (a glTF primitive without NORMAL, an
        # OBJ group without vn) are flat.
        given = _file_normals(parsed.normals, normal_from_object)[np.maximum(face_normals, 0)]
        given[~full_vn] = 0.0
        return PlacedMesh(corners, _oriented(_unit_or_face(given, e1, e2, cross), cross),
                          texcoords, materials, dropped, parsed, "file", texcoord_shift=shift,
                          flat=~full_vn)
    computed = _vertex_normals(faces, cross, groups)
    if len(parsed.normals):
        given = _file_normals(parsed.normals, normal_from_object)
        has = face_normals >= 0
        computed[has] = given[face_normals[has]]
    return PlacedMesh(corners, _oriented(_unit_or_face(computed, e1, e2, cross), cross), texcoords,
                    materials, dropped, parsed, "computed", texcoord_shift=shift)


def _file_normals(normals: np.ndarray, normal_from_object: np.ndarray) -> np.ndarray:
    """The file's normals in world space, unit (zero ones stay zero): each
    scaled exactly to unit size before and after the transform, so that a
    normal of 1e-200 or 1e300 (finite, whose squared length leaves the
    double range) keeps its direction."""
    return unit_vectors(unit_vectors(normals) @ normal_from_object.T)


def _face_texcoords(texcoords: np.ndarray, face_texcoords: np.ndarray
                    ) -> tuple[np.ndarray | None, np.ndarray | None]:
    """(T, 3, 2) coordinates of the faces' corners ((0, 0) for a corner
    without one), each face moved by the whole numbers that bring its
    smallest u and v into [0, 1): the texture wraps (u - floor(u)), so the
    colour is the same, and fp32 keeps their fraction (a vt of 1e6 holds
    it to 1/16 in fp32); and (T, 2) those whole numbers, which the uv pass
    adds back (it gives the file's coordinates)."""
    if not (face_texcoords >= 0).any():
        return None, None
    uv = np.where((face_texcoords >= 0)[..., None],
                  texcoords[np.maximum(face_texcoords, 0)] if len(texcoords) else 0.0, 0.0)
    shift = np.floor(uv.min(axis=1))
    uv -= shift[:, None]
    return uv, shift


def _oriented(normals: np.ndarray, cross: np.ndarray) -> np.ndarray:
    """The (T, 3, 3) vertex normals, each face's three negated where they
    point, on average, against its geometric normal (a file whose winding
    disagrees with its vn): the geometric normal decides the side a viewer
    sees, and the shading normal must agree with it."""
    against = np.einsum("tk,tk->t", normals.sum(axis=1), cross) < 0
    if against.any():
        normals = normals.copy()
        normals[against] *= -1
    return normals


def _unit_or_face(normals: np.ndarray, e1, e2, cross) -> np.ndarray:
    """Unit (T, 3, 3) normals; a corner whose normal vanished (opposite faces
    cancelled) takes its face's."""
    length = np.sqrt(length2(normals))[..., None]
    face_unit = unit_normals(e1, e2, cross)  # a sliver's cross product may underflow
    return np.where(length > 0, normals / np.where(length > 0, length, 1), face_unit[:, None, :])


def _vertex_keys(faces: np.ndarray, groups: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per corner, the key of the normal it shares: its vertex within its
    smoothing group (the whole mesh one group when the file has none), or
    its own corner for an `s off` face. And whether it is flat."""
    corners = faces.ravel()
    if not (groups > 0).any():
        return corners, np.zeros(len(corners), bool)
    group = np.repeat(groups, 3)
    flat = group == 0
    _, key = np.unique(np.stack([corners, group], axis=1), axis=0, return_inverse=True)
    key = key.ravel()
    key[flat] = key.max() + 1 + np.flatnonzero(flat)
    return key, flat


def _vertex_normals(faces: np.ndarray, cross: np.ndarray, groups: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals (T, 3, 3), not normalised: each face adds
    its unnormalised cross product (twice its area times its normal) to its
    corners' vertices, taken after the transform."""
    key, _ = _vertex_keys(faces, groups)
    weights = np.repeat(cross, 3, axis=0)
    size = int(key.max()) + 1 if len(key) else 0
    accumulated = np.stack([np.bincount(key, weights=weights[:, c], minlength=size)
                            for c in range(3)], axis=1)
    return accumulated[key].reshape(-1, 3, 3)


def _crease_normals(faces: np.ndarray, cross: np.ndarray, e1, e2, groups: np.ndarray,
                    angle: float) -> tuple[np.ndarray, int]:
    """Per corner, the area-weighted sum of the normals of the faces around
    its vertex (in its smoothing group) within `angle` degrees of its own
    face's, normalised; and how many vertices took the plain sum instead
    (see crease_plan)."""
    unit = unit_normals(e1, e2, cross)
    key, _ = _vertex_keys(faces, groups)
    face_of = np.repeat(np.arange(len(faces)), 3)
    order = np.argsort(key, kind="stable")
    sorted_key = key[order]
    starts = np.flatnonzero(np.concatenate([[True], sorted_key[1:] != sorted_key[:-1]]))
    sizes = np.diff(np.append(starts, len(sorted_key)))
    compared = crease_plan(sizes)
    block_start = np.repeat(starts, sizes)  # per sorted corner, its vertex's first
    block_size = np.repeat(sizes, sizes)
    cos_limit = math.cos(math.radians(min(max(angle, 0.0), 180.0)))
    out = np.zeros((len(key), 3))
    crowded = ~np.repeat(compared, sizes)
    if crowded.any():  # see crease_plan: every face of the vertex, no crease test
        plain = _vertex_normals(faces, cross, groups).reshape(-1, 3)
        out[order[crowded]] = plain[order[crowded]]
    wide = compared & (sizes >= _MATRIX_VALENCE)
    for b in np.flatnonzero(wide):  # few (at most corners / _MATRIX_VALENCE): a product each
        corners = order[starts[b]:starts[b] + sizes[b]]
        faces_here = face_of[corners]
        near = unit[faces_here] @ unit[faces_here].T >= cos_limit
        np.fill_diagonal(near, True)  # a face always counts itself
        out[corners] = near.astype(np.float64) @ cross[faces_here]
    pairwise = np.flatnonzero(~crowded & ~np.repeat(wide, sizes))
    widest = int(block_size[pairwise].max()) if len(pairwise) else 1
    step = max(1, _PAIR_BATCH // widest)
    # Corner i of the sorted order meets every corner j of its block.
    for first in range(0, len(pairwise), step):
        rows = pairwise[first:first + step]
        count = block_size[rows]
        i = np.repeat(rows, count)
        j = np.repeat(block_start[rows], count) + (np.arange(len(i)) - np.repeat(
            np.cumsum(count) - count, count))
        fi, fj = face_of[order[i]], face_of[order[j]]
        near = np.einsum("ij,ij->i", unit[fi], unit[fj]) >= cos_limit
        near |= fi == fj  # a face always counts itself
        weighted = np.where(near[:, None], cross[fj], 0.0)
        slot = np.repeat(np.arange(len(rows)), count)
        for c in range(3):
            out[order[rows], c] = np.bincount(slot, weights=weighted[:, c], minlength=len(rows))
    return (_unit_or_face(out.reshape(-1, 3, 3), e1, e2, cross),
            int(np.count_nonzero(~compared & (sizes > 1))))


def crease_plan(sizes: np.ndarray) -> np.ndarray:
    """Which vertices (of `sizes` corners each) the crease test compares
    pair by pair: those of at most CREASE_MAX_VALENCE corners, the least
    crowded first, while their pairs (size squared each) add up to at most
    CREASE_PAIRS_PER_CORNER per corner of the mesh."""
    budget = max(CREASE_MIN_PAIRS, CREASE_PAIRS_PER_CORNER * int(sizes.sum()))
    by_size = np.argsort(sizes, kind="stable")
    pairs = np.cumsum(sizes[by_size].astype(np.int64) ** 2)
    compared = np.zeros(len(sizes), bool)
    compared[by_size] = (pairs <= budget) & (sizes[by_size] <= CREASE_MAX_VALENCE)
    return compared
