"""STL files (ASCII and binary) -> MeshArrays. Our own reader: the format is
small, and NumPy reads a binary file in one call.

Binary: an 80-byte header, a little-endian uint32 triangle count, then 50
bytes a triangle (a normal, three vertices, float32 each, and a 2-byte
attribute). Some binary files begin their header with "solid", so the size
decides: a file of exactly 84 + 50 * count bytes is binary; else one that
begins with "solid" is ASCII; else it is binary with bytes left over past
its triangles (ignored, with a warning) or cut short (an error).

ASCII: `solid NAME`, then facets `facet normal nx ny nz` / `outer loop` /
three `vertex x y z` / `endloop` / `endfacet`, then `endsolid NAME`; several
solids may follow one another; keywords in any case. Anything else is an
error naming its line.

The facet normals are ignored (they are often zero or stale): the winding
gives the geometric normal, as for OBJ faces. The attribute bytes (some
tools' colours) are ignored. STL has no shared vertices: corners at exactly
the same coordinates are joined into one vertex, so that computed smooth
normals (`smooth = true` or a crease angle) can average across faces.
"""

from __future__ import annotations

import re

import numpy as np

from .arrays import MeshArrays, MeshError, check_finite, mesh_arrays

HEADER_BYTES = 80
TRIANGLE_BYTES = 50
# Peak memory of a parse per byte of the file (measured in the tests):
# binary, 50 bytes a triangle -> float64 corners (72), the joining's sort and
# its inverse (~100) and the faces (24); ASCII, ~250 bytes a facet -> the
# matched numbers as bytes objects (~9 x 40) and the same arrays.
PEAK_BYTES_PER_FILE_BYTE = 8

_BINARY = np.dtype([("normal", "<f4", 3), ("corners", "<f4", (3, 3)), ("attribute", "<u2")])
_NUMBER = rb"([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)"
_TRIPLE = rb"\s+" + rb"\s+".join([_NUMBER] * 3)
_FACET = re.compile(rb"\s*facet\s+normal" + rb"\s+\S+" * 3 + rb"\s+outer\s+loop"
                    + (rb"\s+vertex" + _TRIPLE) * 3 + rb"\s+endloop\s+endfacet(?=\s|$)",
                    re.IGNORECASE)
_SOLID = re.compile(rb"\s*solid(?:[ \t][^\r\n]*)?(?=[\r\n]|$)", re.IGNORECASE)
_END_SOLID = re.compile(rb"\s*endsolid(?:[ \t][^\r\n]*)?(?=[\r\n]|$)", re.IGNORECASE)
# Blanks, and the NUL bytes some exporters pad an ASCII file's end with
_SPACE = re.compile(rb"[\s\x00]*")
UTF8_BOM = b"\xef\xbb\xbf"


def parse(data: bytes, name: str, read_sibling=None) -> MeshArrays:
    """The STL file `name` (for messages) of bytes `data`."""
    if len(data) >= HEADER_BYTES + 4:
        count = int.from_bytes(data[HEADER_BYTES:HEADER_BYTES + 4], "little")
        expected = HEADER_BYTES + 4 + TRIANGLE_BYTES * count
        if expected == len(data):
            return _binary(data, count, name, ())
    text = data[len(UTF8_BOM):] if data.startswith(UTF8_BOM) else data  # an editor's mark
    if _SOLID.match(text):
        try:
            return _ascii(text, name)
        except MeshError:
            if len(data) < HEADER_BYTES + 4 or _looks_like_text(data):
                raise
            # A binary file whose header begins with "solid", cut short or grown:
            # said as such below.
    if len(data) < HEADER_BYTES + 4:
        raise MeshError(f"{name}: {len(data)} bytes: too short for a binary STL (84 bytes of "
                       "header and count), and not ASCII STL (no 'solid' at the start)")
    if expected > len(data):
        raise MeshError(f"{name}: binary STL cut short: its header counts {count:,} triangles "
                       f"({expected:,} bytes), the file has {len(data):,}")
    extra = len(data) - expected
    return _binary(data, count, name, (f"{name}: {extra:,} bytes past the {count:,} triangles "
                                       "its header counts ignored",))


def _binary(data: bytes, count: int, name: str, warnings: tuple[str, ...]) -> MeshArrays:
    triangles = np.frombuffer(data, _BINARY, count, HEADER_BYTES + 4)
    # A signalling NaN (any bytes may be) raises the invalid flag as it is
    # widened; non-finite corners are refused after, in one line.
    with np.errstate(invalid="ignore"):
        corners = triangles["corners"].reshape(-1, 3).astype(np.float64)
    return _mesh(corners, name, warnings)


def _ascii(data: bytes, name: str) -> MeshArrays:
    """Solid after solid, facet after facet, each matched whole; the first
    text that is not one names its line."""
    numbers: list[tuple[bytes, ...]] = []
    at, size = 0, len(data)
    while True:
        solid = _SOLID.match(data, at)
        if solid is None:
            if _SPACE.match(data, at).end() == size and numbers:
                break
            raise MeshError(f"{name}: line {_line(data, at)}: expected 'solid' (ASCII STL)")
        at = solid.end()
        while (facet := _FACET.match(data, at)) is not None:
            numbers.append(facet.groups())
            at = facet.end()
        end = _END_SOLID.match(data, at)
        if end is None:
            rest = _SPACE.match(data, at).end()
            what = "ends before 'endsolid'" if rest == size else \
                "expected a facet (facet normal / outer loop / 3 vertex / endloop / endfacet) " \
                "or 'endsolid'"
            raise MeshError(f"{name}: line {_line(data, rest)}: {what}")
        at = end.end()
        if _SPACE.match(data, at).end() == size:
            break
    if not numbers:
        raise MeshError(f"{name}: no faces")
    corners = np.array(numbers, dtype=np.bytes_).astype(np.float64).reshape(-1, 3)
    return _mesh(corners, name, ())


def _line(data: bytes, at: int) -> int:
    return data.count(b"\n", 0, at) + 1


_TEXT = bytes(range(32, 127)) + b"\t\n\r\f\v"


def _looks_like_text(data: bytes) -> bool:
    """Whether the bytes after the 80-byte header are text (binary
    triangles hold float32 bytes, nearly never all printable)."""
    return not data[HEADER_BYTES:HEADER_BYTES + 1024].translate(None, _TEXT)


def _mesh(corners: np.ndarray, name: str, warnings: tuple[str, ...]) -> MeshArrays:
    """Corners (3T, 3) joined where their coordinates are equal."""
    if len(corners) == 0:
        raise MeshError(f"{name}: no faces")
    check_finite(corners.reshape(-1, 9), name, "vertex coordinates", row="triangle")
    positions, inverse = np.unique(corners, axis=0, return_inverse=True)
    return mesh_arrays(positions, inverse.reshape(-1, 3), name, warnings=warnings)
