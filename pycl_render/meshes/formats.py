"""The mesh formats, each listed once: its extension, its reader, the
memory its reader may take per byte read, and whether its files bring
materials. Every other place asks this registry (`mesh_format`), never an
extension of its own.

Every reader turns any bytes into MeshArrays or into one MeshError naming
the file, and bounds its memory by its entry's peak_bytes_per_file_byte
(glTF: per byte of the file and of the buffers and images it reads).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import PurePath

from . import gltf, obj, ply, stl
from .arrays import MeshArrays, MeshError

# read_sibling(relative path) -> bytes: the files a mesh file names (a
# glTF's buffers and images), read under the scene's read policy.
SiblingReader = Callable[[str], bytes]


@dataclass(frozen=True)
class MeshFormat:
    extension: str   # with its dot, lower case
    name: str        # as `info` shows it
    read: Callable[[bytes, str, SiblingReader | None], MeshArrays]
    peak_bytes_per_file_byte: int
    brings_materials: bool
    no_materials: str  # why a file of it brings none (for the missing `material` key)


MESH_FORMATS: dict[str, MeshFormat] = {f.extension: f for f in (
    MeshFormat(".obj", "obj", obj.parse, obj.PEAK_BYTES_PER_FILE_BYTE, True,
               "no usemtl to take them from"),
    MeshFormat(".ply", "ply", ply.parse, ply.PEAK_BYTES_PER_FILE_BYTE, False,
               "PLY files have none"),
    MeshFormat(".stl", "stl", stl.parse, stl.PEAK_BYTES_PER_FILE_BYTE, False,
               "STL files have none"),
    MeshFormat(".gltf", "gltf", gltf.parse, gltf.PEAK_BYTES_PER_FILE_BYTE, True,
               "no primitive names a material"),
    MeshFormat(".glb", "glb", gltf.parse, gltf.PEAK_BYTES_PER_FILE_BYTE, True,
               "no primitive names a material"),
)}
EXTENSIONS = tuple(MESH_FORMATS)


def mesh_format(name: str) -> MeshFormat:
    """The format the extension of the file `name` names (any case), or
    MeshError naming the file and the extensions there are."""
    extension = PurePath(name.replace("\\", "/")).suffix.lower()
    if extension not in MESH_FORMATS:
        raise MeshError(f"{name}: not a mesh file this renderer reads (the name must end in "
                        f"{', '.join(EXTENSIONS)})")
    return MESH_FORMATS[extension]


def peak_bytes_per_file_byte(name: str) -> int:
    """The reader's peak memory per byte read, for the file `name`; a name
    no reader takes gets OBJ's (parse_mesh refuses it after the read)."""
    return MESH_FORMATS.get(PurePath(name.replace("\\", "/")).suffix.lower(),
                            MESH_FORMATS[".obj"]).peak_bytes_per_file_byte


def parse_mesh(data: bytes, name: str, read_sibling: SiblingReader | None = None) -> MeshArrays:
    """The mesh file `name` (for messages; its extension picks the format)
    of bytes `data`. `read_sibling(uri)` reads a file a glTF names (its
    .bin buffers and images, relative to its folder) under the scene's read
    policy; it may raise MeshError or SceneError (passed on), or
    files.ReadError or OSError (reported as the file's error)."""
    return mesh_format(name).read(data, name, read_sibling)
