"""Mesh files by extension -> ObjData, the OBJ reader's parse result, so
that every format reaches obj.py's normals, transform and texcoord code
the same way.

- `.obj`: obj_parse.py; its materials come from its MTL libraries.
- `.ply`: mesh_ply.py (ASCII and binary; no materials).
- `.stl`: mesh_stl.py (ASCII and binary; no materials).
- `.gltf`, `.glb`: mesh_gltf.py; its materials come with it, as
  FileMaterial (glTF's metallic-roughness model mapped to Phong).

Every reader raises ObjError, one line naming the file, for any bytes it
is given, and bounds its memory by its module's PEAK_BYTES_PER_FILE_BYTE
(glTF: per byte of the file and the buffers it reads).
"""

from __future__ import annotations

from collections.abc import Callable

from . import gltf as mesh_gltf
from . import ply as mesh_ply
from . import stl as mesh_stl
from .arrays import FileMaterial, MeshFile, obj_data
from .obj import ObjError, parse

__all__ = ["EXTENSIONS", "FileMaterial", "MeshFile", "ObjError", "parse_mesh", "obj_data"]

EXTENSIONS = (".obj", ".ply", ".stl", ".gltf", ".glb")


def parse_mesh(data: bytes, name: str,
               read_sibling: Callable[[str], bytes] | None = None) -> MeshFile:
    """The mesh file `name` (for messages; its extension picks the format)
    of bytes `data`. `read_sibling(uri)` reads a file a glTF names (its
    .bin buffers and images, relative to its folder) under the scene's read
    policy; it may raise ObjError or SceneError (passed on), or
    files.ReadError or OSError (reported as the file's error)."""
    lower = name.lower()
    if lower.endswith(".ply"):
        return mesh_ply.parse(data, name)
    if lower.endswith(".stl"):
        return mesh_stl.parse(data, name)
    if lower.endswith((".gltf", ".glb")):
        return mesh_gltf.parse(data, name, read_sibling)
    if lower.endswith(".obj"):
        return MeshFile(parse(data, name))
    raise ObjError(f"{name}: not a mesh file this renderer reads (the name must end in "
                   f"{', '.join(EXTENSIONS)})")
