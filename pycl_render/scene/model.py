"""The scene model: immutable objects a scene file becomes (see
docs/scene-format.md for every key and default), read by the renderers."""

from __future__ import annotations

import dataclasses
import hashlib
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from ..geometry import transform_matrix, unit_vectors
from .animation import Animation, apply_values
from .reads import Vec3
from .settings import RenderSettings


@dataclass(frozen=True)
class Camera:
    """A scene's `[camera]` table (docs/scene-format.md, "Camera and
    pixels"); `camera.fit` is applied when the scene loads, and `fitted`
    says it was."""

    position: Vec3
    look_at: Vec3
    up: Vec3 = (0.0, 1.0, 0.0)
    fov: float = 45.0
    fitted: bool = False  # placed by camera.fit (its range errors say so)


# The material parameters a texture may give (docs/scene-format.md,
# "Textures"), in the order the kernels' pr_material holds their maps.
MAP_SLOTS = ("diffuse", "ambient", "specular", "shininess", "emission", "alpha", "normal",
             "bump", "specular_weight")
COLOUR_SLOTS = ("diffuse", "ambient", "specular", "emission")  # sRGB; the others are data
# A scalar map's channel: 0..3 of the texel (r, g, b, a), or its luminance.
CHANNELS = {"r": 0, "g": 1, "b": 2, "a": 3, "l": 4}
IDENTITY_UV = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0)


@dataclass(frozen=True)
class TextureMap:
    """One texture applied to one material parameter: which texture, the
    affine map of the hit's texture coordinates into it (u' = a u + b v +
    c, v' = d u + e v + f, in this renderer's convention, v up), for a
    scalar map the channel it reads, and for a normal or bump map its
    strength (glTF normalTexture.scale, MTL -bm)."""

    texture: int                       # index into Scene.textures
    transform: tuple[float, ...] = IDENTITY_UV  # (a, b, c, d, e, f)
    channel: str = "l"                 # scalar maps (shininess): a key of CHANNELS
    uv_set: int = 0                    # the texture coordinates it reads: 0, or 1 (TEXCOORD_1)
    scale: float = 1.0                 # normal maps: x and y's factor; bump maps: the height's

    @property
    def moves_whole(self) -> bool:
        """Whether moving coordinates by whole numbers moves its lookup by
        whole numbers too (an integer matrix: the texture wraps alike)."""
        a, b, _, d, e, _ = self.transform
        return all(float(x).is_integer() for x in (a, b, d, e))


@dataclass(frozen=True)
class Material:
    name: str
    diffuse: Vec3 = (0.8, 0.8, 0.8)
    ambient: Vec3 = (0.8, 0.8, 0.8)
    specular: Vec3 = (0.0, 0.0, 0.0)
    shininess: float = 1.0
    emission: Vec3 = (0.0, 0.0, 0.0)
    # (slot, map) for each parameter a texture gives, slots of MAP_SLOTS
    maps: tuple[tuple[str, TextureMap], ...] = ()
    # glTF: the roughnessFactor, which a shininess map's value multiplies
    # before the Walter mapping to n; None (MTL): the map multiplies n itself
    roughness: float | None = None
    # Alpha cutouts: a hit whose alpha (this factor, times the alpha map's
    # value and the vertex colours' alpha) is below the cutoff is no hit;
    # a cutoff of 0 is opaque (nothing is tested)
    alpha: float = 1.0
    alpha_cutoff: float = 0.0

    def map(self, slot: str) -> TextureMap | None:
        return dict(self.maps).get(slot)

    @property
    def texture(self) -> int:
        """The diffuse texture's index into Scene.textures, -1 for none."""
        diffuse = self.map("diffuse")
        return -1 if diffuse is None else diffuse.texture


@dataclass(frozen=True)
class Light:
    kind: str
    position: Vec3 | None = None
    direction: Vec3 | None = None
    intensity: Vec3 = (1.0, 1.0, 1.0)
    attenuation: Vec3 = (1.0, 0.0, 0.0)
    cutoff: float | None = None  # degrees, spot only
    falloff: float = 0.0


@dataclass(frozen=True)
class Sphere:
    center: Vec3
    radius: float
    material: int


@dataclass(frozen=True)
class Plane:
    point: Vec3
    normal: Vec3
    material: int


@dataclass(frozen=True)
class Triangle:
    vertices: tuple[Vec3, Vec3, Vec3]
    material: int


@dataclass(frozen=True)
class Transform:
    scale: Vec3 = (1.0, 1.0, 1.0)
    rotate: Vec3 = (0.0, 0.0, 0.0)  # degrees about x, then y, then z
    translate: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class MatrixTransform:
    """An affine placement by its matrix's top three rows (world = M [x y z
    1]): an instance's 4x4 matrix, or its placement after its object's
    `transform` (docs/scene-format.md, "Instances")."""

    rows: tuple[tuple[float, float, float, float], ...]


@dataclass(frozen=True, eq=False)
class Mesh:
    file: Path
    material: int  # of faces without a material of their own (and all, when the scene says)
    smooth: bool | float | None = None  # the `smooth` key: unset, flat/smooth, crease angle
    transform: Transform | MatrixTransform = Transform()
    # Filled by the loader: float64 (T, 3, 3) world-space corners, (T, 3, 3)
    # unit vertex normals when smooth shading applies, each face's material
    # index when the file brings materials (else None: `material` for all),
    # and the (T, 3, 2) texture coordinates of its corners, if the file has any.
    corners: Any = None
    normals: Any = None
    face_material: Any = None
    texcoords: Any = None
    vertices: int = 0  # in its file
    # (T, 2) whole numbers each face's texcoords were moved by (meshes/load.py):
    # texcoords + texcoord_shift are the file's, which the uv pass gives.
    texcoord_shift: Any = None
    # (T,) bool: faces shaded flat in a mesh with normals (PlacedMesh.flat)
    flat_faces: Any = None
    # (T, 3, 4) linear RGBA vertex colours per corner (white where the file
    # gives none), None without: they multiply kd (and ka)
    colours: Any = None
    # (T, 3, 2) the second texture coordinates (glTF TEXCOORD_1), None without
    texcoords1: Any = None
    # (T, 3, 4) unit tangents per corner (xyz) and the bitangent's sign (w,
    # +-1) where a face's material has a normal map (the file's TANGENT, else
    # computed: meshes/tangents.py); zeros elsewhere; None when no face has one
    tangents: Any = None
    # An instance of a mesh object with `transforms`: (its [[objects]]
    # table's index, the instance's index); None for a mesh placed once.
    instance: tuple[int, int] | None = None
    # What an instance was carried from: (the placed mesh, its 4x4 matrix as
    # nested tuples). It pickles as those, so a scene of N instances is sent
    # to a worker with one copy of its mesh (pickle shares the placed mesh);
    # a replace() of an instance's arrays must set it to None.
    carried_from: tuple | None = field(default=None, repr=False, compare=False)

    def carried(self, matrix: np.ndarray, instance: tuple[int, int]) -> Mesh:
        """This placed mesh carried by the 4x4 affine `matrix` (invertible):
        corners and tangents by it, shading normals by its inverse transpose,
        normalised, and turned by a mirroring matrix to agree with the faces'
        winding, which it turns (docs/scene-format.md, "Instances")."""
        linear, shift = matrix[:3, :3], matrix[:3, 3]
        mirror = np.linalg.slogdet(linear)[0] < 0  # the sign, without the 1e900 of a 1e300 scale
        normals = tangents = None
        if self.normals is not None:
            # rows: (L^-T n)^T; unit_vectors: a 1e300 scale's 1e-300 normals too
            normals = unit_vectors(self.normals @ np.linalg.inv(linear))
            if mirror:
                normals = -normals
        if self.tangents is not None:
            tangents = self.tangents.copy()
            tangents[..., :3] = unit_vectors(tangents[..., :3] @ linear.T)  # zeros stay zeros
        rows = (matrix @ transform_matrix(self.transform))[:3]
        return dataclasses.replace(
            self, transform=MatrixTransform(tuple(tuple(float(x) for x in r) for r in rows)),
            corners=self.corners @ linear.T + shift, normals=normals, tangents=tangents,
            instance=instance, carried_from=(self, tuple(map(tuple, matrix.tolist()))))

    def __reduce__(self):
        if self.carried_from is None:
            return super().__reduce__()
        placed, matrix = self.carried_from
        return _carried, (placed, matrix, self.instance)

    @property
    def shaded_smooth(self) -> bool:
        """Whether its faces interpolate vertex normals."""
        return self.normals is not None

    def face_materials(self) -> np.ndarray:
        """(T,) the material index of each face."""
        if self.face_material is not None:
            return self.face_material
        return np.full(len(self.corners), self.material, np.int32)

    @cached_property
    def extent(self) -> float:
        """The largest coordinate magnitude of its corners (0 for no faces)."""
        if self.corners is None or not len(self.corners):
            return 0.0
        return float(np.abs(self.corners).max())

    @cached_property
    def fingerprint(self) -> bytes:
        """Digest of what is rendered: material, shading and the world-space
        arrays (not the file's name). Hashed once per loaded mesh."""
        digest = hashlib.blake2b(repr((self.material, self.smooth, self.transform)).encode(),
                                 digest_size=16)
        for array in (self.corners, self.normals, self.face_material, self.texcoords,
                      self.texcoord_shift, self.flat_faces, self.colours, self.texcoords1,
                      self.tangents):
            if array is not None:
                array = np.ascontiguousarray(array)
                digest.update(f"{array.dtype}{array.shape}".encode())
                digest.update(memoryview(array).cast("B"))
        return digest.digest()


def _carried(placed: Mesh, matrix: tuple, instance: tuple[int, int]) -> Mesh:
    """An instance, made again where it is unpickled (Mesh.__reduce__)."""
    return placed.carried(np.array(matrix, np.float64), instance)


def object_keys(objects) -> list[str]:
    """Each object's key in its scene file, for messages: `objects[i]`, i
    its [[objects]] table, and `objects[i].transforms[k]` for instance k
    of a mesh with transforms (which stands for one object an instance)."""
    keys, table = [], 0
    for obj in objects:
        instance = getattr(obj, "instance", None)
        if instance is not None:
            table = instance[0]
            keys.append(f"objects[{table}].transforms[{instance[1]}]")
        else:
            keys.append(f"objects[{table}]")
        table += 1
    return keys


@dataclass(frozen=True, eq=False)
class Scene:
    source: str  # the file as the user named it, for messages
    render: RenderSettings
    camera: Camera
    ambient: Vec3 = (0.0, 0.0, 0.0)
    materials: tuple[Material, ...] = ()
    lights: tuple[Light, ...] = ()
    objects: tuple[Sphere | Plane | Triangle | Mesh, ...] = ()
    animation: Animation | None = None
    warnings: tuple[str, ...] = field(default=(), compare=False)
    textures: tuple = ()  # textures.Texture, of the materials OBJ files bring

    @property
    def stem(self) -> str:
        return Path(self.source).stem

    @property
    def frame_count(self) -> int:
        return self.animation.frames if self.animation else 1

    @cached_property
    def fingerprint(self) -> bytes:
        """Digest of everything a render reads (not the file name or the
        warnings): equal for scenes of equal content, in any process, so a
        renderer can tell a scene it has already uploaded."""
        digest = hashlib.blake2b(repr((self.render, self.camera, self.ambient, self.materials,
                                       self.lights, self.animation)).encode(), digest_size=16)
        digest.update(self.geometry_fingerprint)
        return digest.digest()

    @cached_property
    def geometry_fingerprint(self) -> bytes:
        """Digest of the objects alone: equal for the frames of an animation
        that moves only the camera and the lights, whose geometry a renderer
        then packs and uploads once."""
        digest = hashlib.blake2b(digest_size=16)
        for obj in self.objects:
            digest.update(obj.fingerprint if isinstance(obj, Mesh) else repr(obj).encode())
        for texture in self.textures:  # packed with the geometry: a frame changes neither
            digest.update(texture.digest)
        return digest.digest()

    @cached_property
    def extent(self) -> float:
        """The largest coordinate magnitude of its points (camera, lights,
        spheres with their radius, plane points, vertices, and the positions
        its animation keys set): the scale that decides what the precision
        can render (EXTENT_RANGE)."""
        values = [*self.camera.position, *self.camera.look_at]
        for light in self.lights:
            values += light.position or ()
        for obj in self.objects:
            if isinstance(obj, Sphere):
                values += [abs(c) + obj.radius for c in obj.center]
            elif isinstance(obj, Plane):
                values += obj.point
            elif isinstance(obj, Triangle):
                values += [c for v in obj.vertices for c in v]
            else:
                values.append(obj.extent)
        if self.animation is not None:
            for name, (_, track) in self.animation.tracks.items():
                if not name.endswith((".direction", ".intensity", ".fov")):
                    values += [c for value in track for c in value]
        return max(abs(v) for v in values)

    def with_render(self, **changes: Any) -> Scene:
        """A copy with some render settings replaced (command-line overrides),
        checked as the file format checks them (SceneError naming the key)."""
        return dataclasses.replace(self, render=self.render.replaced(self.source, **changes))

    def at_frame(self, frame: int) -> Scene:
        """The static scene of animation frame `frame` (1-based). It keeps
        the animation's extent: an animation is within a precision's range
        of scales, or not, as a whole (no frame of a batch is refused late)."""
        if self.animation is None:
            return self
        static = apply_values(self, self.animation.values_at(frame))
        static.__dict__["extent"] = self.extent  # the cached_property's slot
        return static
