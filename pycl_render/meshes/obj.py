"""Wavefront OBJ text -> MeshArrays: the statements the renderer uses, as arrays.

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

Two parsers give the same MeshArrays: a vectorised one over the bytes, for
regular files (the usual case; docs/performance.md, "Mesh readers"), and an
exact line-by-line one that reads everything else and names the line of
any error. The fast one gives way to the exact one on anything irregular.
"""

from __future__ import annotations

import math
import re
from array import array
from dataclasses import dataclass, field

import numpy as np

from ..text import quoted
from .arrays import MeshArrays, MeshError

SKIPPED = {"o", "g", "l", "p", "vp"}
# Free-form geometry (OBJ spec, section B): skipped, and counted for a warning.
FREE_FORM = {"cstype", "deg", "bmat", "step", "curv", "curv2", "surf", "parm", "trim", "hole",
             "scrv", "sp", "end", "con", "mg", "ctech", "stech", "bevel", "c_interp", "d_interp",
             "lod", "maplib", "usemap", "shadow_obj", "trace_obj", "call", "csh"}
# Subdivision-surface tags (`t crease ...`, as OpenSubdiv's and tinyobjloader's
# files have): skipped, and counted for a warning; the polygons render as they are.
SUBDIVISION_TAGS = {"t"}
# Peak memory of reading an OBJ file, per byte of it: the text, NumPy's
# token arrays and the float64 corners (measured: docs/performance.md,
# "Constants and their figures").
PEAK_BYTES_PER_FILE_BYTE = 16
BOM = b"\xef\xbb\xbf"


def parse(data: bytes, name: str, read_sibling=None) -> MeshArrays:
    """The OBJ file `name` (for messages) of bytes `data` (its MTL libraries
    are the scene's to read: `read_sibling` is unused)."""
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
    number is the first line's). One line at a time, and a run of joined
    lines is joined once (joining piece by piece would take the run's
    length squared)."""
    if "\r" in text:
        text = text.replace("\r\n", "\n").replace("\r", "\n")
    start, lineno, size = 0, 0, len(text)

    def next_line() -> str:
        nonlocal start, lineno
        end = text.find("\n", start)
        end = size if end < 0 else end
        line, start, lineno = text[start:end], end + 1, lineno + 1
        return line

    while start <= size:
        line = next_line()
        first = lineno
        if line.endswith("\\") and start <= size:
            pieces = []
            while line.endswith("\\") and start <= size:
                pieces.append(line[:-1])
                line = next_line()
            pieces.append(line)
            line = " ".join(pieces)
        hash_at = line.find("#")
        yield first, line if hash_at < 0 else line[:hash_at]


# --------------------------------------------------------------------------
# Numbers, as C's strtod and strtol read them (Python's float() and int()
# also take `1_0`, other scripts' digits and spaces around them)

_DECIMAL = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?", re.ASCII)
_NON_FINITE = re.compile(r"[+-]?(?:inf(?:inity)?|nan(?:\(\w*\))?)", re.ASCII | re.IGNORECASE)
_INTEGER = re.compile(r"[+-]?\d+", re.ASCII)
_TOKEN = re.compile(r"\S+")
# What a message quotes of a file's own text: a few characters, escaped,
# so that a file that is not OBJ or MTL at all is not echoed.
QUOTE_LIMIT = 16


def parse_number(token: str) -> float | None:
    """The value of a decimal number token (inf and nan read as themselves,
    for the caller to refuse), or None when it is not one."""
    if _DECIMAL.fullmatch(token):
        return float(token)  # an exponent past the double range gives inf
    if _NON_FINITE.fullmatch(token):
        return math.nan
    return None


def parse_integer(token: str) -> int | None:
    return int(token) if _INTEGER.fullmatch(token) else None


def short(text: str) -> str:
    """`text` quoted for a message: escaped, and cut to QUOTE_LIMIT characters."""
    return quoted(text, QUOTE_LIMIT)


# --------------------------------------------------------------------------
# The exact parser


@dataclass
class _Dropped:
    """Face corners whose vt or vn index is out of range: counted, with the
    first line, and read as corners without one."""

    counts: dict[str, list[int]] = field(default_factory=dict)  # kind -> [count, first line]

    def add(self, kind: str, lineno: int) -> None:
        entry = self.counts.setdefault(kind, [0, lineno])
        entry[0] += 1

    def result(self) -> dict[str, tuple[int, int]]:
        return {kind: (count, line) for kind, (count, line) in self.counts.items()}


def parse_exact(data: bytes, name: str) -> MeshArrays:
    """Line by line: slow, but names the line of any error. Its memory is
    the arrays' (no Python object per vertex or corner), and a line is
    read token by token, so that one huge line costs no more than many."""
    elements = {"v": array("d"), "vn": array("d"), "vt": array("d")}
    corners = {"v": array("q"), "vt": array("q"), "vn": array("q")}
    polygon_sizes, polygon_material, polygon_group = array("q"), array("q"), array("q")
    names: dict[str, int] = {}
    name_lines: list[int] = []
    mtllibs: list[tuple[str, int]] = []
    free_form: dict[str, int] = {}
    dropped = _Dropped()
    tags = 0
    material, group = -1, 0
    for lineno, line in logical_lines(decode(data)):
        head = line.split(None, 1)
        if not head:
            continue
        tag, rest = head[0], head[1] if len(head) > 1 else ""
        if tag in elements:
            _element(elements[tag], tag, rest, name, lineno)
        elif tag == "f":
            counts = {k: len(elements[k]) // (2 if k == "vt" else 3) for k in elements}
            size = _polygon(rest, counts, corners, dropped, name, lineno)
            polygon_sizes.append(size)
            polygon_material.append(material)
            polygon_group.append(group)
        elif tag == "usemtl":
            material = _material_id(line, names, name_lines, lineno)
        elif tag == "mtllib":
            mtllibs += [(file, lineno) for file in mtllib_files(line)]
        elif tag == "s":
            group = _smoothing_group(line.split(), name, lineno)
        elif tag in FREE_FORM:
            free_form[tag] = free_form.get(tag, 0) + 1
        elif tag in SUBDIVISION_TAGS:
            tags += 1
        elif tag not in SKIPPED:
            raise MeshError(f"{name}: line {lineno}: unknown statement {short(tag)}")
    if not len(polygon_sizes):
        raise MeshError(f"{name}: no faces")
    sizes = np.frombuffer(polygon_sizes, np.int64)
    corner_ids = fan_triangles(sizes)
    per_triangle = np.repeat(np.arange(len(sizes)), sizes - 2)
    v, vt, vn = (np.frombuffer(corners[k], np.int64)[corner_ids] for k in ("v", "vt", "vn"))
    return MeshArrays(np.frombuffer(elements["v"], np.float64).reshape(-1, 3),
                   np.frombuffer(elements["vn"], np.float64).reshape(-1, 3),
                   np.frombuffer(elements["vt"], np.float64).reshape(-1, 2),
                   v, vn, vt, np.frombuffer(polygon_material, np.int64)[per_triangle],
                   np.frombuffer(polygon_group, np.int64)[per_triangle],
                   tuple(names), tuple(name_lines), tuple(mtllibs), free_form, dropped.result(),
                   tags)


def _element(out: array, tag: str, rest: str, name: str, lineno: int) -> None:
    """The numbers of a v, vn or vt line appended to `out`: v's first 3, vn's
    3, vt's u and v (0 where absent)."""
    least, most, take = {"v": (3, None, 3), "vn": (3, 3, 3), "vt": (1, 3, 2)}[tag]
    values, count = [], 0
    for match in _TOKEN.finditer(rest):
        value = parse_number(match.group())
        if value is None:
            raise MeshError(f"{name}: line {lineno}: bad number in {tag!r}")
        if not math.isfinite(value):
            raise MeshError(f"{name}: line {lineno}: {tag!r} needs finite numbers")
        count += 1
        if most is not None and count > most:
            break
        if count <= take:
            values.append(value)
    if count < least or (most is not None and count > most):
        need = {"v": "at least 3", "vn": "3", "vt": "1 to 3"}[tag]
        raise MeshError(f"{name}: line {lineno}: {tag!r} needs {need} finite numbers")
    out.extend(values + [0.0] * (take - len(values)))


def _polygon(rest: str, counts: dict[str, int], corners: dict[str, array], dropped: _Dropped,
             name: str, lineno: int) -> int:
    """The corners of an f line appended to `corners`; how many there are."""
    size = 0
    for match in _TOKEN.finditer(rest):
        v, vt, vn = _corner(match.group(), counts, dropped, name, lineno)
        corners["v"].append(v)
        corners["vt"].append(vt)
        corners["vn"].append(vn)
        size += 1
    if size < 3:
        raise MeshError(f"{name}: line {lineno}: a face needs at least 3 vertices")
    return size


def fan_triangles(sizes: np.ndarray) -> np.ndarray:
    """(T, 3) corner indices of polygons of `sizes` corners laid end to end,
    fan-triangulated: corners (0, j, j+1) for j = 1 .. n-2 of each."""
    tris = sizes - 2
    fan0 = np.repeat(np.cumsum(sizes) - sizes, tris)
    step = np.arange(int(tris.sum())) - np.repeat(np.cumsum(tris) - tris, tris)
    return np.stack([fan0, fan0 + step + 1, fan0 + step + 2], axis=1)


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


_MAX_GROUP = (1 << 63) - 1  # the groups are int64 arrays


def _smoothing_group(parts: list[str], name: str, lineno: int) -> int:
    value = parts[1] if len(parts) > 1 else "off"
    if value in ("off", "0"):
        return 0
    if value == "on":
        return 1
    group = parse_integer(value)
    if group is None or group < 0:
        raise MeshError(f"{name}: line {lineno}: bad smoothing group {short(value)}")
    if group > _MAX_GROUP:
        shown = value if len(value) <= 24 else value[:24] + "..."  # digits: parsed already
        raise MeshError(f"{name}: line {lineno}: smoothing group {shown} is past the largest "
                       "(2^63 - 1)")
    return group


_KINDS = (("v", "vertex"), ("vt", "texture"), ("vn", "normal"))


def _corner(token: str, counts: dict[str, int], dropped: _Dropped, name: str,
            lineno: int) -> tuple[int, int, int]:
    """(v, vt, vn) 0-based of a face corner, -1 for a vt or vn it has not;
    a vt or vn index out of range is dropped (counted), as other readers do."""
    fields = token.split("/")
    if len(fields) > 3 or not fields[0]:
        raise MeshError(f"{name}: line {lineno}: bad face corner {short(token)}")
    out = [-1, -1, -1]
    for k, (key, what) in enumerate(_KINDS):
        if k >= len(fields) or not fields[k]:
            continue
        index = _index(fields[k], counts[key], what, name, lineno)
        if index is None:
            if key == "v":
                shown = str(int(fields[k])) if len(fields[k]) <= QUOTE_LIMIT else \
                    fields[k][:QUOTE_LIMIT] + "..."  # digits only: parsed already
                raise MeshError(f"{name}: line {lineno}: {what} index {shown} out of range "
                               f"(1..{counts[key]})")
            dropped.add(what, lineno)
        else:
            out[k] = index
    return out[0], out[1], out[2]


def _index(text: str, count: int, what: str, name: str, lineno: int) -> int | None:
    """The 0-based index of an OBJ index (negative ones count back from the
    `count` defined so far); None when out of range."""
    i = parse_integer(text)
    if i is None:
        raise MeshError(f"{name}: line {lineno}: bad {what} index {short(text)}")
    resolved = i - 1 if i > 0 else count + i
    return resolved if i != 0 and 0 <= resolved < count else None


# --------------------------------------------------------------------------
# The fast parser

_SPACE, _NEWLINE, _SLASH, _HASH, _TAB = 32, 10, 47, 35, 9


def parse_fast(data: bytes) -> MeshArrays | None:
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
    v_index, vt_index, vn_index, tris_per_line, dropped = faces
    f_lines = np.flatnonzero(is_f)
    material = np.repeat(_state_at(rest.material_changes, f_lines, -1), tris_per_line)
    smoothing = np.repeat(_state_at(rest.smoothing_changes, f_lines, 0), tris_per_line)
    return MeshArrays(positions, normals, texcoords, v_index, vn_index, vt_index, material,
                   smoothing, tuple(rest.names), tuple(rest.name_lines), tuple(rest.mtllibs),
                   rest.free_form, {k: dropped[k] for k in ("texture", "normal") if k in dropped},
                   rest.subdivision_tags)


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
    subdivision_tags: int


def _rest_lines(data: bytes, arr: np.ndarray, starts, ends, mask) -> _Rest | None:
    """The state statements among the lines that are not v, vn, vt or f
    (usually few: usemtl, s, mtllib, g, o, blank lines), read one by one;
    None when one of them is anything else."""
    material_lines, materials, smoothing_lines, groups = [], [], [], []
    names: dict[str, int] = {}
    name_lines: list[int] = []
    mtllibs: list[tuple[str, int]] = []
    free_form: dict[str, int] = {}
    tags = 0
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
        elif tag in SUBDIVISION_TAGS:
            tags += 1
        elif tag not in SKIPPED:
            return None
    return _Rest((np.array(material_lines, np.int64), np.array(materials, np.int64)),
                 (np.array(smoothing_lines, np.int64), np.array(groups, np.int64)),
                 list(names), name_lines, mtllibs, free_form, tags)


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

    f_lines = np.flatnonzero(is_f)
    dropped: dict[str, tuple[int, int]] = {}

    def resolve(column: int, is_kind: np.ndarray, what: str | None = None):
        # Negative indices count back from the elements defined before the line.
        index = values[:, column]
        defined = np.repeat(np.cumsum(is_kind)[is_f], corners_per_line)
        resolved = np.where(index > 0, index - 1, defined + index)
        bad = (index == 0) | (resolved < 0) | (resolved >= defined)
        if not bad.any():
            return resolved
        if what is None:
            return None  # a vertex index: the exact parser names its line
        first = int(np.flatnonzero(bad)[0])
        line = f_lines[np.searchsorted(np.cumsum(corners_per_line), first, side="right")]
        dropped[what] = (int(np.count_nonzero(bad)), int(line) + 1)
        return np.where(bad, -1, resolved)

    v_index = resolve(0, is_v)
    vt_index = resolve(1, is_vt, "texture") if slashes >= 1 and not has_double else \
        np.full(total, -1)
    vn_index = resolve(per_corner - 1, is_vn, "normal") if slashes == 2 else np.full(total, -1)
    if v_index is None:
        return None
    corner_ids = fan_triangles(corners_per_line)
    return (v_index[corner_ids], vt_index[corner_ids], vn_index[corner_ids],
            corners_per_line - 2, dropped)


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
