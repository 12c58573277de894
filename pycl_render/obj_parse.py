"""Wavefront OBJ text -> ObjData: the statements the renderer uses, as arrays.

Read: `v` (the first 3 numbers; a w or a vertex colour after them is
ignored), `vn`, `vt` (u and v), `f` (corners `v`, `v/vt`, `v//vn`,
`v/vt/vn`; negative indices count back from the last element defined so
far; polygons fan-triangulated), `usemtl`, `mtllib` and `s` (smoothing
groups). `o`, `g`, `l`, `p` and `vp` are skipped; the free-form geometry
statements (curves and surfaces) are skipped and counted, for a warning;
anything else is an error naming its line.

Files as tools write them: `#` comments anywhere (their bytes are never
decoded), a UTF-8 byte-order mark, CRLF or CR line ends, tabs, and `\\`
line continuation. The text outside comments is UTF-8, or else Latin-1.

Two parsers give the same ObjData: a vectorised one over the bytes, for
regular files (the usual case: 1M triangles in about a second), and an
exact line-by-line one that reads everything else and names the line of
any error. The fast one gives way to the exact one on anything irregular.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .files import quoted

SKIPPED = {"o", "g", "l", "p", "vp"}
# Free-form geometry (OBJ spec, section B): skipped, and counted for a warning.
FREE_FORM = {"cstype", "deg", "bmat", "step", "curv", "curv2", "surf", "parm", "trim", "hole",
             "scrv", "sp", "end", "con", "mg", "ctech", "stech", "bevel", "c_interp", "d_interp",
             "lod", "maplib", "usemap", "shadow_obj", "trace_obj", "call", "csh"}
BOM = b"\xef\xbb\xbf"


class ObjError(ValueError):
    """A missing or malformed OBJ file; the message names the file and line."""


@dataclass
class ObjData:
    positions: np.ndarray        # (V, 3) float64
    normals: np.ndarray          # (N, 3) float64
    texcoords: np.ndarray        # (K, 2) float64, u and v
    faces: np.ndarray            # (T, 3) int64 position indices, 0-based
    face_normals: np.ndarray     # (T, 3) int64 normal indices, -1 where a corner has none
    face_texcoords: np.ndarray   # (T, 3) int64 texcoord indices, -1 where a corner has none
    face_material: np.ndarray    # (T,) int64 index into material_names, -1 before any usemtl
    face_smoothing: np.ndarray   # (T,) int64 smoothing group, 0 for `s off`
    material_names: tuple[str, ...] = ()
    material_lines: tuple[int, ...] = ()       # the line of each name's first usemtl
    mtllibs: tuple[tuple[str, int], ...] = ()  # (file name, line)
    free_form: dict[str, int] = field(default_factory=dict)  # statement -> count

    def arrays(self) -> tuple[np.ndarray, ...]:
        return (self.positions, self.normals, self.texcoords, self.faces, self.face_normals,
                self.face_texcoords, self.face_material, self.face_smoothing)


def parse(data: bytes, name: str) -> ObjData:
    """The OBJ file `name` (for messages) of bytes `data`."""
    try:
        parsed = parse_fast(data)
    except (ValueError, IndexError, OverflowError):
        parsed = None  # anything irregular: the exact parser reads it or names its line
    return parsed if parsed is not None else parse_exact(data, name)


def decode(data: bytes) -> str:
    """The text of an OBJ or MTL file: UTF-8 (a byte-order mark dropped), or
    else Latin-1, in which every byte is a character."""
    if data.startswith(BOM):
        data = data[len(BOM):]
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return data.decode("latin-1")


def logical_lines(text: str):
    """(line number, line without its comment) of each statement: CRLF and
    CR end lines, a `\\` at the end of a line joins the next to it (the
    number is the first line's)."""
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    i = 0
    while i < len(lines):
        lineno, line = i + 1, lines[i]
        while line.endswith("\\") and i + 1 < len(lines):
            i += 1
            line = line[:-1] + " " + lines[i]
        i += 1
        hash_at = line.find("#")
        yield lineno, line if hash_at < 0 else line[:hash_at]


# --------------------------------------------------------------------------
# The exact parser


def parse_exact(data: bytes, name: str) -> ObjData:
    """Line by line: slow, but names the line of any error."""
    positions: list[list[float]] = []
    normals: list[list[float]] = []
    texcoords: list[list[float]] = []
    corners_out: list[tuple] = []  # per triangle: ((v, vt, vn) x 3)
    face_state: list[tuple[int, int]] = []
    names: dict[str, int] = {}
    name_lines: list[int] = []
    mtllibs: list[tuple[str, int]] = []
    free_form: dict[str, int] = {}
    material, group = -1, 0
    for lineno, line in logical_lines(decode(data)):
        parts = line.split()
        if not parts:
            continue
        tag = parts[0]
        if tag in ("v", "vn", "vt"):
            values = _numbers(parts[1:], tag, name, lineno)
            counts = {"v": (3, None), "vn": (3, 3), "vt": (1, 3)}[tag]
            if len(values) < counts[0] or (counts[1] and len(values) > counts[1]):
                need = {"v": "at least 3", "vn": "3", "vt": "1 to 3"}[tag]
                raise ObjError(f"{name}: line {lineno}: {tag!r} needs {need} finite numbers")
            if tag == "vt":
                texcoords.append((values + [0.0])[:2])
            else:
                (positions if tag == "v" else normals).append(values[:3])
        elif tag == "f":
            if len(parts) < 4:
                raise ObjError(f"{name}: line {lineno}: a face needs at least 3 vertices")
            corners = [_corner(p, len(positions), len(texcoords), len(normals), name, lineno)
                       for p in parts[1:]]
            for i in range(1, len(corners) - 1):
                corners_out.append((corners[0], corners[i], corners[i + 1]))
                face_state.append((material, group))
        elif tag == "usemtl":
            material = _material_id(line, names, name_lines, lineno)
        elif tag == "mtllib":
            mtllibs += [(file, lineno) for file in mtllib_files(line)]
        elif tag == "s":
            group = _smoothing_group(parts, name, lineno)
        elif tag in FREE_FORM:
            free_form[tag] = free_form.get(tag, 0) + 1
        elif tag not in SKIPPED:
            raise ObjError(f"{name}: line {lineno}: unknown statement {quoted(tag, 16)}")
    if not corners_out:
        raise ObjError(f"{name}: no faces")
    c = np.array(corners_out, dtype=np.int64).reshape(-1, 3, 3)
    state = np.array(face_state, dtype=np.int64).reshape(-1, 2)
    return ObjData(np.array(positions, dtype=np.float64).reshape(-1, 3),
                   np.array(normals, dtype=np.float64).reshape(-1, 3),
                   np.array(texcoords, dtype=np.float64).reshape(-1, 2),
                   c[..., 0], c[..., 2], c[..., 1], state[:, 0], state[:, 1],
                   tuple(names), tuple(name_lines), tuple(mtllibs), free_form)


def _numbers(tokens: list[str], tag: str, name: str, lineno: int) -> list[float]:
    try:
        values = [float(p) for p in tokens]
    except ValueError:
        raise ObjError(f"{name}: line {lineno}: bad number in {tag!r}") from None
    if not all(np.isfinite(values)):
        raise ObjError(f"{name}: line {lineno}: {tag!r} needs finite numbers")
    return values


def _material_id(line: str, names: dict[str, int], name_lines: list[int], lineno: int) -> int:
    """The id of a `usemtl` line's material name (the rest of the line:
    names with spaces are seen in the wild); -1 for none."""
    material = line.split(None, 1)[1].strip() if len(line.split(None, 1)) > 1 else ""
    if not material:
        return -1
    if material not in names:
        names[material] = len(names)
        name_lines.append(lineno)
    return names[material]


def mtllib_files(line: str) -> list[str]:
    """The files of an `mtllib` line: several names, or one with spaces in
    it (as some exporters write) when they do not all end in .mtl."""
    rest = line.split(None, 1)[1].strip() if len(line.split(None, 1)) > 1 else ""
    tokens = rest.split()
    if tokens and all(t.lower().endswith(".mtl") for t in tokens):
        return tokens
    return [rest] if rest else []


def _smoothing_group(parts: list[str], name: str, lineno: int) -> int:
    value = parts[1] if len(parts) > 1 else "off"
    if value in ("off", "0"):
        return 0
    if value == "on":
        return 1
    try:
        group = int(value)
    except ValueError:
        raise ObjError(f"{name}: line {lineno}: bad smoothing group {quoted(value, 16)}") from None
    if group < 0:
        raise ObjError(f"{name}: line {lineno}: bad smoothing group {group}")
    return group


def _corner(token: str, n_positions: int, n_texcoords: int, n_normals: int, name: str,
            lineno: int) -> tuple[int, int, int]:
    fields = token.split("/")
    if len(fields) > 3 or not fields[0]:
        raise ObjError(f"{name}: line {lineno}: bad face corner {quoted(token, 24)}")
    v = _index(fields[0], n_positions, "vertex", name, lineno)
    vt = _index(fields[1], n_texcoords, "texture", name, lineno) if len(fields) > 1 and \
        fields[1] else -1
    vn = _index(fields[2], n_normals, "normal", name, lineno) if len(fields) == 3 and \
        fields[2] else -1
    return v, vt, vn


def _index(text: str, count: int, what: str, name: str, lineno: int) -> int:
    try:
        i = int(text)
    except ValueError:
        raise ObjError(f"{name}: line {lineno}: bad {what} index {quoted(text, 24)}") from None
    resolved = i - 1 if i > 0 else count + i
    if i == 0 or not 0 <= resolved < count:
        raise ObjError(f"{name}: line {lineno}: {what} index {i} out of range (1..{count})")
    return resolved


# --------------------------------------------------------------------------
# The fast parser

_SPACE, _NEWLINE, _SLASH, _HASH, _TAB = 32, 10, 47, 35, 9


def parse_fast(data: bytes) -> ObjData | None:
    """Vectorised parse of a regular file, over its bytes with no per-line
    Python but for the few lines that are not v, vn, vt or f: each of those
    statements at the start of its line, numbers that parse, faces whose
    corners all have one form, ASCII outside comments. Returns None for
    anything else, which the exact parser then reads (or reports with its
    line number)."""
    if data.startswith(BOM):
        data = data[len(BOM):]
    if b"\\\n" in data or b"\\\r\n" in data:
        return None  # continued lines: the exact parser keeps their numbers
    if b"\r" in data:
        data = data.replace(b"\r\n", b"\n")
        if b"\r" in data:
            return None
    arr = np.frombuffer(data, np.uint8).copy()
    arr[arr == _TAB] = _SPACE
    newlines = np.flatnonzero(arr == _NEWLINE)
    starts = np.concatenate([np.zeros(1, np.int64), newlines + 1])
    ends = np.concatenate([newlines, [len(arr)]])
    _blank_comments(arr, starts, ends)
    if (arr >= 128).any():
        return None  # non-ASCII outside comments: decoded by the exact parser
    lengths = ends - starts + 1  # with the newline (one past the end for the last line)
    padded = np.concatenate([arr, np.zeros(3, np.uint8)])
    c0, c1, c2 = padded[starts], padded[starts + 1], padded[starts + 2]
    is_v = (c0 == ord("v")) & (c1 == _SPACE)
    is_vn = (c0 == ord("v")) & (c1 == ord("n")) & (c2 == _SPACE)
    is_vt = (c0 == ord("v")) & (c1 == ord("t")) & (c2 == _SPACE)
    is_f = (c0 == ord("f")) & (c1 == _SPACE)
    if not is_f.any():
        return None
    rest = _rest_lines(data, arr, starts, ends, ~(is_v | is_vn | is_vt | is_f))
    if rest is None:
        return None
    buf = arr
    for kind, width in ((is_v, 1), (is_vn, 2), (is_vt, 2), (is_f, 1)):
        for k in range(width):
            buf[starts[kind] + k] = _SPACE
    buf = np.concatenate([buf, np.array([_NEWLINE], np.uint8)])  # the last line ends too
    positions = _floats(buf, is_v, lengths, 3, 1 << 30, 3)
    normals = _floats(buf, is_vn, lengths, 3, 3, 3)
    texcoords = _floats(buf, is_vt, lengths, 1, 3, 2)
    if positions is None or normals is None or texcoords is None:
        return None
    faces = _faces(data, buf, starts, ends, lengths, is_f, is_v, is_vt, is_vn)
    if faces is None:
        return None
    v_index, vt_index, vn_index, tris_per_line = faces
    f_lines = np.flatnonzero(is_f)
    material = np.repeat(_state_at(rest.material_changes, f_lines, -1), tris_per_line)
    smoothing = np.repeat(_state_at(rest.smoothing_changes, f_lines, 0), tris_per_line)
    return ObjData(positions, normals, texcoords, v_index, vn_index, vt_index, material,
                   smoothing, tuple(rest.names), tuple(rest.name_lines), tuple(rest.mtllibs),
                   rest.free_form)


def _blank_comments(arr: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> None:
    """Spaces over every `#` comment, from the first `#` of a line to its end."""
    hashes = np.flatnonzero(arr == _HASH)
    if not len(hashes):
        return
    line = np.searchsorted(starts, hashes, side="right") - 1
    first = np.ones(len(hashes), bool)
    first[1:] = line[1:] != line[:-1]
    begin, stop = hashes[first], ends[line[first]]
    if len(begin) <= 4096:  # the usual few (a header): no pass over the whole file
        for b0, b1 in zip(begin.tolist(), stop.tolist(), strict=True):
            arr[b0:b1] = _SPACE
        return
    delta = np.zeros(len(arr) + 1, np.int32)
    np.add.at(delta, begin, 1)
    np.add.at(delta, stop, -1)
    arr[np.cumsum(delta, dtype=np.int32)[:-1] > 0] = _SPACE


@dataclass
class _Rest:
    material_changes: tuple[np.ndarray, np.ndarray]
    smoothing_changes: tuple[np.ndarray, np.ndarray]
    names: list[str]
    name_lines: list[int]
    mtllibs: list[tuple[str, int]]
    free_form: dict[str, int]


def _rest_lines(data: bytes, arr: np.ndarray, starts, ends, mask) -> _Rest | None:
    """The state statements among the lines that are not v, vn, vt or f
    (usually few: usemtl, s, mtllib, g, o, blank lines), read one by one;
    None when one of them is anything else."""
    material_lines, materials, smoothing_lines, groups = [], [], [], []
    names: dict[str, int] = {}
    name_lines: list[int] = []
    mtllibs: list[tuple[str, int]] = []
    free_form: dict[str, int] = {}
    candidates = np.flatnonzero(mask & (ends > starts))
    if len(candidates) > 4096:  # many (a comment per face): skip the blank ones in one pass
        counts = np.concatenate([[0], np.cumsum(arr != _SPACE, dtype=np.int32)])
        candidates = candidates[counts[ends[candidates]] > counts[starts[candidates]]]
    for k in candidates:
        # The file's own bytes (names keep their tabs), the comment cut off:
        # ASCII, as parse_fast has checked.
        line = data[starts[k]:ends[k]].split(b"#", 1)[0].decode("ascii")
        parts = line.split()
        if not parts:
            continue
        tag = parts[0]
        if tag == "usemtl":
            material_lines.append(k)
            materials.append(_material_id(line, names, name_lines, int(k) + 1))
        elif tag == "s":
            smoothing_lines.append(k)
            groups.append(_smoothing_group(parts, "", int(k) + 1))
        elif tag == "mtllib":
            mtllibs += [(file, int(k) + 1) for file in mtllib_files(line)]
        elif tag in FREE_FORM:
            free_form[tag] = free_form.get(tag, 0) + 1
        elif tag not in SKIPPED:
            return None
    return _Rest((np.array(material_lines, np.int64), np.array(materials, np.int64)),
                 (np.array(smoothing_lines, np.int64), np.array(groups, np.int64)),
                 list(names), name_lines, mtllibs, free_form)


def _state_at(changes: tuple[np.ndarray, np.ndarray], lines: np.ndarray, default: int):
    """The value each of `lines` sees: that of the last change before it."""
    at, values = changes
    if not len(at):
        return np.full(len(lines), default, np.int64)
    k = np.searchsorted(at, lines) - 1
    return np.where(k >= 0, values[np.maximum(k, 0)], default)


def _faces(data, buf, starts, ends, lengths, is_f, is_v, is_vt, is_vn):
    """(v, vt, vn indices (T, 3) each, -1 where absent; triangles per f line),
    or None for faces the fast path does not read."""
    face_bytes = buf[np.repeat(is_f, lengths)]
    corners_per_line = _tokens_per_line(face_bytes, int(is_f.sum()))
    total = int(corners_per_line.sum())
    slash = face_bytes == _SLASH
    double = slash[1:] & slash[:-1]
    # One corner form for the whole file, read off the first corner, and
    # checked corner by corner (counted in total, a file that joins objects
    # of two forms could balance out).
    first = data[starts[is_f][0]:ends[is_f][0]].split()[1]
    slashes, has_double = first.count(b"/"), b"//" in first
    if corners_per_line.min() < 3 or slashes > 2:
        return None
    if slashes:
        word = (face_bytes != _SPACE) & (face_bytes != _NEWLINE)
        begins = np.flatnonzero(word & ~np.concatenate([[False], word[:-1]]))
        at = np.flatnonzero(slash)
        if len(begins) != total or len(at) != total * slashes:
            return None
        token = np.searchsorted(begins, at, side="right") - 1  # the corner of each slash
        if (np.bincount(token, minlength=total) != slashes).any() or \
                (np.bincount(np.searchsorted(begins, np.flatnonzero(double), side="right") - 1,
                             minlength=total) != int(has_double)).any():
            return None
    elif slash.any():
        return None
    per_corner = slashes + 1 - has_double
    face_bytes[slash] = _SPACE
    values = np.fromstring(face_bytes.tobytes(), dtype=np.int64, sep=" ")
    if values.size != total * per_corner:
        return None
    values = values.reshape(total, per_corner)

    def resolve(column: int, is_kind: np.ndarray):
        # Negative indices count back from the elements defined before the line.
        return _resolve(values[:, column], np.repeat(np.cumsum(is_kind)[is_f], corners_per_line))

    v_index = resolve(0, is_v)
    vt_index = resolve(1, is_vt) if slashes >= 1 and not has_double else np.full(total, -1)
    vn_index = resolve(per_corner - 1, is_vn) if slashes == 2 else np.full(total, -1)
    if v_index is None or vt_index is None or vn_index is None:
        return None
    # Fan-triangulate: polygon corners (0, j, j+1) for j = 1 .. n-2.
    tris_per_line = corners_per_line - 2
    fan0 = np.repeat(np.cumsum(corners_per_line) - corners_per_line, tris_per_line)
    step = np.arange(int(tris_per_line.sum())) - np.repeat(np.cumsum(tris_per_line) - tris_per_line,
                                                           tris_per_line)
    corner_ids = np.stack([fan0, fan0 + step + 1, fan0 + step + 2], axis=1)
    return v_index[corner_ids], vt_index[corner_ids], vn_index[corner_ids], tris_per_line


def _tokens_per_line(region: np.ndarray, n_lines: int) -> np.ndarray:
    """Whitespace-separated tokens on each of the newline-terminated lines of `region`."""
    word = (region != _SPACE) & (region != _NEWLINE)
    begins = np.flatnonzero(word[1:] & ~word[:-1]) + 1
    if word[0]:
        begins = np.concatenate([np.zeros(1, np.int64), begins])
    line_ends = np.flatnonzero(region == _NEWLINE)[:n_lines]
    return np.diff(np.searchsorted(begins, line_ends), prepend=0)


def _floats(buf: np.ndarray, is_kind: np.ndarray, lengths: np.ndarray, least: int, most: int,
            take: int):
    """(N, take) floats from the lines of one kind, each of `least` to `most`
    finite numbers (the first `take` kept, zeros where fewer); else None."""
    n = int(is_kind.sum())
    if n == 0:
        return np.zeros((0, take))
    region = buf[np.repeat(is_kind, lengths)]
    per_line = _tokens_per_line(region, n)
    if per_line.min() < least or per_line.max() > most:
        return None
    values = np.fromstring(region.tobytes(), dtype=np.float64, sep=" ")
    if values.size != int(per_line.sum()) or not np.isfinite(values).all():
        return None
    if (per_line == take).all():
        return values.reshape(n, take)
    out = np.zeros((n, take))
    offsets = np.cumsum(per_line) - per_line
    for k in range(take):
        has = per_line > k
        out[has, k] = values[offsets[has] + k]
    return out


def _resolve(index: np.ndarray, defined_before: np.ndarray):
    """1-based and negative OBJ indices -> 0-based, or None if any is out of range."""
    resolved = np.where(index > 0, index - 1, defined_before + index)
    if (index == 0).any() or (resolved < 0).any() or (resolved >= defined_before).any():
        return None
    return resolved
