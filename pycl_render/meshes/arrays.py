"""What every mesh reader returns (MeshFile: the OBJ reader's ObjData, and
the materials a file brings) and the checks they share. A module of its
own so that the readers (mesh_ply.py, mesh_stl.py, mesh_gltf.py) and their
dispatch (mesh_formats.py) import it without importing each other."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..text import quoted
from .obj import ObjData, ObjError


@dataclass(frozen=True)
class FileMaterial:
    """A material a mesh file brings, in the spec's Phong terms."""

    name: str
    diffuse: tuple[float, float, float] = (0.8, 0.8, 0.8)
    specular: tuple[float, float, float] = (0.0, 0.0, 0.0)
    shininess: float = 1.0
    emission: tuple[float, float, float] = (0.0, 0.0, 0.0)
    texture: bytes | None = None  # the diffuse texture's image file, as read
    texture_name: str = ""        # for messages: its uri, or "image N"

    def phong(self) -> dict:
        """The material keys, as mtl.MtlMaterial.phong gives them (ambient = diffuse)."""
        return {"diffuse": self.diffuse, "ambient": self.diffuse, "specular": self.specular,
                "shininess": self.shininess, "emission": self.emission}


@dataclass(frozen=True)
class MeshFile:
    obj: ObjData
    # Indexed by obj.face_material (which indexes obj.material_names the
    # same way); empty for OBJ (its MTL libraries are read by the scene),
    # PLY and STL.
    materials: tuple[FileMaterial, ...] = ()
    warnings: tuple[str, ...] = ()  # each one line, naming the file



def constant(value: int, shape: tuple[int, ...]) -> np.ndarray:
    """A read-only int64 array of one value, of no memory (zero strides)."""
    return np.broadcast_to(np.int64(value), shape)


def obj_data(positions: np.ndarray, faces: np.ndarray, name: str, *,
             normals: np.ndarray | None = None, texcoords: np.ndarray | None = None,
             face_material: np.ndarray | None = None,
             material_names: tuple[str, ...] = ()) -> ObjData:
    """ObjData of a mesh whose normals and texcoords (when given) are per
    vertex, indexed as the positions are; faces (T, 3) 0-based, which each
    reader checks against the positions (naming its own rows). Arrays that
    only repeat one value take no memory
    and are read-only, as is `faces` when it is shared with face_normals
    or face_texcoords."""
    if len(faces) == 0:
        raise ObjError(f"{name}: no faces")
    check_finite(positions, name, "vertex coordinates")
    faces = np.ascontiguousarray(faces, np.int64)
    faces.flags.writeable = False
    count = len(faces)
    empty3, empty2 = np.zeros((0, 3)), np.zeros((0, 2))
    if normals is not None:
        check_finite(normals, name, "normals")
    if texcoords is not None:
        check_finite(texcoords, name, "texture coordinates")
    return ObjData(
        np.ascontiguousarray(positions, np.float64),
        empty3 if normals is None else np.ascontiguousarray(normals, np.float64),
        empty2 if texcoords is None else np.ascontiguousarray(texcoords, np.float64),
        faces,
        constant(-1, (count, 3)) if normals is None else faces,
        constant(-1, (count, 3)) if texcoords is None else faces,
        constant(-1, (count,)) if face_material is None else face_material,
        # 0 everywhere reads as a file without `s` statements: one smoothing
        # group (1 everywhere would mean the same, through a slower path).
        constant(0, (count,)),
        material_names, (0,) * len(material_names))


def check_finite(values: np.ndarray, name: str, what: str) -> None:
    """NaN and infinite numbers are refused, as the OBJ reader refuses them."""
    bad = ~np.isfinite(values)
    if bad.any():
        row = int(np.flatnonzero(bad.any(axis=tuple(range(1, values.ndim))))[0])
        raise ObjError(f"{name}: {what}: number {row:,} is not finite")



def short_name(text: str | bytes) -> str:
    """A file's own text for a message: escaped and short."""
    if isinstance(text, bytes):
        text = text.decode("latin-1")
    return quoted(text, 20)
