"""PLY files (ASCII, binary little- and big-endian) -> MeshArrays. Our own
reader, vectorised: plyfile (the usual library) reads an element from
bytes in memory row by row in Python (measured: docs/performance.md,
"Mesh readers"), and sizes its arrays from the header's counts.

Read: the `vertex` element's x, y, z, its nx, ny, nz when it has all three,
its texture coordinates (u, v; s, t; or texture_u, texture_v) when it has
both; the `face` element's `vertex_indices` (or `vertex_index`) list, of
any size (fan-triangulated, as OBJ polygons); the vertex colours (red,
green, blue and alpha, or diffuse_red, ...), sRGB colours as 8-bit
files hold them (integers scaled by their type's range, floats as they
are; alpha linear). Face colours and any other property or element are
skipped (a warning names the face colours). The header's
counts are checked against the bytes the file holds before anything is
allocated, so a header that claims 10^12 vertices is refused at once.
"""

from __future__ import annotations

import math
import re
import struct
import warnings as python_warnings
from dataclasses import dataclass

import numpy as np

from ..text import is_count
from .arrays import MeshArrays, MeshError, mesh_arrays, short_name, srgb_to_linear
from .obj import fan_triangles

# Peak memory of a parse per byte of the file (measured in the tests): a
# binary face of 13 bytes (a uchar count and 3 int32 indices) becomes the
# faces and the gathering's index arrays, ~150 bytes; an ASCII file holds
# its numbers as float64 (8 bytes for 2 or more of text) beside the text.
PEAK_BYTES_PER_FILE_BYTE = 16
MAX_HEADER_BYTES = 1 << 20  # a header is a few hundred bytes; past this it is not PLY

_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2",
          "int16": "i2", "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4",
          "uint": "u4", "uint32": "u4", "float": "f4", "float32": "f4", "double": "f8",
          "float64": "f8"}
_STRUCT = {"i1": "b", "u1": "B", "i2": "h", "u2": "H", "i4": "i", "u4": "I"}
_FORMATS = {"ascii": None, "binary_little_endian": "<", "binary_big_endian": ">"}
_TEXCOORDS = (("u", "v"), ("s", "t"), ("texture_u", "texture_v"))
_COLOURS = {"red", "green", "blue", "diffuse_red", "diffuse_green", "diffuse_blue"}
_VERTEX_COLOURS = (("red", "green", "blue", "alpha"),
                   ("diffuse_red", "diffuse_green", "diffuse_blue", "diffuse_alpha"))
_END_HEADER = re.compile(rb"end_header[ \t]*(\r\n|\n|\r)")


@dataclass
class _Property:
    name: str
    type: str                 # NumPy type code without byte order, e.g. "f4"
    count_type: str | None    # a list's count type; None for a scalar


@dataclass
class _Element:
    name: str
    count: int
    properties: list[_Property]
    line: int


def parse(data: bytes, name: str, read_sibling=None) -> MeshArrays:
    """The PLY file `name` (for messages) of bytes `data`."""
    order, elements, body = _header(data, name)
    values: dict[str, dict[str, np.ndarray]] = {}
    at = body
    wanted = {"vertex": _vertex_properties, "face": lambda e: {_face_list(e, name)} - {None}}
    if order is None:
        tokens = _ascii_numbers(data[body:], name)
        at = 0
    for k, element in enumerate(elements):
        keep = wanted.get(element.name, lambda e: set())(element)
        try:
            if order is None:
                values[element.name], at = _ascii_element(tokens, at, element, keep, name)
            else:
                values[element.name], at = _binary_element(data, at, order, element, keep, name)
        except MeshError as exc:
            if k == 0 or "claims" not in str(exc) and "ends inside" not in str(exc):
                raise
            raise MeshError(f"{exc}; {_counts(elements[:k + 1])} claim more than the file "
                            "holds") from None
    try:
        return _mesh(elements, values, name)
    except MeshError as exc:
        if " vertices (a face needs at least 3)" not in str(exc) or order is None:
            raise
        raise MeshError(f"{exc}, or {_counts(elements)} claim more than the file holds (the "
                        "vertices took the faces' bytes)") from None


def _counts(elements: list[_Element]) -> str:
    """The header's counts, for a message: an earlier element's count may be
    the one that is too large, its rows taking the bytes the next needed."""
    return "the header's counts (" + ", ".join(f"{short_name(e.name)} {e.count:,}"
                                               for e in elements) + ")"


def _header(data: bytes, name: str):
    """(byte order or None for ASCII, the elements, where the body starts)."""
    if not data.startswith(b"ply") or data[3:4] not in (b"\n", b"\r"):
        raise MeshError(f"{name}: not a PLY file (it must begin with 'ply')")
    end = _END_HEADER.search(data, 0, MAX_HEADER_BYTES)
    if end is None:
        raise MeshError(f"{name}: no 'end_header' line in the first {MAX_HEADER_BYTES:,} bytes")
    text = data[:end.start()].decode("latin-1").replace("\r\n", "\n").replace("\r", "\n")
    order, elements = None, []
    fmt = None
    for lineno, line in enumerate(text.split("\n")[1:], start=2):
        parts = line.split()
        if not parts or parts[0] in ("comment", "obj_info"):
            continue
        where = f"{name}: header line {lineno}"
        if parts[0] == "format":
            if len(parts) != 3 or parts[1] not in _FORMATS or parts[2] != "1.0":
                raise MeshError(f"{where}: unknown format {short_name(' '.join(parts[1:]))} "
                               "(ascii, binary_little_endian or binary_big_endian 1.0)")
            fmt, order = parts[1], _FORMATS[parts[1]]
        elif parts[0] == "element":
            if len(parts) != 3 or not is_count(parts[2]):
                raise MeshError(f"{where}: 'element' needs a name and a count")
            elements.append(_Element(parts[1], int(parts[2]), [], lineno))
        elif parts[0] == "property":
            if not elements:
                raise MeshError(f"{where}: 'property' before any 'element'")
            elements[-1].properties.append(_property(parts, where))
        else:
            raise MeshError(f"{where}: unknown header line {short_name(parts[0])}")
    if fmt is None:
        raise MeshError(f"{name}: the header has no 'format' line")
    return order, elements, end.end()


def _property(parts: list[str], where: str) -> _Property:
    if len(parts) == 3 and parts[1] in _TYPES:
        return _Property(parts[2], _TYPES[parts[1]], None)
    if len(parts) == 5 and parts[1] == "list" and parts[2] in _TYPES and parts[3] in _TYPES:
        if _TYPES[parts[2]][0] == "f":
            raise MeshError(f"{where}: a list's count must be an integer type")
        return _Property(parts[4], _TYPES[parts[3]], _TYPES[parts[2]])
    raise MeshError(f"{where}: bad property line (property TYPE NAME, or property list "
                   "COUNT_TYPE TYPE NAME)")


def _vertex_properties(element: _Element) -> set[str]:
    names = {p.name for p in element.properties if p.count_type is None}
    keep = {"x", "y", "z"} & names
    if {"nx", "ny", "nz"} <= names:
        keep |= {"nx", "ny", "nz"}
    for names_rgba in _VERTEX_COLOURS:
        if set(names_rgba[:3]) <= names:
            keep |= set(names_rgba) & names
            break
    for u, v in _TEXCOORDS:
        if {u, v} <= names:
            return keep | {u, v}
    return keep


def _face_list(element: _Element, name: str) -> str | None:
    for p in element.properties:
        if p.name in ("vertex_indices", "vertex_index"):
            if p.count_type is None:
                raise MeshError(f"{name}: header line {element.line}: face property {p.name} "
                               "must be a list")
            if p.type[0] == "f":
                raise MeshError(f"{name}: header line {element.line}: face indices must be "
                               "integers")
            return p.name
    return None


# --------------------------------------------------------------------------
# Binary


def _binary_element(data: bytes, at: int, order: str, element: _Element, keep: set[str],
                    name: str) -> tuple[dict[str, np.ndarray], int]:
    """The kept properties of `element`'s rows from byte `at`, and where
    the element ends. Each row's layout is found first (one Python step a
    row only where list lengths vary), then each property gathered at once."""
    rows, props = element.count, element.properties
    if not props:  # rows of nothing: the grammar allows them, and they take no bytes
        return {}, at
    fixed = sum(np.dtype(p.count_type or p.type).itemsize for p in props)
    left = len(data) - at
    if rows and rows > left // fixed:
        raise MeshError(f"{name}: element {short_name(element.name)} claims {rows:,} rows, "
                       f"more than the {left:,} bytes after the header can hold")
    offsets = _row_offsets(data, at, order, element, name)  # (rows + 1,) and per property
    raw = np.frombuffer(data, np.uint8)
    out = {}
    for k, p in enumerate(props):
        if p.name not in keep:
            continue
        start = offsets[1][k]
        if p.count_type is None:
            out[p.name] = _gather(raw, start, np.dtype(order + p.type))
        else:
            counts = _gather(raw, start, np.dtype(order + p.count_type)).astype(np.int64)
            size = np.dtype(p.type).itemsize
            begin = start + np.dtype(p.count_type).itemsize
            item = np.repeat(begin, counts) + size * (
                np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts))
            out[p.name] = _gather(raw, item, np.dtype(order + p.type))
            out[p.name + "\ncounts"] = counts
    return out, int(offsets[0])


def _gather(raw: np.ndarray, starts: np.ndarray, dtype: np.dtype) -> np.ndarray:
    """Values of `dtype` at byte offsets `starts` (aligned or not)."""
    picked = raw[starts[:, None] + np.arange(dtype.itemsize)]
    return picked.view(dtype).reshape(len(starts)).astype(dtype.newbyteorder("="))


def _row_offsets(data: bytes, at: int, order: str, element: _Element, name: str):
    """(where the element ends, per property the byte offset of its value
    (a list: its count) in each row). Rows whose lists all have the first
    row's lengths are laid out at once; else row by row."""
    rows, props = element.count, element.properties
    if rows == 0:
        return at, [np.zeros(0, np.int64) for _ in props]
    lists = [k for k, p in enumerate(props) if p.count_type is not None]
    first = _walk(data, at, order, element, 1, name)
    row_size = first[0] - at
    starts = at + row_size * np.arange(rows, dtype=np.int64)
    offsets = [starts + (first[1][k][0] - at) for k in range(len(props))]
    if not lists:
        return at + row_size * rows, offsets
    if at + row_size * rows <= len(data):
        raw = np.frombuffer(data, np.uint8)
        same = all(
            (_gather(raw, offsets[k], np.dtype(order + props[k].count_type)) ==
             _gather(raw, first[1][k][:1], np.dtype(order + props[k].count_type))[0]).all()
            for k in lists)
        if same:
            return at + row_size * rows, offsets
    return _walk(data, at, order, element, rows, name)


def _walk(data: bytes, at: int, order: str, element: _Element, rows: int, name: str):
    """Row by row: (the end, per property its offset in each of `rows` rows)."""
    props = element.properties
    steps = []
    for p in props:
        if p.count_type is None:
            steps.append((np.dtype(p.type).itemsize, None, 0))
        else:
            steps.append((np.dtype(p.count_type).itemsize, order + _STRUCT[p.count_type],
                          np.dtype(p.type).itemsize))
    offsets = [np.empty(rows, np.int64) for _ in props]
    size = len(data)
    for row in range(rows):
        for k, (width, count_format, item) in enumerate(steps):
            offsets[k][row] = at
            if at + width > size:
                _cut_short(element, row, name)
            if count_format is not None:
                count = struct.unpack_from(count_format, data, at)[0]
                if count < 0:
                    raise MeshError(f"{name}: element {short_name(element.name)} row {row:,}: "
                                   f"negative list length {count}")
                at += count * item
            at += width
    if at > size:
        _cut_short(element, rows - 1, name)
    return at, offsets


def _cut_short(element: _Element, row: int, name: str):
    raise MeshError(f"{name}: the file ends inside element {short_name(element.name)} "
                   f"(row {row:,} of {element.count:,})")


# --------------------------------------------------------------------------
# ASCII


def _ascii_numbers(body: bytes, name: str) -> np.ndarray:
    """Every number of the body, in order, as float64."""
    # Any line end (CR alone too) and tab separates numbers: none may fuse.
    text = body.replace(b"\r", b" ").replace(b"\t", b" ")
    tokens = len(text.split())
    if tokens == 0:  # NumPy reads a lone newline as -1
        return np.zeros(0)
    try:
        with python_warnings.catch_warnings():
            python_warnings.simplefilter("ignore")  # older NumPy warns where newer raises
            numbers = np.fromstring(text, np.float64, sep=" ")
    except ValueError:
        numbers = None
    if numbers is None or len(numbers) != tokens:
        at, bad = next((k, t) for k, t in enumerate(text.split()) if _not_number(t))
        raise MeshError(f"{name}: number {at:,} of the data is not a number: {short_name(bad)}")
    return numbers


def _not_number(token: bytes) -> bool:
    try:
        float(token)
    except ValueError:
        return True
    return b"_" in token


def _ascii_element(tokens: np.ndarray, at: int, element: _Element, keep: set[str], name: str):
    """The kept properties of `element` from number `at`, and where it ends."""
    rows, props = element.count, element.properties
    if not props:  # rows of nothing take no numbers
        return {}, at
    left = len(tokens) - at
    if rows and rows > left // len(props):
        raise MeshError(f"{name}: element {short_name(element.name)} claims {rows:,} rows, "
                       f"more than the {left:,} numbers after the header can hold")
    end, columns = _ascii_layout(tokens, at, element, name)
    out = {}
    for k, p in enumerate(props):
        if p.name not in keep:
            continue
        if p.count_type is None:
            # Held at the declared precision, so that ASCII and binary copies agree.
            out[p.name] = tokens[columns[k]].astype(p.type) if p.type[0] == "f" else \
                tokens[columns[k]]
            continue
        counts = tokens[columns[k]].astype(np.int64)  # checked by the layout
        item = np.repeat(columns[k] + 1, counts) + (
            np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts))
        out[p.name] = tokens[item]
        out[p.name + "\ncounts"] = counts
    return out, end


def _ascii_layout(tokens: np.ndarray, at: int, element: _Element, name: str):
    """(where the element ends, per property the position of its number (a
    list: its count) in each row): at once when every row's lists have the
    first row's lengths, else row by row."""
    rows, props = element.count, element.properties
    if rows == 0:
        return at, [np.zeros(0, np.int64) for _ in props]
    end, first = _ascii_walk(tokens, at, element, 1, name)
    width = end - at
    starts = width * np.arange(rows, dtype=np.int64)
    columns = [starts + first[k][0] for k in range(len(props))]
    lists = [k for k, p in enumerate(props) if p.count_type is not None]
    if at + width * rows <= len(tokens) and all(
            (tokens[columns[k]] == tokens[first[k][0]]).all() for k in lists):
        return at + width * rows, columns
    return _ascii_walk(tokens, at, element, rows, name)


def _ascii_walk(tokens: np.ndarray, at: int, element: _Element, rows: int, name: str):
    """Row by row: (the end, per property its number's position in each row)."""
    props = element.properties
    columns = [np.empty(rows, np.int64) for _ in props]
    size = len(tokens)
    for row in range(rows):
        for k, p in enumerate(props):
            if at >= size:
                raise MeshError(f"{name}: the file ends inside element "
                               f"{short_name(element.name)} (row {row:,} of {element.count:,})")
            columns[k][row] = at
            if p.count_type is not None:
                at += _list_length(tokens[at], element, row, name)
            at += 1
    if at > size:
        raise MeshError(f"{name}: the file ends inside element {short_name(element.name)}")
    return at, columns


def _list_length(value: float, element: _Element, row: int, name: str) -> int:
    if not (math.isfinite(value) and value >= 0 and value == int(value)):
        raise MeshError(f"{name}: element {short_name(element.name)} row {row:,}: bad list "
                       f"length {short_name(repr(float(value)))}")
    return int(value)


# --------------------------------------------------------------------------


def _mesh(elements: list[_Element], values: dict, name: str) -> MeshArrays:
    by_name = {e.name: e for e in elements}
    vertex, face = by_name.get("vertex"), by_name.get("face")
    if vertex is None or not {"x", "y", "z"} <= set(values.get("vertex", {})):
        raise MeshError(f"{name}: no 'vertex' element with x, y and z")
    if face is None or _face_list(face, name) is None:
        raise MeshError(f"{name}: no 'face' element with vertex_indices: a point cloud has "
                       "nothing to render")
    v = values["vertex"]
    positions = np.stack([v["x"], v["y"], v["z"]], axis=1).astype(np.float64)
    normals = np.stack([v["nx"], v["ny"], v["nz"]], axis=1).astype(np.float64) \
        if "nx" in v else None
    texcoords = next((np.stack([v[a], v[b]], axis=1).astype(np.float64)
                      for a, b in _TEXCOORDS if a in v), None)
    key = _face_list(face, name)
    counts = values["face"][key + "\ncounts"]
    indices = values["face"][key]
    if indices.dtype.kind == "f":  # ASCII: read as float64, must be integers
        bad = ~np.isfinite(indices) | (indices != np.round(indices))
        if bad.any():
            raise MeshError(f"{name}: face indices must be integers")
    small = counts < 3
    if small.any():
        raise MeshError(f"{name}: face {int(np.flatnonzero(small)[0]):,} has "
                       f"{int(counts[small][0])} vertices (a face needs at least 3)")
    # In range before the cast: an ASCII index of 1e20 would wrap in int64.
    bad = (indices < 0) | (indices >= len(positions))
    if bad.any():
        first = int(np.flatnonzero(bad)[0])
        row = int(np.searchsorted(np.cumsum(counts), first, side="right"))
        value = indices[first]
        shown = f"{int(value):,}" if abs(value) < 2 ** 63 else f"{float(value):g}"
        raise MeshError(f"{name}: face {row:,}: vertex index {shown} out of "
                       f"range (0..{len(positions) - 1:,})")
    indices = indices.astype(np.int64)
    triangles = indices[fan_triangles(counts)]
    warnings = ()
    colours = sorted(_COLOURS & {p.name for p in face.properties})
    if colours:
        warnings = (f"{name}: face colours ({', '.join(colours)}) ignored: faces take the "
                    "vertex colours and the material",)
    return mesh_arrays(positions, triangles, name, normals=normals, texcoords=texcoords,
                       warnings=warnings, colours=_colours(vertex, v))


def _colours(vertex: _Element, v: dict) -> np.ndarray | None:
    """(V, 4) linear RGBA of the vertex colours, or None without them:
    integers scaled by their type's range, the colour decoded from sRGB
    (what 8-bit colour in a file means), alpha linear; each clamped to [0, 1]."""
    types = {p.name: p.type for p in vertex.properties}
    for names in _VERTEX_COLOURS:
        if all(n in v for n in names[:3]):
            break
    else:
        return None
    channels = []
    for n in names:
        if n not in v:
            channels.append(np.ones(len(v[names[0]])))
            continue
        value = np.asarray(v[n], np.float64)
        code = types[n]
        if code[0] in "iu":
            value = value / float(np.iinfo(np.dtype(code)).max)
        channels.append(np.clip(value, 0.0, 1.0))
    rgba = np.stack(channels, axis=1)
    rgba[:, :3] = srgb_to_linear(rgba[:, :3])
    return rgba
