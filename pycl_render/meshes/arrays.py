"""What every mesh reader gives (MeshArrays: indexed positions, normals,
texture coordinates and per-face materials, as an OBJ file states them),
its one error type, and the checks the readers share. A module of its own
so that the readers (obj.py, ply.py, stl.py, gltf.py) and their registry
(formats.py) import it without importing each other."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..text import quoted

# Peak memory of a loaded mesh per triangle, beside the parse's (float64
# corners, edges and normals, shading normals, texture coordinates and
# the masks between them): checked once the triangles are counted, since
# a file of short face lines holds more triangles per byte than the
# per-byte estimates assume.
PEAK_BYTES_PER_TRIANGLE = 640


class MeshError(ValueError):
    """A mesh file that cannot be read, whatever its format: one line naming
    the file (and its line, element or accessor where that helps)."""


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """The sRGB curve's inverse (IEC 61966-2-1) of values in [0, 1]."""
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def without_map(slot: str) -> str:
    """How a material renders without its `slot` map, for warnings: an
    emission map masks the emission (none glows), the others multiply
    their factor (which then applies alone)."""
    return {"diffuse": "renders untextured",
            "emission": "renders without emission"}.get(slot, f"renders without its {slot} map")


@dataclass(frozen=True)
class FileTexture:
    """A texture a mesh file's material names (glTF): its image file as
    read, and how the material applies it."""

    image: bytes                # the image file's bytes (decoded by the scene)
    name: str                   # for messages: its uri, or "image N"
    key: str                    # "image N": one decoding however many materials use it
    # model.TextureMap's affine map of texture coordinates, in this
    # renderer's convention (v up), and a scalar map's channel
    transform: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0)
    channel: str = "l"
    uv_set: int = 0             # its texCoord: TEXCOORD_0 or TEXCOORD_1
    scale: float = 1.0          # a normalTexture's scale


@dataclass(frozen=True)
class FileMaterial:
    """A material a mesh file brings, in the spec's Phong terms."""

    name: str
    diffuse: tuple[float, float, float] = (0.8, 0.8, 0.8)
    specular: tuple[float, float, float] = (0.0, 0.0, 0.0)
    shininess: float = 1.0
    emission: tuple[float, float, float] = (0.0, 0.0, 0.0)
    maps: tuple[tuple[str, FileTexture], ...] = ()  # (slot of model.MAP_SLOTS, texture)
    roughness: float | None = None  # the factor a shininess map's value multiplies
    alpha: float = 1.0              # glTF MASK: baseColorFactor's alpha
    alpha_cutoff: float = 0.0       # glTF MASK's alphaCutoff; 0: opaque

    @property
    def texture(self) -> bytes | None:
        """The diffuse texture's image file, as read."""
        diffuse = dict(self.maps).get("diffuse")
        return None if diffuse is None else diffuse.image

    def phong(self) -> dict:
        """The material keys, as mtl.MtlMaterial.phong gives them (ambient = diffuse)."""
        return {"diffuse": self.diffuse, "ambient": self.diffuse, "specular": self.specular,
                "shininess": self.shininess, "emission": self.emission}


@dataclass
class MeshArrays:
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
    # "normal" / "texture" -> (corners whose index was out of range, first line):
    # those corners read as having none
    dropped: dict[str, tuple[int, int]] = field(default_factory=dict)
    subdivision_tags: int = 0                  # `t` statements skipped
    # The materials the file brings itself (glTF), indexed by face_material
    # as material_names is; empty where they come from MTL libraries (OBJ,
    # read by the scene) or the format has none (PLY, STL).
    materials: tuple[FileMaterial, ...] = ()
    warnings: tuple[str, ...] = ()  # the reader's, each one line naming the file
    # Vertex colours (glTF COLOR_0, PLY red, green, blue[, alpha]): (C, 4)
    # linear RGBA in [0, 1], and (T, 3) their indices per corner, -1 where
    # a corner has none (it is white); None where the file has none.
    colours: np.ndarray | None = None
    face_colours: np.ndarray | None = None
    # A second set of texture coordinates (glTF TEXCOORD_1), as the first:
    # (K1, 2), and (T, 3) indices per corner; None where the file has none.
    texcoords1: np.ndarray | None = None
    face_texcoords1: np.ndarray | None = None
    # Tangents (glTF TANGENT): (G, 4) unit xyz and the bitangent's sign w,
    # and (T, 3) indices per corner, -1 where a corner has none; None
    # where the file has none.
    tangents: np.ndarray | None = None
    face_tangents: np.ndarray | None = None

    def arrays(self) -> tuple[np.ndarray, ...]:
        return (self.positions, self.normals, self.texcoords, self.faces, self.face_normals,
                self.face_texcoords, self.face_material, self.face_smoothing)

def constant(value: int, shape: tuple[int, ...]) -> np.ndarray:
    """A read-only int64 array of one value, of no memory (zero strides)."""
    return np.broadcast_to(np.int64(value), shape)


def mesh_arrays(positions: np.ndarray, faces: np.ndarray, name: str, *,
                normals: np.ndarray | None = None, texcoords: np.ndarray | None = None,
                face_material: np.ndarray | None = None,
                material_names: tuple[str, ...] = (),
                materials: tuple[FileMaterial, ...] = (),
                warnings: tuple[str, ...] = (),
                normal_faces: np.ndarray | None = None,
                texcoord_faces: np.ndarray | None = None,
                colours: np.ndarray | None = None,
                colour_faces: np.ndarray | None = None,
                texcoords1: np.ndarray | None = None,
                texcoord1_faces: np.ndarray | None = None,
                tangents: np.ndarray | None = None,
                tangent_faces: np.ndarray | None = None) -> MeshArrays:
    """MeshArrays of a mesh whose normals and texcoords (when given) are per
    vertex, indexed as the positions are; faces (T, 3) 0-based, which each
    reader checks against the positions (naming its own rows).
    `normal_faces` / `texcoord_faces`: (T,) bool, the faces that have them
    (the others' corners have none), where not every face does (a glTF
    primitive without NORMAL beside one with it); `colours` (per vertex,
    RGBA) and `colour_faces`, `texcoords1` and `tangents` likewise. Arrays that only repeat
    one value take no memory and are read-only, as is `faces` when it is
    shared with face_normals or face_texcoords."""
    if len(faces) == 0:
        raise MeshError(f"{name}: no faces")
    check_finite(positions, name, "vertex coordinates")
    faces = np.ascontiguousarray(faces, np.int64)
    faces.flags.writeable = False
    count = len(faces)
    empty3, empty2 = np.zeros((0, 3)), np.zeros((0, 2))
    if normals is not None:
        check_finite(normals, name, "normals")
    if texcoords is not None:
        check_finite(texcoords, name, "texture coordinates")
    if colours is not None:
        check_finite(colours, name, "vertex colours")
    if texcoords1 is not None:
        check_finite(texcoords1, name, "second texture coordinates")
    if tangents is not None:
        check_finite(tangents, name, "tangents")
    return MeshArrays(
        np.ascontiguousarray(positions, np.float64),
        empty3 if normals is None else np.ascontiguousarray(normals, np.float64),
        empty2 if texcoords is None else np.ascontiguousarray(texcoords, np.float64),
        faces,
        _corner_indices(faces, normals is not None, normal_faces),
        _corner_indices(faces, texcoords is not None, texcoord_faces),
        constant(-1, (count,)) if face_material is None else face_material,
        # 0 everywhere reads as a file without `s` statements: one smoothing
        # group (1 everywhere would mean the same, through a slower path).
        constant(0, (count,)),
        material_names, (0,) * len(material_names), materials=materials, warnings=warnings,
        colours=None if colours is None else np.ascontiguousarray(colours, np.float64),
        face_colours=None if colours is None else _corner_indices(faces, True, colour_faces),
        texcoords1=None if texcoords1 is None else np.ascontiguousarray(texcoords1, np.float64),
        face_texcoords1=None if texcoords1 is None else
        _corner_indices(faces, True, texcoord1_faces),
        tangents=None if tangents is None else np.ascontiguousarray(tangents, np.float64),
        face_tangents=None if tangents is None else _corner_indices(faces, True, tangent_faces))


def _corner_indices(faces: np.ndarray, given: bool, mask: np.ndarray | None) -> np.ndarray:
    """The per-corner indices of a per-vertex attribute: `faces` where the
    face has it, -1 elsewhere."""
    if not given:
        return constant(-1, faces.shape)
    if mask is None or mask.all():
        return faces
    return np.where(mask[:, None], faces, -1)


def check_finite(values: np.ndarray, name: str, what: str, row: str = "number") -> None:
    """MeshError naming the first `row` (of `values`' first axis) that holds
    a NaN or an infinity: every reader refuses them, as the OBJ reader
    refuses a line of them."""
    bad = ~np.isfinite(values)
    if bad.any():
        first = int(np.flatnonzero(bad.any(axis=tuple(range(1, values.ndim))))[0])
        raise MeshError(f"{name}: {what}: {row} {first:,} is not finite")



def short_name(text: str | bytes) -> str:
    """A file's own text for a message: escaped and short."""
    if isinstance(text, bytes):
        text = text.decode("latin-1")
    return quoted(text, 20)
