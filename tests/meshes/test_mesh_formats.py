"""The PLY, STL and glTF readers: the shipped icosphere written in each
format (and each variant: ASCII, binary, both byte orders, data: URIs,
external buffers, GLB) reads back to the OBJ reader's triangles; public
models read as an independent reader (plyfile) or their other format reads
them; hostile files (counts that lie, cut-short binaries, indices and
offsets out of range, NaN, bad URIs) and random corruptions end in a
one-line MeshError or in valid arrays, within each reader's memory bound."""

from __future__ import annotations

import base64
import io
import json
import os
import struct
import tracemalloc
from pathlib import Path

import numpy as np
import plyfile
import pytest
from conftest import REPO, SCENES
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pycl_render.files import ReadError
from pycl_render.meshes import formats, gltf, load, obj, ply, stl
from pycl_render.meshes.arrays import MeshError
from pycl_render.scene.model import Transform

DATA = REPO / "tests" / "data" / "meshes"
ICO = obj.parse((SCENES / "meshes" / "icosphere.obj").read_bytes(), "icosphere.obj")


def corners(parsed) -> np.ndarray:
    return parsed.positions[parsed.faces]


def f32(values) -> np.ndarray:
    return np.asarray(values, np.float32).astype(np.float64)


# --------------------------------------------------------------------------
# Writers (the formats' own layouts, written out here so that the readers
# are checked against the specifications, not against themselves)


def ply_bytes(positions, polygons, fmt="ascii", vtype="double", normals=None,
              header_extra="") -> bytes:
    names = ["x", "y", "z"] + (["nx", "ny", "nz"] if normals is not None else [])
    columns = np.hstack([positions] + ([normals] if normals is not None else []))
    head = [f"ply\nformat {fmt} 1.0\ncomment written by the tests\n",
            f"element vertex {len(positions)}\n",
            *(f"property {vtype} {n}\n" for n in names), header_extra,
            f"element face {len(polygons)}\nproperty list uchar int vertex_indices\nend_header\n"]
    out = "".join(head).encode()
    if fmt == "ascii":
        rows = [" ".join(repr(float(x)) for x in row) for row in columns]
        rows += [" ".join(str(v) for v in [len(p), *p]) for p in polygons]
        return out + ("\n".join(rows) + "\n").encode()
    order = "<" if fmt == "binary_little_endian" else ">"
    code = {"double": "f8", "float": "f4"}[vtype]
    out += np.ascontiguousarray(columns, order + code).tobytes()
    for p in polygons:
        out += struct.pack(order + "B" + "i" * len(p), len(p), *p)
    return out


def stl_ascii(triangles, name="part") -> bytes:
    lines = [f"solid {name}"]
    for tri in triangles:
        lines += ["  facet normal 0 0 0", "    outer loop"]
        lines += [f"      vertex {x!r} {y!r} {z!r}" for x, y, z in tri.tolist()]
        lines += ["    endloop", "  endfacet"]
    return ("\n".join(lines + [f"endsolid {name}"]) + "\n").encode()


def stl_binary(triangles, header=b"binary STL from the tests") -> bytes:
    rows = np.zeros(len(triangles), [("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    rows["v"] = triangles
    return header.ljust(80, b" ")[:80] + struct.pack("<I", len(triangles)) + rows.tobytes()


def gltf_parts(positions, indices, index_type="<u4", normals=None, texcoords=None, mode=4,
               node=None, materials=None, extra_nodes=()):
    """(glTF JSON dict, its one buffer): one mesh of one primitive."""
    blob, views, accessors = bytearray(), [], []

    def add(array, kind, component, normalized=False):
        while len(blob) % 4:
            blob.append(0)
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": array.nbytes})
        blob.extend(array.tobytes())
        accessors.append({"bufferView": len(views) - 1, "componentType": component,
                          "count": len(array), "type": kind, "normalized": normalized})
        return len(accessors) - 1

    attributes = {"POSITION": add(np.asarray(positions, "<f4"), "VEC3", 5126)}
    if normals is not None:
        attributes["NORMAL"] = add(np.asarray(normals, "<f4"), "VEC3", 5126)
    if texcoords is not None:
        attributes["TEXCOORD_0"] = add(np.asarray(texcoords, "<f4"), "VEC2", 5126)
    primitive = {"attributes": attributes, "mode": mode}
    if indices is not None:
        component = {"u1": 5121, "<u2": 5123, "<u4": 5125}[index_type]
        primitive["indices"] = add(np.asarray(indices, index_type).ravel(), "SCALAR", component)
    if materials:
        primitive["material"] = 0
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
           "nodes": [{"mesh": 0, **(node or {})}, *extra_nodes],
           "meshes": [{"primitives": [primitive]}], "accessors": accessors,
           "bufferViews": views, "buffers": [{"byteLength": len(blob)}]}
    if materials:
        doc["materials"] = materials
    return doc, bytes(blob)


def embedded(doc, blob) -> bytes:
    doc = json.loads(json.dumps(doc))
    doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + \
        base64.b64encode(blob).decode()
    return json.dumps(doc).encode()


def glb(doc, blob) -> bytes:
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    blob = blob + b"\0" * (-len(blob) % 4)
    body = struct.pack("<I", len(text)) + b"JSON" + text + struct.pack("<I", len(blob)) + \
        b"BIN\0" + blob
    return b"glTF" + struct.pack("<II", 2, 12 + len(body)) + body


def ico_gltf(**options):
    return gltf_parts(f32(ICO.positions), ICO.faces, **options)


# --------------------------------------------------------------------------
# The icosphere in every format reads as the OBJ reader reads it


@pytest.mark.parametrize("fmt", ["ascii", "binary_little_endian", "binary_big_endian"])
def test_ply_icosphere_matches_the_obj(fmt):
    parsed = ply.parse(ply_bytes(ICO.positions, ICO.faces, fmt), "ico.ply")
    np.testing.assert_array_equal(parsed.positions, ICO.positions)
    np.testing.assert_array_equal(parsed.faces, ICO.faces)
    assert (parsed.face_material == -1).all() and not parsed.material_names


def test_ply_polygons_fan_as_obj_polygons_do():
    square = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 1.5, 0]], float)
    text = "".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in square.tolist()) + \
        "f 1 2 3 5 4\nf 1 2 3\n"
    want = obj.parse(text.encode(), "p.obj")
    for fmt in ("ascii", "binary_little_endian"):
        got = ply.parse(ply_bytes(square, [[0, 1, 2, 4, 3], [0, 1, 2]], fmt), "p.ply")
        np.testing.assert_array_equal(got.faces, want.faces)


def test_ply_normals_are_read_and_float_columns_keep_their_precision():
    normals = ICO.positions / np.linalg.norm(ICO.positions, axis=1, keepdims=True)
    for fmt in ("ascii", "binary_little_endian"):
        got = ply.parse(ply_bytes(ICO.positions, ICO.faces, fmt, "float", normals),
                             "n.ply")
        np.testing.assert_array_equal(got.positions, f32(ICO.positions))  # ASCII too
        np.testing.assert_array_equal(got.normals, f32(normals))
        np.testing.assert_array_equal(got.face_normals, got.faces)


@pytest.mark.parametrize("size", [1e-200, 1e300])
def test_ply_normals_of_extreme_size_keep_their_direction(size):
    # Finite doubles whose squared length leaves the range: scaled exactly
    # first, they shade as unit normals would (they were dropped to flat).
    unit = ICO.positions / np.linalg.norm(ICO.positions, axis=1, keepdims=True)
    data = ply_bytes(ICO.positions, ICO.faces, "binary_little_endian", "double", unit * size)
    mesh = load.load_mesh(Path("n.ply"), Transform(), None, data)
    assert mesh.shading == "file"
    np.testing.assert_allclose(mesh.normals, unit[ICO.faces], atol=1e-12)


@pytest.mark.parametrize("binary", [False, True])
def test_stl_icosphere_matches_the_obj(binary):
    triangles = corners(ICO)
    data = stl_binary(triangles) if binary else stl_ascii(triangles)
    parsed = stl.parse(data, "ico.stl")
    np.testing.assert_array_equal(corners(parsed), f32(triangles) if binary else triangles)
    assert len(parsed.positions) == len(ICO.positions)  # equal corners joined into vertices


def test_a_binary_stl_whose_header_begins_with_solid_is_read_as_binary():
    triangles = corners(ICO)
    parsed = stl.parse(stl_binary(triangles, b"solid exported by a CAD tool"), "s.stl")
    np.testing.assert_array_equal(corners(parsed), f32(triangles))


def test_a_signalling_nan_in_a_binary_stl_is_one_line_and_no_warning():
    # Any bytes may be a signalling NaN, which raises the invalid flag as it
    # is widened to float64: still the one line of a non-finite coordinate.
    facet = b"\0" * 12 + struct.pack("<I", 0x7F800001) + b"\0" * 32 + b"\0\0"
    data = b"\0" * 80 + struct.pack("<I", 1) + facet
    with np.errstate(all="raise"), pytest.raises(MeshError,
                                                 match=r"^x.stl: vertex coordinates: triangle 0 "
                                                       r"is not finite$"):
        stl.parse(data, "x.stl")


@pytest.mark.parametrize("container", ["embedded", "glb", "external"])
def test_gltf_icosphere_matches_the_obj(container):
    doc, blob = ico_gltf()
    asked = []

    def read_sibling(uri):
        asked.append(uri)
        return blob

    if container == "external":
        doc["buffers"][0]["uri"] = "buffers/ico%20sphere.bin"
        data = json.dumps(doc).encode()
    else:
        data = embedded(doc, blob) if container == "embedded" else glb(doc, blob)
    parsed = gltf.parse(data, "ico.gltf", read_sibling)
    np.testing.assert_array_equal(corners(parsed), f32(corners(ICO)))
    assert asked == (["buffers/ico sphere.bin"] if container == "external" else [])


@pytest.mark.parametrize("index_type", ["u1", "<u2", "<u4", None])
def test_gltf_index_types_and_unindexed_primitives(index_type):
    positions = f32(corners(ICO)[:60].reshape(-1, 3)) if index_type == "u1" else None
    if index_type == "u1":  # 8-bit indices address at most 256 vertices
        doc, blob = gltf_parts(positions, np.arange(len(positions)), "u1")
    elif index_type is None:
        doc, blob = gltf_parts(f32(corners(ICO).reshape(-1, 3)), None)
    else:
        doc, blob = ico_gltf(index_type=index_type)
    parsed = gltf.parse(glb(doc, blob), "i.glb")
    want = f32(corners(ICO)[:60]) if index_type == "u1" else f32(corners(ICO))
    np.testing.assert_array_equal(corners(parsed), want)


def test_gltf_strided_interleaved_and_normalised_attributes():
    # Positions and 16-bit normalised texcoords interleaved in one view of stride 16.
    count = len(ICO.positions)
    rows = np.zeros(count, [("p", "<f4", 3), ("uv", "<u2", 2)])
    rows["p"] = ICO.positions
    uv = np.linspace(0, 1, count * 2).reshape(-1, 2)
    rows["uv"] = np.round(uv * 65535)
    blob = rows.tobytes() + np.asarray(ICO.faces, "<u2").tobytes()
    doc = {"asset": {"version": "2.0"}, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1},
                                       "indices": 2}]}],
           "bufferViews": [{"buffer": 0, "byteLength": rows.nbytes, "byteStride": 16},
                           {"buffer": 0, "byteOffset": rows.nbytes,
                            "byteLength": ICO.faces.size * 2}],
           "accessors": [{"bufferView": 0, "componentType": 5126, "count": count,
                          "type": "VEC3"},
                         {"bufferView": 0, "byteOffset": 12, "componentType": 5123,
                          "count": count, "type": "VEC2", "normalized": True},
                         {"bufferView": 1, "componentType": 5123, "count": ICO.faces.size,
                          "type": "SCALAR"}],
           "buffers": [{"byteLength": len(blob)}]}
    parsed = gltf.parse(glb(doc, blob), "s.glb")
    np.testing.assert_array_equal(parsed.positions, f32(ICO.positions))
    decoded = rows["uv"] / 65535.0
    # glTF's v runs down the image, this renderer's up
    np.testing.assert_array_equal(parsed.texcoords, np.stack([decoded[:, 0],
                                                              1 - decoded[:, 1]], axis=1))
    np.testing.assert_array_equal(parsed.face_texcoords, parsed.faces)


def _trs_matrix(t, q, s):
    x, y, z, w = q
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = r @ np.diag(s), t
    return m


def test_gltf_node_transforms_compose_down_the_tree():
    t, q, s = [1.0, -2.0, 0.5], [0.0, np.sin(0.3), 0.0, np.cos(0.3)], [2.0, 1.0, 0.5]
    parent = np.eye(4)
    parent[:3, 3] = [0, 0, 10]
    doc, blob = ico_gltf(node={"translation": t, "rotation": q, "scale": s})
    # The mesh node becomes the child of a root with a matrix (column-major).
    doc["nodes"].append({"matrix": parent.T.ravel().tolist(), "children": [0]})
    doc["scenes"] = [{"nodes": [1]}]
    parsed = gltf.parse(glb(doc, blob), "t.glb")
    world = parent @ _trs_matrix(t, q, s)
    want = f32(ICO.positions) @ world[:3, :3].T + world[:3, 3]
    np.testing.assert_allclose(parsed.positions, want, rtol=0, atol=1e-12)


def test_gltf_normals_transform_by_the_inverse_transpose_and_mirrors_keep_winding():
    normals = ICO.positions / np.linalg.norm(ICO.positions, axis=1, keepdims=True)
    mirror = np.diag([-1.0, 2.0, 1.0, 1.0])
    mirror[0, 1] = 0.5  # a shear too: the inverse transpose is not the matrix
    doc, blob = ico_gltf(normals=normals, node={"matrix": mirror.T.ravel().tolist()})
    parsed = gltf.parse(glb(doc, blob), "m.glb")
    want = (np.linalg.inv(mirror[:3, :3]).T @ f32(normals).T).T
    np.testing.assert_allclose(parsed.normals, want, rtol=1e-12)
    # Still perpendicular to the placed surface: (M^-T n) . (M t) = n . t for a tangent t.
    tangent = np.cross(f32(normals), [0.0, 0.0, 1.0]) @ mirror[:3, :3].T
    np.testing.assert_allclose(np.einsum("vk,vk->v", parsed.normals, tangent), 0, atol=1e-9)
    np.testing.assert_array_equal(parsed.faces, ICO.faces[:, [0, 2, 1]])
    # Outward winding kept: each face's cross product points away from the centre.
    c = corners(parsed)
    cross = np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])
    assert (np.einsum("tk,tk->t", cross, c.mean(axis=1)) > 0).all()


def test_gltf_materials_map_to_phong_and_textures_come_as_bytes():
    png = (SCENES / "meshes" / "crate.png").read_bytes()
    materials = [{"name": "rough red", "pbrMetallicRoughness": {
        "baseColorFactor": [0.8, 0.1, 0.2, 0.5], "roughnessFactor": 0.5,
        "baseColorTexture": {"index": 0}}, "emissiveFactor": [0.1, 0.2, 0.3]}]
    doc, blob = ico_gltf(texcoords=np.zeros((len(ICO.positions), 2)), materials=materials)
    doc["textures"] = [{"source": 0}]
    doc["images"] = [{"uri": "data:image/png;base64," + base64.b64encode(png).decode()}]
    m = gltf.parse(glb(doc, blob), "mat.glb")
    material, = m.materials
    assert material.diffuse == (0.8, 0.1, 0.2) and material.emission == (0.1, 0.2, 0.3)
    assert material.shininess == 2 / 0.5 ** 4 - 2 and material.specular == (0.04,) * 3
    assert material.texture == png and material.phong()["ambient"] == material.diffuse
    assert m.material_names == (material.name,) and (m.face_material == 0).all()
    assert (m.texcoords[:, 1] == 1).all()  # v flipped


def test_an_image_several_materials_share_is_read_once():
    png = (SCENES / "meshes" / "crate.png").read_bytes()
    textured = {"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}
    doc, blob = ico_gltf(texcoords=np.zeros((len(ICO.positions), 2)),
                         materials=[textured, {**textured, "name": "other"}])
    primitives = doc["meshes"][0]["primitives"]
    primitives.append({**primitives[0], "material": 1})
    doc["textures"] = [{"source": 0}]
    doc["images"] = [{"uri": "crate.png"}]
    asked = []

    def read_sibling(uri):
        asked.append(uri)
        return png

    m = gltf.parse(glb(doc, blob), "shared.glb", read_sibling)
    assert [material.texture for material in m.materials] == [png, png]
    assert asked == ["crate.png"]


def _half_bare(**attributes):
    """The icosphere twice: one primitive with `attributes`, one with POSITION alone."""
    doc, blob = ico_gltf(**attributes)
    primitives = doc["meshes"][0]["primitives"]
    bare = {**primitives[0], "attributes": {"POSITION": primitives[0]["attributes"]["POSITION"]}}
    primitives.append(bare)
    return doc, blob


def test_a_primitive_without_texcoords_or_normals_loses_them_alone():
    uv = np.random.default_rng(1).random((len(ICO.positions), 2))
    doc, blob = _half_bare(texcoords=uv, normals=f32(ICO.positions))
    m = gltf.parse(glb(doc, blob), "half.glb")
    first, second = np.arange(len(ICO.faces)), len(ICO.faces) + np.arange(len(ICO.faces))
    assert (m.face_texcoords[first] >= 0).all() and (m.face_texcoords[second] == -1).all()
    assert (m.face_normals[first] >= 0).all() and (m.face_normals[second] == -1).all()
    np.testing.assert_allclose(m.texcoords[m.face_texcoords[first]][..., 1],
                               1.0 - f32(uv)[ICO.faces][..., 1])
    assert not any("TEXCOORD" in w or "NORMAL" in w for w in m.warnings), m.warnings
    # Placed: the first primitive's faces textured and smooth, the second's flat.
    placed = load.load_mesh(Path("half.glb"), Transform(), None, glb(doc, blob))
    assert placed.texcoords is not None and placed.flat is not None
    assert not placed.flat[first].any() and placed.flat[second].all()
    np.testing.assert_allclose(np.abs(placed.texcoords[second]), 0.0)
    smooth = placed.normals[first]
    np.testing.assert_allclose(smooth, f32(ICO.positions)[ICO.faces] /
                               np.linalg.norm(f32(ICO.positions)[ICO.faces], axis=2,
                                              keepdims=True), atol=1e-6)


def test_through_obj_build_the_formats_give_the_same_mesh():
    """What load_mesh makes of each format's MeshArrays (it passes it to
    load._build): the same world triangles and normals."""
    want = load._build(ICO, "ico.obj", Transform(), True)
    files = {"ply": ply.parse(ply_bytes(ICO.positions, ICO.faces), "i.ply"),
             "stl": stl.parse(stl_ascii(corners(ICO)), "i.stl")}
    for fmt, parsed in files.items():
        got = load._build(parsed, f"i.{fmt}", Transform(), True)
        np.testing.assert_array_equal(got.corners, want.corners)
        np.testing.assert_allclose(got.normals, want.normals, atol=1e-12)


# --------------------------------------------------------------------------
# Public models (tests/data/meshes/README.md names their sources and licences)


def test_the_stanford_bunny_reads_as_plyfile_reads_it():
    data = (DATA / "bunny_res4.ply").read_bytes()
    reference = plyfile.PlyData.read(io.BytesIO(data))
    parsed = ply.parse(data, "bunny_res4.ply")
    np.testing.assert_array_equal(parsed.faces, np.stack(reference["face"]["vertex_indices"]))
    np.testing.assert_array_equal(parsed.positions, np.stack(
        [reference["vertex"][c] for c in "xyz"], axis=1).astype(np.float64))
    for order in ("<", ">"):
        reference.text, reference.byte_order = False, order
        out = io.BytesIO()
        reference.write(out)
        binary = ply.parse(out.getvalue(), "bunny.ply")
        np.testing.assert_array_equal(binary.positions, parsed.positions)
        np.testing.assert_array_equal(binary.faces, parsed.faces)
    assert len(parsed.faces) == 946


@pytest.mark.parametrize("wrap", [lambda d: b"\xef\xbb\xbf" + d, lambda d: d + b"\0" * 300,
                                  lambda d: b"\xef\xbb\xbf" + d + b"\n\0\0"])
def test_ascii_stl_with_a_byte_order_mark_or_nul_padding_is_ascii(wrap):
    # As trimesh reads them; they were taken for binary STL "cut short".
    plain = stl.parse(stl_ascii(corners(ICO)), "p.stl")
    got = stl.parse(wrap(stl_ascii(corners(ICO))), "w.stl")
    np.testing.assert_array_equal(corners(got), corners(plain))
    assert got.warnings == ()


def test_an_stl_part_reads_the_same_in_ascii_and_binary():
    ascii_part = stl.parse((DATA / "Moon_ascii.stl").read_bytes(), "Moon.stl")
    binary_part = stl.parse((DATA / "Moon_binary.stl").read_bytes(), "Moon.stl")
    np.testing.assert_array_equal(f32(corners(ascii_part)), corners(binary_part))
    assert len(binary_part.faces) == 116
    donut = stl.parse((DATA / "HalfDonut_binary.stl").read_bytes(), "HalfDonut.stl")
    assert len(donut.faces) == 288 and "1 bytes past the 288 triangles" in donut.warnings[0]


def test_the_khronos_box_reads_as_a_unit_cube_with_outward_normals():
    m = gltf.parse((DATA / "Box.gltf").read_bytes(), "Box.gltf")
    c = corners(m)
    assert len(c) == 12 and set(np.unique(np.abs(c))) == {0.5}
    n = m.normals[m.face_normals]  # (12, 3, 3): the three corners' normals
    centre = c.mean(axis=1)
    assert (np.einsum("tk,tk->t", n[:, 0], centre) > 0).all()  # rotated with the positions
    assert m.materials[0].diffuse == (0.800000011920929, 0.0, 0.0)


def test_a_required_extension_is_refused_by_name():
    with pytest.raises(MeshError, match="requires the extension 'KHR_draco_mesh_compression'"):
        gltf.parse((DATA / "BoxDraco.glb").read_bytes(), "BoxDraco.glb")


def test_the_dispatcher_picks_the_reader_by_extension():
    assert formats.parse_mesh((DATA / "Moon_binary.stl").read_bytes(), "M.STL").faces \
        .shape == (116, 3)
    assert formats.parse_mesh(b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "a.obj").materials \
        == ()
    with pytest.raises(MeshError, match="not a mesh file"):
        formats.parse_mesh(b"", "a.3ds")


# --------------------------------------------------------------------------
# Hostile files

SIMPLE = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
PLY_HEAD = "ply\nformat {fmt} 1.0\nelement vertex {n}\nproperty float x\nproperty float y\n" \
           "property float z\nelement face {f}\nproperty list uchar int vertex_indices\n" \
           "end_header\n"


@pytest.mark.parametrize("data, error", [
    (PLY_HEAD.format(fmt="binary_little_endian", n=10 ** 12, f=1).encode() + b"\0" * 1000,
     "claims 1,000,000,000,000 rows, more than the 1,000 bytes"),
    (PLY_HEAD.format(fmt="ascii", n=10 ** 12, f=1).encode() + b"0 " * 500,
     "claims 1,000,000,000,000 rows, more than the 500 numbers"),
    (PLY_HEAD.format(fmt="binary_little_endian", n=3, f=1).encode() + b"\0" * 36
     + b"\xff" + b"\0" * 12, "the file ends inside element 'face'"),
    (PLY_HEAD.format(fmt="binary_little_endian", n=3, f=1).encode() + b"\0" * 20,
     "element 'vertex' claims 3 rows, more than the 20 bytes"),
    (PLY_HEAD.format(fmt="ascii", n=3, f=1).encode() + b"0 0 0 1 0 0 0 1 0 3 0 1 3\n",
     "face 0: vertex index 3 out of range"),
    (PLY_HEAD.format(fmt="ascii", n=3, f=1).encode() + b"0 0 nan 1 0 0 0 1 0 3 0 1 2\n",
     "vertex coordinates: number 0 is not finite"),
    (PLY_HEAD.format(fmt="binary_little_endian", n=3, f=1).encode()
     + np.array([[np.nan, 0, 0], [1, 0, 0], [0, 1, 0]], "<f4").tobytes()
     + b"\x03" + np.array([0, 1, 2], "<i4").tobytes(), "number 0 is not finite"),
    (PLY_HEAD.format(fmt="ascii", n=3, f=1).encode() + b"0 0 0 1 0 0 0 1 0 2 0 1\n",
     "face 0 has 2 vertices"),
    (PLY_HEAD.format(fmt="ascii", n=3, f=1).encode() + b"0 0 0 1 0 0 0 1 0 -3 0 1 2\n",
     "bad list length"),
    (PLY_HEAD.format(fmt="ascii", n=3, f=1).encode() + b"0 0 0 1 0 0 0 1 0 3 0 1 2.5\n",
     "face indices must be integers"),
    (PLY_HEAD.format(fmt="ascii", n=3, f=0).encode() + b"0 0 0 1 0 0 0 1 0\n", "no faces"),
    (PLY_HEAD.replace("element face {f}\nproperty list uchar int vertex_indices\n", "").format(
        fmt="ascii", n=3).encode() + b"0 0 0 1 0 0 0 1 0\n", "no 'face' element"),
    (b"ply\nformat ascii 1.0\nelement vertex 3\n", "no 'end_header' line"),
    (b"ply\nformat ascii 2.0\nend_header\n", "header line 2: unknown format"),
    (b"ply\nformat ascii 1.0\nelement vertex x\nend_header\n", "'element' needs a name"),
    # A Unicode digit passes str.isdigit() but not int().
    (b"ply\nformat ascii 1.0\nelement vertex 4\xb2\nend_header\n", "'element' needs a name"),
    (b"ply\nformat ascii 1.0\nelement face 1\nproperty list float int vertex_indices\n"
     b"end_header\n", "a list's count must be an integer type"),
    (b"solid x\n", "not a PLY file"),
])
def test_hostile_ply_files_name_their_problem(data, error):
    with pytest.raises(MeshError, match=error) as caught:
        ply.parse(data, "h.ply")
    assert str(caught.value).startswith("h.ply: ") and "\n" not in str(caught.value)


PLY_TRIANGLE = ("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                "property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
                "end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")


@pytest.mark.parametrize("fmt", ["ascii", "binary_little_endian"])
def test_a_ply_element_of_rows_without_properties_takes_no_bytes(fmt):
    extra = "element empty 1000000000\n"  # the grammar allows it
    data = ply_bytes(ICO.positions, ICO.faces, fmt, header_extra=extra)
    np.testing.assert_array_equal(ply.parse(data, "e.ply").faces, ICO.faces)


def test_ascii_ply_with_cr_line_ends_keeps_its_numbers_apart():
    # CR alone ends a line: the numbers of adjacent lines must not fuse
    # ('0.0' and '0.875' read as '0.00.875', '2\r3' as 23).
    data = PLY_TRIANGLE.replace("\n", "\r").replace("1 0 0", "1 0 0.875")
    parsed = ply.parse(data.encode(), "cr.ply")
    np.testing.assert_array_equal(parsed.positions, [[0, 0, 0], [1, 0, 0.875], [0, 1, 0]])


def test_a_vertex_count_too_large_is_said_with_the_faces_cut_short():
    # 4 vertices claimed, 3 written: the vertices take the face's bytes, and
    # the face reads as one of 0 corners; the message gives every count, not
    # the face's alone.
    data = ply_bytes(SIMPLE, [[0, 1, 2]], "binary_little_endian", "float")
    data = data.replace(b"element vertex 3", b"element vertex 4")
    with pytest.raises(MeshError, match=r"the header's counts \('vertex' 4, 'face' 1\) claim "
                                        r"more than the file holds"):
        ply.parse(data, "v.ply")
    data = data.replace(b"element vertex 4", b"element vertex 3") + b"\x03"  # a face cut short
    data = data.replace(b"element face 1", b"element face 2")
    with pytest.raises(MeshError, match=r"ends inside element 'face' \(row 1 of 2\); the "
                                        r"header's counts \('vertex' 3, 'face' 2\) claim"):
        ply.parse(data, "f.ply")


def test_an_ascii_ply_index_past_int64_is_named_as_written():
    data = PLY_TRIANGLE.replace("3 0 1 2", "3 0 1 1e20").encode()
    with pytest.raises(MeshError, match=r"face 0: vertex index 1e\+20 out of range \(0..2\)"):
        ply.parse(data, "big.ply")


def test_ply_vertex_colours_are_read_and_face_colours_ignored_with_a_warning():
    data = (b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
            b"property float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n"
            b"element face 1\nproperty list uchar int vertex_indices\nproperty uchar red\n"
            b"end_header\n0 0 0 255 0 0\n1 0 0 0 255 0\n0 1 0 0 0 255\n3 0 1 2 7\n")
    parsed = ply.parse(data, "c.ply")
    np.testing.assert_array_equal(parsed.positions, SIMPLE)
    np.testing.assert_array_equal(parsed.colours, [[1, 0, 0, 1], [0, 1, 0, 1], [0, 0, 1, 1]])
    assert parsed.warnings == ("c.ply: face colours (red) ignored: faces take the vertex "
                               "colours and the material",)


@pytest.mark.parametrize("data, error", [
    (stl_binary(SIMPLE[None])[:-1], "binary STL cut short: its header counts 1 triangles"),
    (stl_binary(SIMPLE[None], b"solid trap")[:-10], "binary STL cut short"),
    (b"\0" * 80 + struct.pack("<I", 4_000_000_000) + b"\0" * 50, "cut short"),
    (b"\0" * 30, "too short for a binary STL"),
    (stl_binary(np.zeros((0, 3, 3))), "no faces"),
    (stl_binary(np.array([[[0, 0, np.nan], [1, 0, 0], [0, 1, 0]]])),
     "vertex coordinates: triangle 0 is not finite"),
    (stl_ascii(SIMPLE[None]).replace(b"vertex 0.0 1.0", b"vertex nan 1.0"),
     "line 2: expected a facet"),
    (stl_ascii(SIMPLE[None]).replace(b"endsolid part\n", b""), "ends before 'endsolid'"),
    (stl_ascii(SIMPLE[None]) + b"junk\n", "line 9: expected 'solid'"),
    (stl_ascii(SIMPLE[None]).replace(b"1.0 0.0 0.0", b"1e999 0.0 0.0"),
     "vertex coordinates: triangle 0 is not finite"),
])
def test_hostile_stl_files_name_their_problem(data, error):
    with pytest.raises(MeshError, match=error) as caught:
        stl.parse(data, "h.stl")
    assert str(caught.value).startswith("h.stl: ") and "\n" not in str(caught.value)


def _tri_gltf():
    return gltf_parts(SIMPLE, [0, 1, 2], "<u2")


def _edit(path, value):
    def change(doc):
        node = doc
        for key in path[:-1]:
            node = node[key]
        if value is KeyError:
            del node[path[-1]]
        else:
            node[path[-1]] = value
    return change


GLTF_CASES = {
    "view past its buffer": (_edit(["bufferViews", 0, "byteLength"], 10 ** 6),
                             "bufferView 0: bytes 0..1,000,000 lie past the end"),
    "accessor past its view": (_edit(["accessors", 0, "count"], 4),
                               "accessor 0: its 4 elements need bytes 0..48 of bufferView 0"),
    "stride too small": (_edit(["bufferViews", 0, "byteStride"], 4), "'byteStride' must be"),
    "index out of range": (lambda d: None, "index 2 is 7, out of range"),
    "sparse": (_edit(["accessors", 0, "sparse"], {"count": 1}), "sparse accessors"),
    "bad component": (_edit(["accessors", 0, "componentType"], 5130), "componentType 5130"),
    "bad type": (_edit(["accessors", 0, "type"], "VEC2"), "type 'VEC2', expected VEC3"),
    "missing accessor": (_edit(["meshes", 0, "primitives", 0, "attributes", "POSITION"], 9),
                         "accessors index 9 out of range"),
    "bool as index": (_edit(["meshes", 0, "primitives", 0, "indices"], True),
                      "accessors index true out of range"),
    "lines only": (_edit(["meshes", 0, "primitives", 0, "mode"], 1),
                   "no triangles to render \\(only primitives of mode 1\\)"),
    "node cycle": (_edit(["nodes", 0, "children"], [0]), "node 0 is reached twice"),
    "no scenes": (_edit(["scenes"], []), "no scenes to render"),
    "bad scene": (_edit(["scene"], 3), "scenes index 3 out of range"),
    "nan matrix": (_edit(["nodes", 0, "matrix"], [1e308] * 16),
                   "node 0: placed vertex coordinates: number 1 is not finite"),
    "short matrix": (_edit(["nodes", 0, "matrix"], [1, 0, 0]), "'matrix' must be 16 finite"),
    "zero rotation": (_edit(["nodes", 0, "rotation"], [0, 0, 0, 0]), "unit quaternion"),
    "version 1": (_edit(["asset", "version"], "1.0"), "asset.version '1.0'"),
    "normalised float": (_edit(["accessors", 0, "normalized"], True), "8- and 16-bit"),
    "normalised indices": (_edit(["accessors", 1, "normalized"], True),
                           "indices must be unsigned integers"),
    "http uri": (_edit(["buffers", 0, "uri"], "http://example.com/a.bin"),
                 "only relative file paths and data: URIs are read"),
    "bad base64": (_edit(["buffers", 0, "uri"], "data:application/octet-stream;base64,@@@"),
                   "buffer 0: bad base64 in its data: URI"),
    "short buffer": (_edit(["buffers", 0, "byteLength"], 10 ** 9),
                     "buffer 0: byteLength 1,000,000,000, but it holds"),
    "buffers not a list": (_edit(["buffers"], 5), "'buffers' must be an array"),
    # JSON values of the wrong type where a hashable one is used (a third
    # round of hostile files found each as a traceback):
    "mesh a list": (_edit(["nodes", 0, "mesh"], [0]), "node 0: 'mesh' must be an index"),
    "mesh an object": (_edit(["nodes", 0, "mesh"], {"a": 0}), "node 0: 'mesh' must be an"),
    "required not strings": (_edit(["extensionsRequired"], [["KHR_draco"]]),
                             "requires the extension"),
    "component a list": (_edit(["accessors", 0, "componentType"], [5126]),
                         r"componentType \[5126\] is not one glTF allows"),
}


@pytest.mark.parametrize("case", sorted(GLTF_CASES))
def test_hostile_gltf_files_name_their_problem(case):
    change, error = GLTF_CASES[case]
    doc, blob = _tri_gltf()
    if case == "index out of range":
        blob = blob[:-2] + struct.pack("<H", 7)
    change(doc)
    buffers = doc["buffers"]
    external = isinstance(buffers, list) and "uri" in buffers[0]
    data = json.dumps(doc).encode() if external else glb(doc, blob)
    with pytest.raises(MeshError, match=error) as caught:
        gltf.parse(data, "h.glb", lambda uri: blob)
    assert str(caught.value).startswith("h.glb: ") and "\n" not in str(caught.value)


def test_a_data_uri_past_the_cap_is_refused(monkeypatch):
    monkeypatch.setattr(gltf, "DATA_URI_MAX_BYTES", 16)
    with pytest.raises(MeshError, match="a data: URI of more than 16 bytes"):
        gltf.parse(embedded(*_tri_gltf()), "big.gltf")


@pytest.mark.parametrize("uri", ["../outside/a.bin", "/etc/passwd"])
def test_relative_and_absolute_paths_go_to_the_read_policy(uri):
    doc, blob = _tri_gltf()
    doc["buffers"][0]["uri"] = uri
    asked = []

    def refuse(path):
        asked.append(path)
        raise ReadError("outside the scene's folder")

    with pytest.raises(MeshError, match="buffer 0: .*outside the scene's folder"):
        gltf.parse(json.dumps(doc).encode(), "p.gltf", refuse)
    assert asked == [uri]


def test_other_modes_are_skipped_with_a_warning_when_triangles_remain():
    doc, blob = _tri_gltf()
    primitive = doc["meshes"][0]["primitives"][0]
    doc["meshes"][0]["primitives"].append({**primitive, "mode": 0})
    doc["meshes"][0]["primitives"].append({**primitive, "attributes": {}})  # mode 4, no POSITION
    m = gltf.parse(glb(doc, blob), "w.glb")
    assert len(m.faces) == 1
    assert m.warnings == ("w.glb: primitives skipped: only triangles with POSITION render "
                          "(1 of mode 0, 1 without POSITION)",)


def test_an_instanced_mesh_is_placed_once_per_node():
    doc, blob = _tri_gltf()
    doc["nodes"] = [{"children": [1, 2]}, {"mesh": 0},
                    {"mesh": 0, "translation": [5, 0, 0]}]
    parsed = gltf.parse(glb(doc, blob), "n.glb")
    np.testing.assert_array_equal(corners(parsed), [SIMPLE, SIMPLE + [5, 0, 0]])


@pytest.mark.parametrize("data, error", [
    (b"glTF" + struct.pack("<II", 2, 10 ** 6) + b"\0" * 20, "GLB cut short"),
    (b"glTF" + struct.pack("<II", 1, 28) + b"\0" * 16, "GLB version 1"),
    (b"glTF" + struct.pack("<III", 2, 28, 10 ** 6) + b"JSON" + b"\0" * 8, "runs past"),
    (b'{"asset": {"version": "2.0"}, "x": NaN}', "NaN is not JSON"),
    (b"[" * 100000, "bad JSON"),
    (b"\xff\xfe{}", "not UTF-8 JSON"),
    (b"[]", "its JSON is not an object"),
])
def test_hostile_gltf_containers_name_their_problem(data, error):
    with pytest.raises(MeshError, match=error):
        gltf.parse(data, "c.gltf")


def test_an_unreadable_texture_is_a_warning_and_no_texture():
    materials = [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]
    doc, blob = gltf_parts(SIMPLE, [0, 1, 2], "<u2", materials=materials)
    doc["textures"] = [{"source": 0}]
    doc["images"] = [{"uri": "ftp://x/tex.png"}]
    m = gltf.parse(glb(doc, blob), "t.glb")
    assert m.materials[0].texture is None
    assert len(m.warnings) == 1 and "only relative file paths" in m.warnings[0]
    assert m.warnings[0].endswith("material 0 renders untextured")


# --------------------------------------------------------------------------
# Memory: each reader's peak within its stated bytes per file byte


def _peak(parse, data) -> int:
    tracemalloc.start()
    try:
        parse(data)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def _grid(n=60):
    """An n x n grid of quads as triangles: a regular mesh of 2 n^2 faces."""
    y, x = np.mgrid[0:n + 1, 0:n + 1]
    positions = np.stack([x.ravel(), y.ravel(), np.sin(x.ravel() * 0.1)], axis=1) * 0.37
    k = (y[:-1, :-1] * (n + 1) + x[:-1, :-1]).ravel()
    faces = np.concatenate([np.stack([k, k + 1, k + n + 2], 1),
                            np.stack([k, k + n + 2, k + n + 1], 1)])
    return positions, faces


@pytest.mark.parametrize("fmt", ["ply-ascii", "ply-binary", "stl-ascii", "stl-binary",
                                 "glb-u1", "glb-u4"])
def test_peak_memory_is_within_the_stated_factor(fmt):
    positions, faces = _grid()
    if fmt.startswith("ply"):
        data = ply_bytes(positions, faces, "ascii" if "ascii" in fmt else
                         "binary_little_endian", "float")
        factor, parse = ply.PEAK_BYTES_PER_FILE_BYTE, lambda d: ply.parse(d, "m.ply")
    elif fmt.startswith("stl"):
        data = (stl_ascii if "ascii" in fmt else stl_binary)(positions[faces])
        factor, parse = stl.PEAK_BYTES_PER_FILE_BYTE, lambda d: stl.parse(d, "m.stl")
    else:
        if fmt == "glb-u1":  # the worst case: a byte an index
            positions, faces = _grid(15)
            faces = faces[:, None].repeat(40, axis=1).reshape(-1, 3) % 256
        data = glb(*gltf_parts(positions, faces, "u1" if fmt == "glb-u1" else "<u4"))
        factor, parse = gltf.PEAK_BYTES_PER_FILE_BYTE, \
            lambda d: gltf.parse(d, "m.glb")
    assert _peak(parse, data) <= factor * len(data)


# --------------------------------------------------------------------------
# Random corruptions of valid files: an MeshError in one line or valid
# arrays, never another exception, within the memory bound


def _valid_files() -> dict[str, tuple[bytes, object, int]]:
    small = corners(ICO)[:12]
    doc, blob = gltf_parts(f32(ICO.positions), ICO.faces[:12], "<u2",
                           normals=f32(ICO.positions), texcoords=f32(ICO.positions[:, :2]))
    return {
        "ply-ascii": (ply_bytes(ICO.positions, ICO.faces[:12]), ply.parse,
                      ply.PEAK_BYTES_PER_FILE_BYTE),
        "ply-binary": (ply_bytes(ICO.positions, ICO.faces[:12], "binary_big_endian", "float"),
                       ply.parse, ply.PEAK_BYTES_PER_FILE_BYTE),
        "stl-ascii": (stl_ascii(small), stl.parse, stl.PEAK_BYTES_PER_FILE_BYTE),
        "stl-binary": (stl_binary(small), stl.parse, stl.PEAK_BYTES_PER_FILE_BYTE),
        "gltf": (embedded(doc, blob), gltf.parse, gltf.PEAK_BYTES_PER_FILE_BYTE),
        "glb": (glb(doc, blob), gltf.parse, gltf.PEAK_BYTES_PER_FILE_BYTE),
    }


VALID = _valid_files()


@st.composite
def corrupted_file(draw):
    kind = draw(st.sampled_from(sorted(VALID)))
    data = bytearray(VALID[kind][0])
    for _ in range(draw(st.integers(1, 4))):
        action = draw(st.sampled_from(["flip", "flip", "truncate", "digit", "delete"]))
        at = draw(st.integers(0, len(data) - 1))
        if action == "flip":
            data[at] ^= 1 << draw(st.integers(0, 7))
        elif action == "truncate":
            del data[at:]
        elif action == "digit":
            data[at:at + 1] = draw(st.sampled_from([b"9", b"99999999", b"-", b"e", b"\xff",
                                                    b"nan", b"\n"]))
        else:
            del data[at:at + draw(st.integers(1, 8))]
        if not data:
            data = bytearray(b"x")
    return kind, bytes(data)


# 400 cases in CI (about a second); a long run by hand:
# PYCL_RENDER_FUZZ_EXAMPLES=20000 python -m pytest tests/meshes/test_mesh_formats.py -k corrupted
@settings(max_examples=int(os.environ.get("PYCL_RENDER_FUZZ_EXAMPLES", "400")), deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(case=corrupted_file())
def test_corrupted_files_read_or_fail_in_one_line(case):
    kind, data = case
    parse, factor = VALID[kind][1], VALID[kind][2]
    tracemalloc.start()
    try:
        result = parse(data, "fuzz")
        peak = tracemalloc.get_traced_memory()[1]
    except MeshError as exc:
        message = str(exc)
        assert message.startswith("fuzz: ") and "\n" not in message
        return
    finally:
        tracemalloc.stop()
    assert peak <= factor * len(data) + (1 << 20)
    o = result
    assert o.faces.ndim == 2 and o.faces.shape[1] == 3 and len(o.faces)
    assert ((o.faces >= 0) & (o.faces < len(o.positions))).all()
    assert np.isfinite(o.positions).all()


def test_a_roughness_out_of_range_is_clamped_not_refused():
    materials = [{"pbrMetallicRoughness": {"roughnessFactor": -0.5}},
                 {"pbrMetallicRoughness": {"roughnessFactor": 7}}]
    doc, blob = gltf_parts(SIMPLE, [0, 1, 2], "<u2", materials=materials)
    doc["meshes"][0]["primitives"].append({**doc["meshes"][0]["primitives"][0], "material": 1})
    m = gltf.parse(glb(doc, blob), "r.glb")
    assert [x.shininess for x in m.materials] == [2 / 1e-4 - 2, 1.0]  # r 0 and r 1
