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

from .files import display, quoted
from .geometry import edges_and_normals, is_degenerate, length2, unit_normals

IGNORED = {"vt", "vp", "o", "g", "s", "usemtl", "mtllib", "l", "p"}


class ObjError(ValueError):
    """A missing or malformed OBJ file; the message names the file and line."""


# Peak memory of reading an OBJ file, per byte of it: the text, NumPy's
# token arrays and the float64 corners (measured: 566 MiB for a 37.5 MB,
# 1M-triangle file). The loader refuses a file the machine cannot hold.
PEAK_BYTES_PER_FILE_BYTE = 16

def load_mesh(path: Path, transform, smooth: bool, data: bytes | None = None):
    """Returns (corners (T,3,3) float64, normals (T,3,3) or None, dropped faces)
    of the OBJ file at `path`, or of its bytes `data` (already read by the
    scene's files.ReadPolicy)."""
    positions, normals, faces, face_normals = _parse(path, data)
    world_from_object = _matrix(transform)
    if not np.array_equal(world_from_object, np.eye(4)):
        positions = positions @ world_from_object[:3, :3].T + world_from_object[:3, 3]
    corners = positions[faces]  # (T, 3, 3)
    e1, e2, cross = edges_and_normals(corners)
    keep = ~is_degenerate(e1, e2, cross)  # dropped, and counted in a warning
    dropped = int(np.count_nonzero(~keep))
    if dropped:
        faces, face_normals, corners, cross, e1, e2 = (
            faces[keep], face_normals[keep], corners[keep], cross[keep], e1[keep], e2[keep])
    if len(faces) == 0:
        raise ObjError(f"{display(path.name)}: no usable triangles")
    if not smooth:
        return corners, None, dropped
    # File normals transform by the inverse transpose.
    normal_from_object = np.linalg.inv(world_from_object[:3, :3]).T
    if len(normals) and (face_normals >= 0).all():
        # Every corner has a file normal (the usual case): normalise each
        # file normal once, then gather; no computed normals are needed.
        given = normals @ normal_from_object.T
        length = np.sqrt(length2(given))
        if (length > 0).all():
            return corners, (given / length[:, None])[face_normals], dropped
    # Area-weighted vertex normals, taken after the transform: each face adds
    # its unnormalised cross product (twice its area times its normal).
    accumulated = np.stack([np.bincount(faces.ravel(), weights=np.repeat(cross[:, c], 3),
                                        minlength=len(positions)) for c in range(3)], axis=1)
    computed = accumulated[faces]  # (T, 3, 3)
    if len(normals):
        given = normals @ normal_from_object.T
        has = face_normals >= 0
        computed[has] = given[face_normals[has]]
    length = np.sqrt(length2(computed))[..., None]
    face_unit = unit_normals(e1, e2, cross)  # a sliver's cross product may underflow
    # A corner whose normal vanished (opposite faces cancelled) takes the face's.
    unit = np.where(length > 0, computed / np.where(length > 0, length, 1), face_unit[:, None, :])
    return corners, unit, dropped


def _matrix(transform) -> np.ndarray:
    rx, ry, rz = (math.radians(a) for a in transform.rotate)
    cx, sx, cy, sy, cz, sz = (math.cos(rx), math.sin(rx), math.cos(ry), math.sin(ry),
                              math.cos(rz), math.sin(rz))
    rot_x = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    rot_y = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rot_z = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    m = np.eye(4)
    m[:3, :3] = rot_z @ rot_y @ rot_x @ np.diag(transform.scale)
    m[:3, 3] = transform.translate
    return m


def _parse(path: Path, data: bytes | None = None):
    if data is None:
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            raise ObjError(f"{display(path)}: no such file") from None
        except OSError as exc:
            raise ObjError(f"{display(path)}: cannot read: {exc.strerror}") from None
    try:
        parsed = _parse_fast(data)
    except (ValueError, IndexError, OverflowError):
        parsed = None  # anything irregular: the exact parser reads it or names its line
    if parsed is not None:
        return parsed
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise ObjError(f"{display(path.name)}: not UTF-8 text") from None
    return _parse_exact(text, display(path.name))


_SPACE, _NEWLINE, _SLASH = 32, 10, 47


def _parse_fast(data: bytes):
    """Vectorised parse of a regular file, over its bytes with no per-line
    Python: `v` and `vn` lines of exactly 3 finite numbers, faces whose
    corners all have one form, statements separated by spaces. Returns None
    for anything else, which the exact parser then reads (or reports with
    its line number)."""
    if b"\r" in data:
        data = data.replace(b"\r\n", b"\n")
    if b"\t" in data or b"\r" in data or b"#" in data and _has_inline_comment(data):
        return None
    arr = np.frombuffer(data, np.uint8)
    newlines = np.flatnonzero(arr == _NEWLINE)
    starts = np.concatenate([np.zeros(1, np.int64), newlines + 1])
    ends = np.concatenate([newlines, [len(arr)]])
    lengths = ends - starts + 1  # with the newline (one past the end for the last line)
    padded = np.concatenate([arr, np.zeros(3, np.uint8)])
    c0, c1, c2 = padded[starts], padded[starts + 1], padded[starts + 2]
    is_v = (c0 == ord("v")) & (c1 == _SPACE)
    is_vn = (c0 == ord("v")) & (c1 == ord("n")) & (c2 == _SPACE)
    is_f = (c0 == ord("f")) & (c1 == _SPACE)
    if not is_f.any():
        return None
    rest = np.flatnonzero(~(is_v | is_vn | is_f) & (starts != ends))
    for k in rest:  # comments and ignored statements: few lines, checked one by one
        word = data[starts[k]:ends[k]].split(maxsplit=1)[0]
        if not (word.startswith(b"#") or word.decode("latin-1") in IGNORED):
            return None
    buf = arr.copy()
    buf[starts[is_v]] = _SPACE
    buf[starts[is_vn]] = _SPACE
    buf[starts[is_vn] + 1] = _SPACE
    buf[starts[is_f]] = _SPACE
    buf = np.concatenate([buf, np.array([_NEWLINE], np.uint8)])  # the last line ends too
    positions = _floats(buf, is_v, lengths)
    normals = _floats(buf, is_vn, lengths)
    if positions is None or normals is None:
        return None
    face_bytes = buf[np.repeat(is_f, lengths)]
    corners_per_line = _tokens_per_line(face_bytes, int(is_f.sum()))
    total = int(corners_per_line.sum())
    slash = face_bytes == _SLASH
    double = slash[1:] & slash[:-1]
    # One corner form for the whole file, read off the first corner.
    first = data[starts[is_f][0]:ends[is_f][0]].split()[1]
    slashes, has_double = first.count(b"/"), b"//" in first
    if corners_per_line.min() < 3 or slashes > 2 or int(slash.sum()) != total * slashes or \
            int(double.sum()) != (total if has_double else 0):
        return None
    per_corner = slashes + 1 - has_double
    face_bytes[slash] = _SPACE
    values = np.fromstring(face_bytes.tobytes(), dtype=np.int64, sep=" ")
    if values.size != total * per_corner:
        return None
    values = values.reshape(total, per_corner)
    # Negative indices count back from the elements defined before the line.
    v_index = _resolve(values[:, 0], np.repeat(np.cumsum(is_v)[is_f], corners_per_line))
    vn_index = None
    if slashes == 2:
        vn_index = _resolve(values[:, -1], np.repeat(np.cumsum(is_vn)[is_f], corners_per_line))
        if vn_index is None:
            return None
    if v_index is None:
        return None
    # Fan-triangulate: polygon corners (0, j, j+1) for j = 1 .. n-2.
    tris_per_line = corners_per_line - 2
    fan0 = np.repeat(np.cumsum(corners_per_line) - corners_per_line, tris_per_line)
    step = np.arange(int(tris_per_line.sum())) - np.repeat(np.cumsum(tris_per_line) - tris_per_line,
                                                           tris_per_line)
    corner_ids = np.stack([fan0, fan0 + step + 1, fan0 + step + 2], axis=1)
    tri_faces = v_index[corner_ids]
    tri_normals = vn_index[corner_ids] if vn_index is not None else np.full_like(tri_faces, -1)
    return positions, normals, tri_faces, tri_normals


def _has_inline_comment(data: bytes) -> bool:
    """A '#' anywhere but at the start of a line (the fast path cannot cut it)."""
    at = data.find(b"#")
    while at >= 0:
        if at > 0 and data[at - 1] != _NEWLINE:
            return True
        at = data.find(b"#", at + 1)
    return False


def _tokens_per_line(region: np.ndarray, n_lines: int) -> np.ndarray:
    """Whitespace-separated tokens on each of the newline-terminated lines of `region`."""
    word = (region != _SPACE) & (region != _NEWLINE)
    begins = np.flatnonzero(word[1:] & ~word[:-1]) + 1
    if word[0]:
        begins = np.concatenate([np.zeros(1, np.int64), begins])
    line_ends = np.flatnonzero(region == _NEWLINE)[:n_lines]
    return np.diff(np.searchsorted(begins, line_ends), prepend=0)


def _floats(buf: np.ndarray, is_kind: np.ndarray, lengths: np.ndarray):
    """(N, 3) floats from the lines of one kind, each exactly 3 finite numbers; else None."""
    n = int(is_kind.sum())
    if n == 0:
        return np.zeros((0, 3))
    region = buf[np.repeat(is_kind, lengths)]
    if not (_tokens_per_line(region, n) == 3).all():
        return None
    values = np.fromstring(region.tobytes(), dtype=np.float64, sep=" ")
    if values.size != 3 * n or not np.isfinite(values).all():
        return None
    return values.reshape(n, 3)


def _resolve(index: np.ndarray, defined_before: np.ndarray):
    """1-based and negative OBJ indices -> 0-based, or None if any is out of range."""
    resolved = np.where(index > 0, index - 1, defined_before + index)
    if (index == 0).any() or (resolved < 0).any() or (resolved >= defined_before).any():
        return None
    return resolved


def _parse_exact(text: str, name: str):
    """Line by line: slow, but names the line of any error."""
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
            raise ObjError(f"{name}: line {lineno}: unknown statement {quoted(tag, 16)}")
    if not faces:
        raise ObjError(f"{name}: no faces")
    return (np.array(positions, dtype=np.float64).reshape(-1, 3),
            np.array(normals, dtype=np.float64).reshape(-1, 3),
            np.array(faces, dtype=np.int64), np.array(face_normals, dtype=np.int64))


def _corner(token: str, n_positions: int, n_normals: int, name: str,
            lineno: int) -> tuple[int, int]:
    fields = token.split("/")
    if len(fields) > 3 or not fields[0]:
        raise ObjError(f"{name}: line {lineno}: bad face corner {quoted(token, 24)}")
    v = _index(fields[0], n_positions, "vertex", name, lineno)
    vn = -1
    if len(fields) == 3 and fields[2]:
        vn = _index(fields[2], n_normals, "normal", name, lineno)
    return v, vn


def _index(text: str, count: int, what: str, name: str, lineno: int) -> int:
    try:
        i = int(text)
    except ValueError:
        raise ObjError(f"{name}: line {lineno}: bad {what} index {quoted(text, 24)}") from None
    resolved = i - 1 if i > 0 else count + i
    if i == 0 or not 0 <= resolved < count:
        raise ObjError(f"{name}: line {lineno}: {what} index {i} out of range (1..{count})")
    return resolved
