"""Wavefront OBJ meshes -> world-space triangle corners (and vertex normals).

Only geometry is read: `v`, `vn` and `f` (with `v`, `v/vt`, `v//vn`, `v/vt/vn`
corners, negative indices counting back from the last element defined so far,
polygons fan-triangulated). The statements the spec lists as ignored are
skipped; anything else is an error naming its line.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

IGNORED = {"vt", "vp", "o", "g", "s", "usemtl", "mtllib", "l", "p"}


class ObjError(ValueError):
    """A missing or malformed OBJ file; the message names the file and line."""


def load_mesh(path: Path, transform, smooth: bool):
    """Returns (corners (T,3,3) float64, normals (T,3,3) or None, dropped faces)."""
    positions, normals, faces, face_normals = _parse(path)
    world_from_object = _matrix(transform)
    corners_obj = positions[faces]  # (T, 3, 3)
    corners = corners_obj @ world_from_object[:3, :3].T + world_from_object[:3, 3]
    cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    e1 = np.linalg.norm(corners[:, 1] - corners[:, 0], axis=1)
    e2 = np.linalg.norm(corners[:, 2] - corners[:, 0], axis=1)
    keep = np.linalg.norm(cross, axis=1) > 1e-12 * e1 * e2
    dropped = int(np.count_nonzero(~keep))
    faces, face_normals, corners, cross = faces[keep], face_normals[keep], corners[keep], cross[keep]
    if len(faces) == 0:
        raise ObjError(f"{path.name}: no usable triangles")
    if not smooth:
        return corners, None, dropped
    # Area-weighted vertex normals, taken after the transform: each face adds
    # its unnormalised cross product (twice its area times its normal).
    accumulated = np.zeros((len(positions), 3))
    for k in range(3):
        np.add.at(accumulated, faces[:, k], cross)
    computed = accumulated[faces]  # (T, 3, 3)
    if len(normals):
        # File normals transform by the inverse transpose.
        normal_from_object = np.linalg.inv(world_from_object[:3, :3]).T
        given = normals @ normal_from_object.T
        has = face_normals >= 0
        computed[has] = given[face_normals[has]]
    length = np.linalg.norm(computed, axis=2, keepdims=True)
    face_unit = cross / np.linalg.norm(cross, axis=1, keepdims=True)
    # A corner whose normal vanished (opposite faces cancelled) takes the face's.
    unit = np.where(length > 0, computed / np.where(length > 0, length, 1), face_unit[:, None, :])
    return corners, unit, dropped


def _matrix(transform) -> np.ndarray:
    rx, ry, rz = (math.radians(a) for a in transform.rotate)
    cx, sx, cy, sy, cz, sz = math.cos(rx), math.sin(rx), math.cos(ry), math.sin(ry), math.cos(rz), math.sin(rz)
    rot_x = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    rot_y = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rot_z = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    m = np.eye(4)
    m[:3, :3] = rot_z @ rot_y @ rot_x @ np.diag(transform.scale)
    m[:3, 3] = transform.translate
    return m


def _parse(path: Path):
    name = path.name
    try:
        text = path.read_text(encoding="utf-8", errors="strict")
    except FileNotFoundError:
        raise ObjError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ObjError(f"{path}: cannot read: {exc}") from None
    positions: list[list[float]] = []
    normals: list[list[float]] = []
    faces: list[tuple[int, int, int]] = []
    face_normals: list[tuple[int, int, int]] = []
    for lineno, line in enumerate(text.splitlines(), 1):
        hash_at = line.find("#")
        if hash_at >= 0:
            line = line[:hash_at]
        parts = line.split()
        if not parts:
            continue
        tag = parts[0]
        if tag in ("v", "vn"):
            try:
                xyz = [float(p) for p in parts[1:4]]
            except ValueError:
                raise ObjError(f"{name}: line {lineno}: bad number in {tag!r}") from None
            if len(xyz) != 3 or not all(math.isfinite(c) for c in xyz):
                raise ObjError(f"{name}: line {lineno}: {tag!r} needs 3 finite numbers")
            (positions if tag == "v" else normals).append(xyz)
        elif tag == "f":
            if len(parts) < 4:
                raise ObjError(f"{name}: line {lineno}: a face needs at least 3 vertices")
            corners = [_corner(p, len(positions), len(normals), name, lineno) for p in parts[1:]]
            for i in range(1, len(corners) - 1):
                tri = (corners[0], corners[i], corners[i + 1])
                faces.append(tuple(c[0] for c in tri))
                face_normals.append(tuple(c[1] for c in tri))
        elif tag not in IGNORED:
            raise ObjError(f"{name}: line {lineno}: unknown statement {tag!r}")
    if not faces:
        raise ObjError(f"{name}: no faces")
    return (np.array(positions, dtype=np.float64).reshape(-1, 3),
            np.array(normals, dtype=np.float64).reshape(-1, 3),
            np.array(faces, dtype=np.int64), np.array(face_normals, dtype=np.int64))


def _corner(token: str, n_positions: int, n_normals: int, name: str, lineno: int) -> tuple[int, int]:
    fields = token.split("/")
    if len(fields) > 3 or not fields[0]:
        raise ObjError(f"{name}: line {lineno}: bad face corner {token!r}")
    v = _index(fields[0], n_positions, "vertex", name, lineno)
    vn = -1
    if len(fields) == 3 and fields[2]:
        vn = _index(fields[2], n_normals, "normal", name, lineno)
    return v, vn


def _index(text: str, count: int, what: str, name: str, lineno: int) -> int:
    try:
        i = int(text)
    except ValueError:
        raise ObjError(f"{name}: line {lineno}: bad {what} index {text!r}") from None
    resolved = i - 1 if i > 0 else count + i
    if i == 0 or not 0 <= resolved < count:
        raise ObjError(f"{name}: line {lineno}: {what} index {i} out of range (1..{count})")
    return resolved
