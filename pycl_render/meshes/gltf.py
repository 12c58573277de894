"""glTF 2.0 files (the JSON form, with external or data: URI buffers, and
the binary GLB container) -> MeshArrays and the Phong materials they bring. Our own
reader over the standard json module: pygltflib (the usual library) turns
bad input into TypeError, AttributeError or OverflowError and coerces
types silently, and reads no accessor data, which is most of the work.

Read: the default scene (`scene`, else scene 0) and its node trees, each
node's transform (`matrix`, or translation, rotation and scale) applied
down the tree and baked into the positions (normals by the inverse
transpose; a mirroring transform keeps the faces' winding); each mesh
primitive of mode 4 (triangles), indexed or not, its POSITION, NORMAL,
TEXCOORD_0, TEXCOORD_1, COLOR_0 and TANGENT (kept per primitive: one
without them loses them alone), from
accessors of any component type, strided or not, normalised integers as
the specification scales them. Other primitive modes, morph targets and
skins are skipped with a warning; sparse accessors and required
extensions other than KHR_mesh_quantization,
KHR_materials_emissive_strength and KHR_texture_transform are refused.
glTF's texture v runs down the image; this renderer's runs up
(docs/scene-format.md, "Textures"): v is read as 1 - v, and a texture
transform is turned into that convention.

Materials (pbrMetallicRoughness, mapped to the Phong model; each texture
read, not decoded: the scene decodes it):
- diffuse kd = baseColorFactor's RGB (alpha ignored), its map the
  baseColorTexture;
- emission Ke = emissiveFactor (times KHR_materials_emissive_strength),
  its map the emissiveTexture: a material whose emissiveTexture cannot be
  used glows nowhere (the texture says where it glows);
- shininess n = 2 / max(r^4, 1e-4) - 2, at least 1, r = roughnessFactor
  (times the metallicRoughnessTexture's G channel, its map):
  glTF's alpha is r^2 (specification, appendix B), and a Blinn-Phong
  exponent n matches a microfacet distribution of width alpha when
  n = 2 / alpha^2 - 2 (Walter et al., "Microfacet Models for Refraction
  through Rough Surfaces", EGSR 2007, section 5.2);
- specular ks = 0.04 grey, the reflectance the specification gives a
  dielectric (F0 = 0.04), or KHR_materials_specular's dielectric F0 with
  its specularColorTexture as its map; metallicFactor is ignored (a
  metal's colour is in its reflections, which a Phong model without an
  environment lacks);
- the shading normal through the normalTexture (with its scale), in the
  frame of TANGENT, else of tangents the scene computes (tangents.py).
Primitives without a material take the scene's default (index -1).
"""

from __future__ import annotations

import base64
import binascii
import dataclasses
import json
import math
import re
import urllib.parse
from collections.abc import Callable

import numpy as np

from ..files import ReadError
from ..limits import MAX_MAP_SCALE
from ..resources import available_host_bytes, gib
from ..text import display, quoted
from .arrays import (
    PEAK_BYTES_PER_TRIANGLE,
    FileMaterial,
    FileTexture,
    MeshArrays,
    MeshError,
    check_finite,
    mesh_arrays,
    without_map,
)
from .tangents import world_tangents

# Peak memory of a parse per byte read (the file, its buffers and images),
# measured in the tests: the worst is uint8 indices, a byte each becoming
# an int64 in the faces (8) and its share of the per-triangle arrays.
PEAK_BYTES_PER_FILE_BYTE = 32
# A loaded triangle's bytes, beside the parse's, and the placed copy's: a
# node tree may place one mesh many times, and those copies are checked
# against the memory available before any is made.
LOADED_BYTES_PER_TRIANGLE = PEAK_BYTES_PER_TRIANGLE + 100
DATA_URI_MAX_BYTES = 1 << 28  # decoded; a data: URI is base64 inside the JSON
MAX_NODE_DEPTH = 1024
SUPPORTED_REQUIRED = {"KHR_mesh_quantization", "KHR_materials_emissive_strength",
                      "KHR_texture_transform"}
MAX_TRANSFORM = 1e12  # of a texture transform's offset and scale
SPECULAR = (0.04, 0.04, 0.04)
# Primitives with COLOR_0 and no material take the specification's default
# material (base colour 1, roughness 1), which the colours then tint.
WHITE = "vertex colours"
WHITE_MATERIAL = FileMaterial("default (vertex colours)", (1.0, 1.0, 1.0), SPECULAR, 1.0)
GLB_MAGIC, JSON_CHUNK, BIN_CHUNK = b"glTF", 0x4E4F534A, 0x004E4942

_COMPONENTS = {5120: "i1", 5121: "u1", 5122: "<i2", 5123: "<u2", 5125: "<u4", 5126: "<f4"}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
# Normalised integers to floats, as the specification decodes them:
# signed max(c / (2^(n-1) - 1), -1), unsigned c / (2^n - 1).
_NORMALISE = {"i1": 127.0, "u1": 255.0, "<i2": 32767.0, "<u2": 65535.0}
_SCHEME = re.compile(r"[A-Za-z][A-Za-z0-9+.-]*:")


class _Reader:
    def __init__(self, doc: dict, name: str, glb_bin: bytes | None, read_sibling, size: int):
        self.doc, self.name, self.glb_bin, self.read_sibling = doc, name, glb_bin, read_sibling
        self.bytes_read = size
        self.buffers: dict[int, bytes] = {}
        self.images: dict[int, tuple[bytes, str]] = {}  # read once, however many use one
        self.blend_warned = False
        self.warnings: list[str] = []

    def fail(self, message: str):
        raise MeshError(f"{self.name}: {message}")

    # -- the JSON, checked as it is read -----------------------------------

    def array(self, key: str) -> list:
        value = self.doc.get(key, [])
        if not isinstance(value, list):
            self.fail(f"'{key}' must be an array")
        return value

    def item(self, key: str, index, where: str) -> dict:
        items = self.array(key)
        if not _is_int(index) or not 0 <= index < len(items):
            self.fail(f"{where}: {key} index {_shown(index)} out of range "
                      f"(0..{len(items) - 1})")
        value = items[index]
        if not isinstance(value, dict):
            self.fail(f"{key} {index} must be an object")
        return value

    def integer(self, obj: dict, key: str, where: str, default=None, least: int = 0) -> int:
        value = obj.get(key, default)
        if not _is_int(value) or value < least:
            self.fail(f"{where}: '{key}' must be an integer of at least {least}, "
                      f"not {_shown(value)}")
        return value

    def numbers(self, obj: dict, key: str, size: int, where: str, default) -> tuple:
        value = obj.get(key, default)
        if not isinstance(value, list) or len(value) != size or not all(
                _is_number(v) and math.isfinite(v) for v in value):
            self.fail(f"{where}: '{key}' must be {size} finite numbers")
        return tuple(float(v) for v in value)

    # -- buffers -----------------------------------------------------------

    def buffer(self, index: int, where: str) -> bytes:
        if index not in self.buffers:
            info = self.item("buffers", index, where)
            where = f"buffer {index}"
            length = self.integer(info, "byteLength", where, least=1)
            uri = info.get("uri")
            if uri is None:
                if index != 0 or self.glb_bin is None:
                    self.fail(f"{where}: no 'uri', and no GLB binary chunk")
                data = self.glb_bin
            else:
                data = self.uri_bytes(uri, where)
            if len(data) < length:
                self.fail(f"{where}: byteLength {length:,}, but it holds {len(data):,} bytes")
            self.buffers[index] = data[:length]
        return self.buffers[index]

    def uri_bytes(self, uri, where: str) -> bytes:
        if not isinstance(uri, str) or not uri:
            self.fail(f"{where}: 'uri' must be a non-empty string")
        if uri.startswith("data:"):
            return self.data_uri(uri, where)
        if _SCHEME.match(uri):
            self.fail(f"{where}: uri {quoted(uri, 40)}: only relative file paths and data: "
                      "URIs are read")
        if self.read_sibling is None:
            self.fail(f"{where}: uri {quoted(uri, 40)}: an external file, and nothing to "
                      "read it with")
        path = urllib.parse.unquote(uri)
        try:
            data = self.read_sibling(path)
        except ReadError as exc:
            self.fail(f"{where}: {display(path)}: {exc}")
        except FileNotFoundError:
            self.fail(f"{where}: {display(path)}: no such file")
        except OSError as exc:
            self.fail(f"{where}: {display(path)}: cannot read: {exc.strerror or exc}")
        self.bytes_read += len(data)
        return data

    def data_uri(self, uri: str, where: str) -> bytes:
        head, comma, body = uri.partition(",")
        if not comma:
            self.fail(f"{where}: a data: URI without a comma")
        if len(body) // 4 * 3 > DATA_URI_MAX_BYTES:
            self.fail(f"{where}: a data: URI of more than {DATA_URI_MAX_BYTES:,} bytes "
                      "(keep large buffers in a .bin file or a .glb)")
        try:
            if head.endswith(";base64"):
                return base64.b64decode(body, validate=True)
            return urllib.parse.unquote_to_bytes(body)
        except (binascii.Error, ValueError):
            self.fail(f"{where}: bad base64 in its data: URI")

    # -- accessors ---------------------------------------------------------

    def accessor(self, index, where: str, kinds: tuple[str, ...]) -> np.ndarray:
        """The accessor's elements as float64 (count, width), or int64 for
        SCALAR integer data (indices)."""
        info = self.item("accessors", index, where)
        where = f"accessor {index}"
        kind = info.get("type")
        if kind not in kinds:
            self.fail(f"{where}: type {_shown(kind)}, expected {' or '.join(kinds)}")
        component = info.get("componentType")
        if not _is_int(component) or component not in _COMPONENTS:
            self.fail(f"{where}: componentType {_shown(component)} is not one glTF allows")
        if "sparse" in info:
            self.fail(f"{where}: sparse accessors are not supported")
        count = self.integer(info, "count", where, least=1)
        normalized = info.get("normalized", False)
        if not isinstance(normalized, bool):
            self.fail(f"{where}: 'normalized' must be true or false")
        dtype, width = np.dtype(_COMPONENTS[component]), _WIDTH[kind]
        element = dtype.itemsize * width
        if "bufferView" not in info:  # all zeros, by the specification
            if count * element > 16 * self.bytes_read:
                self.fail(f"{where}: {count:,} elements of zeros, more than the file can mean")
            raw = np.zeros((count, width), dtype)
        else:
            raw = self.view_elements(info, where, dtype, width, count)
        if normalized:
            if _COMPONENTS[component] not in _NORMALISE:
                self.fail(f"{where}: 'normalized' is for 8- and 16-bit integers only")
            values = np.maximum(raw / _NORMALISE[_COMPONENTS[component]], -1.0)
        elif kind == "SCALAR" and dtype.kind in "iu":
            return raw[:, 0].astype(np.int64)
        else:
            values = raw.astype(np.float64)
        return values

    def view_elements(self, info: dict, where: str, dtype, width: int, count: int):
        view_index = info["bufferView"]
        raw = np.frombuffer(self.view(view_index, where), np.uint8)
        view = self.item("bufferViews", view_index, where)
        element = dtype.itemsize * width
        stride = self.integer(view, "byteStride", f"bufferView {view_index}", element,
                              least=element) if "byteStride" in view else element
        offset = self.integer(info, "byteOffset", where, 0)
        end = offset + stride * (count - 1) + element
        if end > len(raw):
            self.fail(f"{where}: its {count:,} elements need bytes {offset:,}..{end:,} of "
                      f"bufferView {view_index}, which has {len(raw):,}")
        rows = np.lib.stride_tricks.as_strided(raw[offset:], (count, element), (stride, 1))
        return np.ascontiguousarray(rows).view(dtype.newbyteorder("<")).reshape(count, width)

    def view(self, view_index, where: str) -> memoryview:
        """The bytes of bufferView `view_index` (checked to lie in its
        buffer), without a copy."""
        view = self.item("bufferViews", view_index, where)
        vwhere = f"bufferView {view_index}"
        data = self.buffer(self.integer(view, "buffer", vwhere), vwhere)
        offset = self.integer(view, "byteOffset", vwhere, 0)
        length = self.integer(view, "byteLength", vwhere, least=1)
        if offset + length > len(data):
            self.fail(f"{vwhere}: bytes {offset:,}..{offset + length:,} lie past the end of "
                      f"its buffer ({len(data):,} bytes)")
        return memoryview(data)[offset:offset + length]

    def view_bytes(self, view_index, where: str) -> bytes:
        return bytes(self.view(view_index, where))

def parse(data: bytes, name: str, read_sibling: Callable[[str], bytes] | None = None
          ) -> MeshArrays:
    """The glTF or GLB file `name` (for messages) of bytes `data`; files it
    names are read through `read_sibling(relative path)`."""
    try:
        with np.errstate(all="ignore"):  # overflow is found as non-finite numbers, and named
            return _parse(data, name, read_sibling)
    except MemoryError:
        raise MeshError(f"{name}: not enough memory to read it") from None


def _parse(data: bytes, name: str, read_sibling) -> MeshArrays:
    glb_bin = None
    if data.startswith(GLB_MAGIC):
        text, glb_bin = _glb_chunks(data, name)
    else:
        text = data
    doc = _json(text, name)
    reader = _Reader(doc, name, glb_bin, read_sibling, len(data))
    _check_asset(reader)
    instances = _instances(reader)
    blocks, materials = _primitives(reader, instances)
    return _assemble(reader, blocks, materials)


def _glb_chunks(data: bytes, name: str) -> tuple[bytes, bytes | None]:
    if len(data) < 20:
        raise MeshError(f"{name}: a GLB file cut short ({len(data)} bytes)")
    version, length = int.from_bytes(data[4:8], "little"), int.from_bytes(data[8:12], "little")
    if version != 2:
        raise MeshError(f"{name}: GLB version {version}; this reader reads glTF 2.0")
    if length > len(data):
        raise MeshError(f"{name}: GLB cut short: its header says {length:,} bytes, the file "
                       f"has {len(data):,}")
    chunks, at = [], 12
    while at + 8 <= length:
        size = int.from_bytes(data[at:at + 4], "little")
        kind = int.from_bytes(data[at + 4:at + 8], "little")
        if at + 8 + size > length:
            raise MeshError(f"{name}: GLB chunk at byte {at:,} ({size:,} bytes) runs past the "
                           f"file's {length:,}")
        chunks.append((kind, data[at + 8:at + 8 + size]))
        at += 8 + size
    if not chunks or chunks[0][0] != JSON_CHUNK:
        raise MeshError(f"{name}: GLB without a JSON chunk first")
    binary = chunks[1][1] if len(chunks) > 1 and chunks[1][0] == BIN_CHUNK else None
    return chunks[0][1], binary


def _json(text: bytes, name: str) -> dict:
    if text.startswith(b"\xef\xbb\xbf"):
        text = text[3:]

    def no_constants(token):
        raise ValueError(f"{token} is not JSON")

    try:
        doc = json.loads(text.decode("utf-8"), parse_constant=no_constants)
    except UnicodeDecodeError as exc:
        raise MeshError(f"{name}: not UTF-8 JSON (byte {exc.start:,})") from None
    except json.JSONDecodeError as exc:
        raise MeshError(f"{name}: bad JSON at line {exc.lineno}, column {exc.colno}: "
                       f"{exc.msg}") from None
    except (ValueError, RecursionError) as exc:
        raise MeshError(f"{name}: bad JSON: {str(exc)[:60] or 'nested too deeply'}") from None
    if not isinstance(doc, dict):
        raise MeshError(f"{name}: not a glTF file (its JSON is not an object)")
    return doc


def _check_asset(reader: _Reader) -> None:
    asset = reader.doc.get("asset")
    version = asset.get("version") if isinstance(asset, dict) else None
    if not isinstance(version, str) or not version.startswith("2."):
        reader.fail(f"asset.version {_shown(version)}: this reader reads glTF 2.0")
    required = reader.array("extensionsRequired")
    missing = [e for e in required if not isinstance(e, str) or e not in SUPPORTED_REQUIRED]
    if missing:
        reader.fail(f"requires the extension {quoted(str(missing[0]), 40)}, which this "
                    "reader does not support")


def _instances(reader: _Reader) -> list[tuple[int, np.ndarray, int]]:
    """(mesh, world matrix, node) for each node with a mesh in the default scene's trees."""
    scenes = reader.array("scenes")
    index = reader.doc.get("scene", 0)
    if not scenes:
        reader.fail("no scenes to render")
    scene = reader.item("scenes", index, "scene")
    roots = scene.get("nodes", [])
    if not isinstance(roots, list):
        reader.fail(f"scene {index}: 'nodes' must be an array")
    out, seen = [], set()
    stack = [(root, np.eye(4), 0) for root in reversed(roots)]
    while stack:
        node_index, parent, depth = stack.pop()
        node = reader.item("nodes", node_index, f"scene {index}")
        if node_index in seen:
            reader.fail(f"node {node_index} is reached twice (the node hierarchy must be "
                        "trees)")
        if depth > MAX_NODE_DEPTH:
            reader.fail(f"node {node_index}: nested more than {MAX_NODE_DEPTH} deep")
        seen.add(node_index)
        world = parent @ _local_matrix(reader, node, f"node {node_index}")
        if "mesh" in node:
            if not _is_int(node["mesh"]):
                reader.fail(f"node {node_index}: 'mesh' must be an index, not "
                            f"{_shown(node['mesh'])}")
            if "skin" in node:
                reader.warnings.append(f"{reader.name}: node {node_index}: its skin is "
                                       "ignored (the mesh renders in its bind pose)")
            out.append((node["mesh"], world, node_index))
        children = node.get("children", [])
        if not isinstance(children, list):
            reader.fail(f"node {node_index}: 'children' must be an array")
        stack += [(child, world, depth + 1) for child in reversed(children)]
    return out


def _local_matrix(reader: _Reader, node: dict, where: str) -> np.ndarray:
    if "matrix" in node:
        values = reader.numbers(node, "matrix", 16, where, None)
        return np.array(values).reshape(4, 4).T  # column-major
    t = reader.numbers(node, "translation", 3, where, [0, 0, 0])
    x, y, z, w = reader.numbers(node, "rotation", 4, where, [0, 0, 0, 1])
    s = reader.numbers(node, "scale", 3, where, [1, 1, 1])
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if norm == 0:
        reader.fail(f"{where}: 'rotation' must be a unit quaternion")
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    rotation = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    m = np.eye(4)
    m[:3, :3] = rotation * np.array(s)
    m[:3, 3] = t
    return m


def _primitives(reader: _Reader, instances):
    """The blocks (positions, normals, texcoords, faces, material) of every
    instance's triangle primitives, and the materials they use."""
    cache: dict[int, list] = {}
    material_ids: dict[int, int] = {}
    skipped: dict[int, int] = {}
    total = 0
    for mesh_index, _, node_index in instances:
        if mesh_index not in cache:
            cache[mesh_index] = _mesh_primitives(reader, mesh_index, f"node {node_index}",
                                                 skipped)
        total += sum(len(p[3]) for p in cache[mesh_index])
    _check_memory(reader, total)
    if skipped:
        kinds = ", ".join(f"{count} {kind}" for kind, count in sorted(skipped.items()))
        reader.warnings.append(f"{reader.name}: primitives skipped: only triangles with "
                               f"POSITION render ({kinds})")
    blocks = []
    for mesh_index, world, node in instances:
        for positions, normals, texcoords, faces, material, colours, texcoords1, tangents in \
                cache[mesh_index]:
            if material is None and colours is not None:  # glTF's default material: white
                material = WHITE
            local = -1 if material is None else material_ids.setdefault(material,
                                                                        len(material_ids))
            placed = _placed(reader, node, world, positions, normals, texcoords, faces, local)
            blocks.append((*placed, colours, texcoords1,
                           None if tangents is None or placed[1] is None else
                           world_tangents(tangents, world[:3, :3])))
    if not blocks:
        reader.fail("no triangles to render" + (f" (only primitives {', '.join(skipped)})"
                                                if skipped else ""))
    materials = [WHITE_MATERIAL if index == WHITE else _material(reader, index)
                 for index in material_ids]
    return blocks, materials


def _check_memory(reader: _Reader, triangles: int) -> None:
    need = triangles * LOADED_BYTES_PER_TRIANGLE
    available = available_host_bytes()
    if available is not None and need > available:
        reader.fail(f"its scene places {triangles:,} triangles, which need about {gib(need)}, "
                    f"more than the {gib(available)} of memory available")


def _mesh_primitives(reader: _Reader, mesh_index, where: str, skipped: dict) -> list:
    mesh = reader.item("meshes", mesh_index, where)
    primitives = mesh.get("primitives")
    if not isinstance(primitives, list) or not primitives:
        reader.fail(f"mesh {mesh_index}: 'primitives' must be a non-empty array")
    out = []
    for k, primitive in enumerate(primitives):
        pwhere = f"mesh {mesh_index} primitive {k}"
        if not isinstance(primitive, dict):
            reader.fail(f"{pwhere}: must be an object")
        mode = primitive.get("mode", 4)
        if not _is_int(mode):
            reader.fail(f"{pwhere}: 'mode' must be an integer")
        attributes = primitive.get("attributes")
        if not isinstance(attributes, dict):
            reader.fail(f"{pwhere}: 'attributes' must be an object")
        if mode != 4 or "POSITION" not in attributes:
            kind = f"of mode {mode}" if mode != 4 else "without POSITION"
            skipped[kind] = skipped.get(kind, 0) + 1
            continue
        if primitive.get("targets"):
            reader.warnings.append(f"{reader.name}: {pwhere}: morph targets ignored")
        out.append(_primitive(reader, primitive, attributes, pwhere))
    return out


def _primitive(reader: _Reader, primitive: dict, attributes: dict, where: str):
    positions = reader.accessor(attributes["POSITION"], f"{where} POSITION", ("VEC3",))
    check_finite(positions, reader.name, f"{where} POSITION")
    normals = reader.accessor(attributes["NORMAL"], f"{where} NORMAL", ("VEC3",)) \
        if "NORMAL" in attributes else None
    texcoords, texcoords1 = (
        reader.accessor(attributes[key], f"{where} {key}", ("VEC2",)) if key in attributes
        else None for key in ("TEXCOORD_0", "TEXCOORD_1"))
    colours = _colours(reader, attributes["COLOR_0"], f"{where} COLOR_0") \
        if "COLOR_0" in attributes else None
    tangents = reader.accessor(attributes["TANGENT"], f"{where} TANGENT", ("VEC4",)) \
        if "TANGENT" in attributes and normals is not None else None  # the spec: with NORMAL
    for what, values in (("NORMAL", normals), ("TEXCOORD_0", texcoords),
                         ("TEXCOORD_1", texcoords1), ("COLOR_0", colours),
                         ("TANGENT", tangents)):
        if values is not None:
            check_finite(values, reader.name, f"{where} {what}")
            if len(values) != len(positions):
                reader.fail(f"{where}: {what} has {len(values):,} elements, POSITION "
                            f"{len(positions):,}")
    if "indices" in primitive:
        indices = reader.accessor(primitive["indices"], f"{where} indices", ("SCALAR",))
        if indices.dtype.kind == "f":
            reader.fail(f"{where}: indices must be unsigned integers")
    else:
        indices = np.arange(len(positions), dtype=np.int64)
    if len(indices) % 3:
        reader.fail(f"{where}: {len(indices):,} indices, not a multiple of 3")
    bad = (indices < 0) | (indices >= len(positions))
    if bad.any():
        at = int(np.flatnonzero(bad)[0])
        reader.fail(f"{where}: index {at:,} is {int(indices[at]):,}, out of range "
                    f"(0..{len(positions) - 1:,})")
    texcoords, texcoords1 = (None if uv is None else np.stack([uv[:, 0], 1.0 - uv[:, 1]], axis=1)
                             for uv in (texcoords, texcoords1))
    material = primitive.get("material")
    if material is not None:
        reader.item("materials", material, where)
    return (positions, normals, texcoords, indices.reshape(-1, 3), material, colours, texcoords1,
            tangents)


def _colours(reader: _Reader, index, where: str) -> np.ndarray:
    """COLOR_0 as (V, 4) linear RGBA (the specification's colours are
    linear; alpha 1 for VEC3), each clamped to [0, 1]."""
    info = reader.item("accessors", index, where)
    if info.get("componentType") in (5121, 5123) and info.get("normalized") is not True:
        reader.fail(f"{where}: integer colours must be normalized")
    values = reader.accessor(index, where, ("VEC3", "VEC4"))
    check_finite(values, reader.name, where)
    if values.shape[1] == 3:
        values = np.concatenate([values, np.ones((len(values), 1))], axis=1)
    return np.clip(values, 0.0, 1.0)


def _placed(reader: _Reader, node: int, world, positions, normals, texcoords, faces,
            material):
    placed = positions @ world[:3, :3].T + world[:3, 3]
    check_finite(placed, reader.name, f"node {node}: placed vertex coordinates")
    determinant = np.linalg.det(world[:3, :3])
    if normals is not None:
        try:
            normals = normals @ np.linalg.inv(world[:3, :3])  # rows: n @ M^-1 = (M^-T n)^T
        except np.linalg.LinAlgError:
            normals = None  # a flattening transform: no usable normals, flat shading
        if normals is not None and not np.isfinite(normals).all():
            normals = None
    if determinant < 0:  # a mirror: keep the faces' winding outward
        faces = faces[:, [0, 2, 1]]
    return placed, normals, texcoords, faces, material


def _assemble(reader: _Reader, blocks, materials) -> MeshArrays:
    """One mesh of every placed primitive. Normals and texture coordinates
    are kept per primitive: one without NORMAL or TEXCOORD_0 loses them
    alone (its faces' corners have none), the others keep theirs."""
    offsets = np.cumsum([0] + [len(b[0]) for b in blocks])
    faces = np.concatenate([b[3] + offsets[k] for k, b in enumerate(blocks)])
    face_material = np.concatenate([np.full(len(b[3]), b[4], np.int64) for b in blocks])
    positions = np.concatenate([b[0] for b in blocks])
    normals, normal_faces = _per_vertex(blocks, 1, 3)
    texcoords, texcoord_faces = _per_vertex(blocks, 2, 2)
    colours, colour_faces = _per_vertex(blocks, 5, 4)
    texcoords1, texcoord1_faces = _per_vertex(blocks, 6, 2)
    tangents, tangent_faces = _per_vertex(blocks, 7, 4)
    names = tuple(m.name for m in materials)
    return mesh_arrays(positions, faces, reader.name, normals=normals, texcoords=texcoords,
                       face_material=face_material, material_names=names,
                       materials=tuple(materials), warnings=tuple(reader.warnings),
                       normal_faces=normal_faces, texcoord_faces=texcoord_faces,
                       colours=colours, colour_faces=colour_faces, texcoords1=texcoords1,
                       texcoord1_faces=texcoord1_faces, tangents=tangents,
                       tangent_faces=tangent_faces)


def _per_vertex(blocks, slot: int, width: int) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The blocks' attribute `slot` per vertex (zeros for a block without
    it, which no corner then names), and (T,) whether each face has it;
    (None, None) when no block has it."""
    if all(b[slot] is None for b in blocks):
        return None, None
    values = np.concatenate([b[slot] if b[slot] is not None else np.zeros((len(b[0]), width))
                             for b in blocks])
    faces = np.concatenate([np.full(len(b[3]), b[slot] is not None) for b in blocks])
    return values, faces


def _material(reader: _Reader, index: int) -> FileMaterial:
    info = reader.item("materials", index, "primitive")
    where = f"material {index}"
    pbr = _object(reader, info, "pbrMetallicRoughness", where)
    base = reader.numbers(pbr, "baseColorFactor", 4, where, [1, 1, 1, 1])
    roughness = pbr.get("roughnessFactor", 1.0)  # any finite number, clamped to [0, 1] below
    if not (_is_number(roughness) and math.isfinite(roughness)):
        reader.fail(f"{where}: 'roughnessFactor' must be a number")
    emissive = reader.numbers(info, "emissiveFactor", 3, where, [0, 0, 0])
    extensions = _object(reader, info, "extensions", where)
    strength = _object(reader, extensions, "KHR_materials_emissive_strength", where)
    factor = _factor(reader, strength, "emissiveStrength", where, 1.0, upper=None)
    roughness = min(max(roughness, 0.0), 1.0)
    shininess = max(1.0, 2.0 / max(roughness ** 4, 1e-4) - 2.0)
    specular = _object(reader, extensions, "KHR_materials_specular", where)
    colour = reader.numbers(specular, "specularColorFactor", 3, where, [1, 1, 1])
    weight = _factor(reader, specular, "specularFactor", where, 1.0)
    # The extension's dielectric F0, min(0.04 specularColor, 1) specular, is
    # the Phong model's ks.
    ks = tuple(min(SPECULAR[k] * max(colour[k], 0.0), 1.0) * weight for k in range(3))
    emission = tuple(c * factor for c in emissive)
    maps = []
    for slot, holder, key, channel in (("diffuse", pbr, "baseColorTexture", "l"),
                                       ("shininess", pbr, "metallicRoughnessTexture", "g"),
                                       ("emission", info, "emissiveTexture", "l"),
                                       ("specular", specular, "specularColorTexture", "l"),
                                       ("specular_weight", specular, "specularTexture", "a"),
                                       ("normal", info, "normalTexture", "l")):
        if key not in holder:
            continue
        try:
            maps.append((slot, _texture_info(reader, holder[key], f"{where}: {key}", channel,
                                             scaled=slot == "normal")))
        except MeshError as exc:
            if slot == "emission":  # the texture masks the factor: none of it glows
                emission = (0.0, 0.0, 0.0)
            reader.warnings.append(f"{exc}; {where} {without_map(slot)}")
    alpha, cutoff = _alpha_mode(reader, info, where, base[3])
    if cutoff > 0:  # the base colour texture's alpha cuts the surface out too
        base_map = dict(maps).get("diffuse")
        if base_map is not None:
            maps.append(("alpha", dataclasses.replace(base_map, channel="a")))
    name = info.get("name") if isinstance(info.get("name"), str) else ""
    return FileMaterial(f"{name or 'material'} ({index})",
                        tuple(min(max(c, 0.0), 1.0) for c in base[:3]), ks, shininess, emission,
                        tuple(maps), roughness, alpha, cutoff)


def _alpha_mode(reader: _Reader, info: dict, where: str, base_alpha: float) -> tuple[float, float]:
    """The material's alpha factor and cutoff (0: opaque). MASK cuts out
    below alphaCutoff (default 0.5); BLEND, whose transparency this
    renderer does not draw, is rendered as MASK at 0.5 (one warning a file)."""
    mode = info.get("alphaMode", "OPAQUE")
    if mode not in ("OPAQUE", "MASK", "BLEND"):
        reader.fail(f"{where}: alphaMode {_shown(mode)}: must be OPAQUE, MASK or BLEND")
    if mode == "OPAQUE":
        return 1.0, 0.0
    if mode == "BLEND":
        if not reader.blend_warned:
            reader.warnings.append(f"{reader.name}: {where}: alphaMode BLEND is rendered as "
                                   "MASK at alphaCutoff 0.5 (blending is not drawn)")
            reader.blend_warned = True
        return min(max(base_alpha, 0.0), 1.0), 0.5
    cutoff = _factor(reader, info, "alphaCutoff", where, 0.5)
    return min(max(base_alpha, 0.0), 1.0), cutoff


def _object(reader: _Reader, holder: dict, key: str, where: str) -> dict:
    value = holder.get(key, {})
    if not isinstance(value, dict):
        reader.fail(f"{where}: '{key}' must be an object")
    return value


def _factor(reader: _Reader, holder: dict, key: str, where: str, default: float,
            upper: float | None = 1e12) -> float:
    value = holder.get(key, default)
    if not (_is_number(value) and math.isfinite(value) and value >= 0 and
            (upper is None or value <= upper)):
        reader.fail(f"{where}: '{key}' must be a finite number of at least 0")
    return float(value)


def _texture_info(reader: _Reader, info, where: str, channel: str, scaled: bool = False
                  ) -> FileTexture:
    """The texture a textureInfo names (its image's bytes, read once per
    image, its KHR_texture_transform in this renderer's convention, and
    where `scaled` (a normalTexture) its scale); MeshError saying why it
    cannot be used."""
    if not isinstance(info, dict):
        reader.fail(f"{where}: must be an object")
    transform, texcoord = _texture_transform(reader, info, where)
    if texcoord not in (0, 1) or isinstance(texcoord, bool):
        reader.fail(f"{where}: uses TEXCOORD_{_shown(texcoord)}; TEXCOORD_0 and TEXCOORD_1 are "
                    "read")
    texture = reader.item("textures", info.get("index"), where)
    image_index = texture.get("source")
    image = reader.item("images", image_index, f"texture {info.get('index')}")
    _check_sampler(reader, texture)
    if image_index not in reader.images:  # item() took it: an index in range
        reader.images[image_index] = _image(reader, image_index, image)
    data, name = reader.images[image_index]
    scale = info.get("scale", 1.0) if scaled else 1.0  # normalTexture's x and y factor
    if not (_is_number(scale) and abs(scale) <= MAX_MAP_SCALE):
        reader.fail(f"{where}: 'scale' must be a number of at most {MAX_MAP_SCALE:g} in size")
    return FileTexture(data, name, f"image {image_index}", transform, channel, texcoord,
                       float(scale))


def _texture_transform(reader: _Reader, info: dict, where: str):
    """KHR_texture_transform's offset, rotation and scale as model.TextureMap's
    six numbers, and the texCoord it sets (else the textureInfo's).

    glTF's matrix T R S, R = [[cos, sin], [-sin, cos]], maps (u, v) with v
    down the image; with v' = 1 - v (this renderer's), the same lookup is
    u' = a u - b v + (b + c), v' = -d u + e v + (1 - e - f)."""
    texcoord = info.get("texCoord", 0)
    extensions = info.get("extensions", {})
    extension = extensions.get("KHR_texture_transform") if isinstance(extensions, dict) else None
    if extension is None:
        return (1.0, 0.0, 0.0, 0.0, 1.0, 0.0), texcoord
    where = f"{where}: KHR_texture_transform"
    if not isinstance(extension, dict):
        reader.fail(f"{where}: must be an object")
    ox, oy = reader.numbers(extension, "offset", 2, where, [0, 0])
    sx, sy = reader.numbers(extension, "scale", 2, where, [1, 1])
    (rotation,) = reader.numbers({"rotation": [extension.get("rotation", 0)]}, "rotation", 1,
                                 where, [0])
    if not all(abs(x) <= MAX_TRANSFORM for x in (ox, oy, sx, sy, rotation)):
        reader.fail(f"{where}: offset, rotation and scale must be at most {MAX_TRANSFORM:g} "
                    "in size")
    cos, sin = math.cos(rotation), math.sin(rotation)
    a, b, c, d, e, f = cos * sx, sin * sy, ox, -sin * sx, cos * sy, oy
    return (a, -b, b + c, -d, e, 1.0 - e - f), extension.get("texCoord", texcoord)


def _image(reader: _Reader, index: int, image: dict) -> tuple[bytes, str]:
    """images[index]'s file and its name for messages."""
    if "uri" in image:
        return reader.uri_bytes(image["uri"], f"image {index}"), \
            f"image {index} ({display(str(image['uri'])[:40])})"
    if "bufferView" in image:
        return reader.view_bytes(image["bufferView"], f"image {index}"), f"image {index}"
    reader.fail(f"image {index}: neither 'uri' nor 'bufferView'")


def _check_sampler(reader: _Reader, texture: dict) -> None:
    if "sampler" not in texture:
        return
    sampler = reader.item("samplers", texture["sampler"], "texture")
    if sampler.get("wrapS", 10497) != 10497 or sampler.get("wrapT", 10497) != 10497:
        reader.warnings.append(f"{reader.name}: sampler {texture['sampler']}: only REPEAT "
                               "wrapping is rendered (the texture repeats)")


def _is_int(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _shown(value) -> str:
    """A value of the file's JSON for a message: strings quoted, others as JSON, short."""
    if isinstance(value, str):
        return quoted(value, 20)
    text = json.dumps(value)
    return text if len(text) <= 20 else quoted(text, 20)
