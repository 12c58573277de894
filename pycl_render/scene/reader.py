"""Scene files -> validated, immutable `Scene` objects.

The format and every default are defined in the spec (scene-format.md) and
restated in the README. Everything is checked here, before any rendering, and
every problem is a `SceneError` whose message names the file and the key path
(``scene.toml: lights[2].cutoff: must be in (0, 90], got 120``).
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import json
import math
import os
import re
import tomllib
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from .. import constants
from ..errors import SceneError
from ..files import MAX_SCENE_BYTES, ReadError, ReadPolicy, read_regular
from ..geometry import degenerate_triangles
from ..limits import MAX_COLOUR, MAX_EXPONENT
from ..resources import available_host_bytes, gib
from ..text import display, quoted
from .animation import PATHS_HELP, Animation, apply_values, parse_path
from .file_materials import FileMaterials
from .framing import DEFAULT_FIT_MARGIN, MAX_FIT_MARGIN, fit_camera, scene_bounds
from .passes import PASSES

Vec3 = tuple[float, float, float]

MAX_SIZE = 16384
MAX_SAMPLES = 1024
MAX_FRAMES = 100000
MAX_NESTING = 32  # tables and arrays in a scene file nest at most this deep (the format needs 6)
MAX_VALUES = 1_000_000  # numbers, strings, tables and lists in one scene file (meshes: OBJ)
MAX_KEY_LENGTH = 256    # characters in one key (the format's longest is under 40)
# The largest coordinate magnitude of a scene (Scene.extent) each precision
# renders correctly. Measured by scaling the stability tests' scenes (the
# extent is 5 to 50 times the scale): fp32 matched the reference (PSNR over
# 139 dB, no acne, no leaks) from scale 1e-14 to 1e12 and lost the image at
# 1e-15 and 1e13; fp64 held from 1e-40 to 1e40. Both stay NaN-free beyond.
EXTENT_RANGE = {"fp32": (1e-12, 1e12), "fp64": (1e-30, 1e30)}
MODELS = ("phong", "blinn")
PRECISIONS = ("fp32", "fp64")
TRIANGLE_TESTS = ("watertight", "moller")
KERNEL_PATHS = ("packets", "rays")
RAY_BVHS = ("binary", "wide8")  # the rays path's tree (features.py, Features.ray_bvh)
LIGHT_KINDS = tuple(constants.LIGHT_KINDS)  # "point", "spot", "directional"
OBJECT_KINDS = ("sphere", "plane", "triangle", "mesh")


# --------------------------------------------------------------------------
# The scene model


@dataclass(frozen=True)
class RenderSettings:
    width: int = 640
    height: int = 480
    samples: int = 1
    background: Vec3 = (0.0, 0.0, 0.0)
    model: str = "phong"
    shadows: bool = True
    gamma: float | str = "srgb"  # 8-bit output: "srgb", or a power-law exponent
    precision: str = "fp32"
    fast_math: bool = False
    triangle_test: str = "watertight"
    kernels: str | None = None  # "packets" | "rays"; None: the device's (see features.py)
    ray_bvh: str | None = None  # the rays path's tree: "binary" | "wide8" (see features.py)
    passes: tuple[str, ...] = ()  # per-pixel passes (passes.PASSES), in PASSES order

    @property
    def samples_per_axis(self) -> int:
        return math.isqrt(self.samples)


@dataclass(frozen=True)
class Camera:
    position: Vec3
    look_at: Vec3
    up: Vec3 = (0.0, 1.0, 0.0)
    fov: float = 45.0
    fitted: bool = False  # placed by camera.fit (its range errors say so)


@dataclass(frozen=True)
class Material:
    name: str
    diffuse: Vec3 = (0.8, 0.8, 0.8)
    ambient: Vec3 = (0.8, 0.8, 0.8)
    specular: Vec3 = (0.0, 0.0, 0.0)
    shininess: float = 1.0
    emission: Vec3 = (0.0, 0.0, 0.0)
    texture: int = -1  # index into Scene.textures (MTL map_Kd), -1 for none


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


@dataclass(frozen=True, eq=False)
class Mesh:
    file: Path
    material: int  # of faces without a material of their own (and all, when the scene says)
    smooth: bool | float | None = None  # the `smooth` key: unset, flat/smooth, crease angle
    transform: Transform = Transform()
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
                      self.texcoord_shift):
            if array is not None:
                array = np.ascontiguousarray(array)
                digest.update(f"{array.dtype}{array.shape}".encode())
                digest.update(memoryview(array).cast("B"))
        return digest.digest()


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
        settings = {**{f.name: getattr(self.render, f.name)
                       for f in dataclasses.fields(RenderSettings)}, **changes}
        render = _Reader(self.source, Path("."), None).render(settings)
        return dataclasses.replace(self, render=render)

    def at_frame(self, frame: int) -> Scene:
        """The static scene of animation frame `frame` (1-based). It keeps
        the animation's extent: an animation is within a precision's range
        of scales, or not, as a whole (no frame of a batch is refused late)."""
        if self.animation is None:
            return self
        static = apply_values(self, self.animation.values_at(frame))
        static.__dict__["extent"] = self.extent  # the cached_property's slot
        return static


# --------------------------------------------------------------------------
# Public entry points


def load_scene(path: str | Path, policy: ReadPolicy | None = None) -> Scene:
    """Read and validate a `.toml` or `.json` scene file; `policy` says
    which other files it may read (default: ReadPolicy.from_env(), see files.py)."""
    if not isinstance(path, (str, os.PathLike)):
        raise SceneError(f"load_scene: needs a file path, got {type(path).__name__}")
    path = Path(path)
    name = str(path)
    if path.suffix.lower() not in (".toml", ".json"):
        raise SceneError(f"{name}: unsupported scene file type (use .toml or .json)")
    try:
        raw = read_regular(path, MAX_SCENE_BYTES, "the limit for scene files")
    except FileNotFoundError:
        raise SceneError(f"{name}: no such file") from None
    except ReadError as exc:
        raise SceneError(f"{name}: {exc}") from None
    except OSError as exc:
        raise SceneError(f"{name}: cannot read: {exc.strerror}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise SceneError(f"{name}: not UTF-8 text") from None
    if path.suffix.lower() == ".toml":
        _check_toml_keys(text, name)
    try:
        if path.suffix.lower() == ".toml":
            data = tomllib.loads(text)
        else:
            data = json.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{name}: invalid TOML: {exc}") from None
    except json.JSONDecodeError as exc:
        raise SceneError(f"{name}: invalid JSON: {exc.msg} (line {exc.lineno})") from None
    except RecursionError:
        raise SceneError(f"{name}: nested deeper than {MAX_NESTING} levels") from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        kind = "TOML" if path.suffix.lower() == ".toml" else "JSON"
        raise SceneError(f"{name}: invalid {kind}: {quoted(str(exc), 80)}") from None
    return scene_from_dict(data, source=name, base_dir=path.parent, policy=policy)


def check_extent(scene: Scene, precision: str | None = None) -> None:
    """SceneError unless the scene's scale is one `precision` (default: the
    scene's render.precision) renders correctly (EXTENT_RANGE); for fp32, it
    says when fp64 would. Checked where the precision is final: by the job
    loop once overrides apply, by `validate`, and by Renderer.render."""
    precision = precision or scene.render.precision
    if precision == "fp32":
        _check_fp32_texcoords(scene)
    lo, hi = EXTENT_RANGE[precision]
    extent = scene.extent
    if lo <= extent <= hi:
        return
    advice = "scale the scene"
    fp64_lo, fp64_hi = EXTENT_RANGE["fp64"]
    if precision == "fp32" and fp64_lo <= extent <= fp64_hi:
        advice = "use --precision fp64 (render.precision = \"fp64\"), or scale the scene"
    cause = ""
    camera = scene.camera
    if camera.fitted and max(map(abs, camera.position)) == extent:
        cause = (f" (camera.fit put the camera there, to frame the scene in a "
                 f"{_fmt(camera.fov)} degree fov)")
        advice = "widen camera.fov, or place the camera without camera.fit"
    raise SceneError(f"{scene.source}: render.precision: {precision} renders scenes whose largest "
                     f"coordinate is in [{_fmt(lo)}, {_fmt(hi)}], this one's is {extent:.4g}"
                     f"{cause}; {advice}")


FLOAT32_MAX = float(np.finfo(np.float32).max)


def _check_fp32_texcoords(scene: Scene) -> None:
    """SceneError when a mesh's texture coordinates (as packed: reduced per
    face) overflow float32: an infinite coordinate has no texel."""
    for i, obj in enumerate(scene.objects):
        if isinstance(obj, Mesh) and obj.texcoords is not None and len(obj.texcoords):
            largest = float(np.max(np.abs(obj.texcoords)))
            if largest > FLOAT32_MAX:
                raise SceneError(f"{scene.source}: objects[{i}].file: texture coordinates up to "
                                 f"{largest:.4g} are beyond fp32's range ({FLOAT32_MAX:.4g}); "
                                 "use --precision fp64 (render.precision = \"fp64\")")


def _check_shape(data: Any, source: str) -> None:
    """SceneError when `data` nests deeper than MAX_NESTING, holds more than
    MAX_VALUES values, or has a key longer than MAX_KEY_LENGTH (checked
    without recursion, before anything else reads it)."""
    count, stack = 0, [(data, 1)]
    while stack:
        value, depth = stack.pop()
        count += 1
        if count > MAX_VALUES:
            raise SceneError(f"{source}: more than {MAX_VALUES:,} values (meshes belong in OBJ "
                             "files)")
        if isinstance(value, dict):
            for key in value:
                if isinstance(key, str) and len(key) > MAX_KEY_LENGTH:
                    raise SceneError(f"{source}: key {quoted(key)} is {len(key):,} characters "
                                     f"long, more than {MAX_KEY_LENGTH}")
            value = list(value.values())
        if isinstance(value, list):
            if depth > MAX_NESTING:
                raise SceneError(f"{source}: nested deeper than {MAX_NESTING} levels")
            stack.extend((item, depth + 1) for item in value)


# Strings and comments of TOML text, blanked out before dots are counted.
_TOML_STRINGS = re.compile(r'"""[\s\S]*?"""|\'\'\'[\s\S]*?\'\'\'|"(?:[^"\\\n]|\\.)*"|'
                           r"'[^'\n]*'|#[^\n]*")
_TOML_KEY_RUN = re.compile(r'[A-Za-z0-9_\-". \t]+')


def _check_toml_keys(text: str, source: str) -> None:
    """SceneError for a dotted key of more than MAX_NESTING parts, before
    tomllib sees it: it takes time and memory quadratic in the parts (100,000
    took over 60 s and 6 GB)."""
    bare = _TOML_STRINGS.sub('""', text)
    for run in _TOML_KEY_RUN.finditer(bare):
        if run.group().count(".") >= MAX_NESTING:
            raise SceneError(f"{source}: nested deeper than {MAX_NESTING} levels (a dotted key "
                             f"of {run.group().count('.') + 1:,} parts)")


def scene_from_dict(data: dict, source: str = "<dict>", base_dir: str | Path = ".",
                    policy: ReadPolicy | None = None) -> Scene:
    """Validate a scene given as a plain dict (the parsed form of a scene
    file); its mesh paths are relative to `base_dir`, and may not leave its
    tree unless `policy` allows (default: ReadPolicy.from_env())."""
    if not isinstance(source, str):
        raise SceneError(f"scene_from_dict: source must be a string, got {type(source).__name__}")
    if not isinstance(base_dir, (str, os.PathLike)):
        raise SceneError(f"{source}: base_dir must be a folder path, got {type(base_dir).__name__}")
    _check_shape(data, source)
    return _Reader(source, Path(base_dir), policy).scene(data)


# --------------------------------------------------------------------------
# Validation


def _fmt(value: Any) -> str:
    if isinstance(value, int) and not isinstance(value, bool) and abs(value).bit_length() > 200:
        return f"an integer of about {int(abs(value).bit_length() * 0.30103) + 1} digits"
    if isinstance(value, float) and value.is_integer() and abs(value) < 1e9:
        return str(int(value))
    if isinstance(value, float) and float(f"{value:g}") == value:
        return f"{value:g}"  # 1e+12, not 1000000000000
    if isinstance(value, str):
        return quoted(value)  # escaped and short: a scene's strings reach a terminal
    text = str(value)
    return text if len(text) <= 60 else text[:60] + "..."


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


class _Reader:
    def __init__(self, source: str, base_dir: Path, policy: ReadPolicy | None):
        self.source = source
        self.base_dir = base_dir
        self.policy = policy
        self.warnings: list[str] = []

    def read_file(self, file: str, path: str) -> bytes:
        """The bytes of the file a scene names at key `path`, if it may read it."""
        if self.policy is None:
            try:
                self.policy = ReadPolicy.from_env()
            except ValueError as exc:
                raise self.fail(path, str(exc)) from None
        try:
            return self.policy.read(Path(file), self.base_dir)
        except FileNotFoundError:
            raise self.fail(path, f"{display(file)}: no such file") from None
        except ReadError as exc:
            raise self.fail(path, f"{display(file)}: {exc}") from None
        except OSError as exc:
            raise self.fail(path, f"{display(file)}: cannot read: {exc.strerror}") from None
        except ValueError:  # a lone surrogate in the name (ReadPolicy refuses NUL bytes)
            raise self.fail(path, f"{quoted(file)}: not a usable path") from None

    def fail(self, path: str, message: str) -> SceneError:
        prefix = f"{self.source}: {path}: " if path else f"{self.source}: "
        return SceneError(prefix + message)

    # ---- generic checks -------------------------------------------------

    def table(self, value: Any, path: str, allowed: tuple[str, ...]) -> dict:
        if not isinstance(value, dict):
            raise self.fail(path, f"must be a table, got {type(value).__name__}")
        for key in value:
            if key not in allowed:
                where = f"{path}.{display(key)}" if path else display(key)
                guess = suggest(key, allowed)
                raise self.fail(where, "unknown key" + (f" (did you mean {guess}?)" if guess
                                                        else ""))
        return value

    def require(self, table: dict, key: str, path: str) -> Any:
        if key not in table:
            raise self.fail(_join(path, key), "missing required key")
        return table[key]

    def number(self, value: Any, path: str, lo: float | None = None, hi: float | None = None,
               lo_open: bool = False, hi_open: bool = False) -> float:
        if not _is_number(value):
            raise self.fail(path, f"must be a number, got {_type_name(value)}")
        try:
            value = float(value)
        except OverflowError:  # an integer beyond the double range
            raise self.fail(path, "must be finite, got an integer beyond the double range") \
                from None
        if not math.isfinite(value):
            raise self.fail(path, f"must be finite, got {_fmt(value)}")
        bad_lo = lo is not None and (value <= lo if lo_open else value < lo)
        bad_hi = hi is not None and (value >= hi if hi_open else value > hi)
        if bad_lo or bad_hi:
            if lo is not None and hi is not None:
                interval = (f"{'(' if lo_open else '['}{_fmt(lo)}, "
                            f"{_fmt(hi)}{')' if hi_open else ']'}")
                raise self.fail(path, f"must be in {interval}, got {_fmt(value)}")
            if lo is not None:
                raise self.fail(path, f"must be {'>' if lo_open else '>='} {_fmt(lo)}, "
                                      f"got {_fmt(value)}")
            raise self.fail(path, f"must be {'<' if hi_open else '<='} {_fmt(hi)}, "
                                  f"got {_fmt(value)}")
        return value

    def integer(self, value: Any, path: str, lo: int, hi: int) -> int:
        if not _is_number(value) or (isinstance(value, float) and not value.is_integer()):
            raise self.fail(path, "must be an integer, got "
                                  f"{_fmt(value) if _is_number(value) else _type_name(value)}")
        if not lo <= value <= hi:
            raise self.fail(path, f"must be in [{lo}, {hi}], got {_fmt(value)}")
        return int(value)

    def boolean(self, value: Any, path: str) -> bool:
        if not isinstance(value, bool):
            raise self.fail(path, f"must be true or false, got {_type_name(value)}")
        return value

    def choice(self, value: Any, path: str, options: tuple[str, ...]) -> str:
        if not isinstance(value, str) or value not in options:
            listed = " | ".join(f'"{o}"' for o in options)
            guess = suggest(value, options)
            raise self.fail(path, f"must be one of {listed}, got {_fmt(value)}" +
                            (f' (did you mean "{guess}"?)' if guess else ""))
        return value

    def vec3(self, value: Any, path: str, nonneg: bool = False, nonzero: bool = False,
             hi: float | None = None) -> Vec3:
        if not isinstance(value, (list, tuple)) or len(value) != 3:
            raise self.fail(path, "must be a list of 3 numbers, got "
                                  f"{_fmt(value) if not isinstance(value, dict) else 'a table'}")
        out = []
        for i, item in enumerate(value):
            out.append(self.number(item, f"{path}[{i}]", lo=0.0 if nonneg else None, hi=hi))
        if nonzero and not any(out):
            raise self.fail(path, "must not be the zero vector")
        return tuple(out)  # type: ignore[return-value]

    def color(self, value: Any, path: str) -> Vec3:
        return self.vec3(value, path, nonneg=True, hi=MAX_COLOUR)

    # ---- sections -------------------------------------------------------

    def scene(self, data: Any) -> Scene:
        data = self.table(data, "", ("render", "camera", "ambient", "materials", "lights",
                                     "objects", "animation"))
        render = self.render(data.get("render", {}))
        camera = self.camera(self.require(data, "camera", ""))
        ambient_t = self.table(data.get("ambient", {}), "ambient", ("intensity",))
        ambient = self.color(ambient_t.get("intensity", [0, 0, 0]), "ambient.intensity")
        materials, names = self.materials(data.get("materials", {}))
        lights = self.lights(data.get("lights", []))
        self.file_materials = FileMaterials(self, len(materials), Material)
        objects = self.objects(data.get("objects", []), names)
        materials += self.file_materials.added()
        if self.fit:
            camera = self.fitted(camera, objects, render)
        scene = Scene(self.source, render, camera, ambient, materials, lights, objects,
                      textures=self.file_materials.textures())
        if "animation" in data:
            animation = self.animation(data["animation"], scene)
            moved = sorted(set(animation.tracks) & {"camera.position", "camera.look_at"})
            if self.fit and moved:
                raise self.fail("camera.fit", f"cannot be combined with animated "
                                              f"{' and '.join(moved)} (fit places the camera)")
            scene = dataclasses.replace(scene, animation=animation)
            # check_frame reads only these: each frame sets just them (the
            # cost is frames x their tracks, not frames x every key).
            checked = [name for name in animation.tracks if name in ("camera.position",
                       "camera.look_at") or name.endswith(".direction")]
            static = dataclasses.replace(scene, animation=None)
            if not checked:  # every frame passes or fails as the first does
                self.check_frame(static, "animation: frame 1: ")
            for frame in range(1, animation.frames + 1 if checked else 1):
                values = animation.values_at(frame, checked)
                self.check_frame(apply_values(static, values), f"animation: frame {frame}: ")
        else:
            self.check_frame(scene, "")
        return dataclasses.replace(scene, warnings=tuple(self.warnings))

    def render(self, value: Any) -> RenderSettings:
        t = self.table(value, "render", tuple(f.name for f in dataclasses.fields(RenderSettings)))
        d = RenderSettings()
        samples = self.integer(t.get("samples", d.samples), "render.samples", 1, MAX_SAMPLES)
        if math.isqrt(samples) ** 2 != samples:
            raise self.fail("render.samples",
                            f"must be a perfect square (1, 4, 9, 16, ...), got {samples}")
        return RenderSettings(
            width=self.integer(t.get("width", d.width), "render.width", 1, MAX_SIZE),
            height=self.integer(t.get("height", d.height), "render.height", 1, MAX_SIZE),
            samples=samples,
            background=self.color(t.get("background", list(d.background)), "render.background"),
            model=self.choice(t.get("model", d.model), "render.model", MODELS),
            shadows=self.boolean(t.get("shadows", d.shadows), "render.shadows"),
            gamma=self.gamma(t.get("gamma", d.gamma)),
            precision=self.choice(t.get("precision", d.precision), "render.precision", PRECISIONS),
            fast_math=self.boolean(t.get("fast_math", d.fast_math), "render.fast_math"),
            triangle_test=self.choice(t.get("triangle_test", d.triangle_test),
                                      "render.triangle_test", TRIANGLE_TESTS),
            kernels=(None if t.get("kernels") is None else
                     self.choice(t["kernels"], "render.kernels", KERNEL_PATHS)),
            ray_bvh=(None if t.get("ray_bvh") is None else
                     self.choice(t["ray_bvh"], "render.ray_bvh", RAY_BVHS)),
            passes=self.passes(t.get("passes", [])),
        )

    def passes(self, value: Any) -> tuple[str, ...]:
        """render.passes: a list of pass names, each once, kept in PASSES order."""
        if not isinstance(value, (list, tuple)):
            raise self.fail("render.passes", f"must be a list of pass names, got {_fmt(value)}")
        listed = ", ".join(f'"{name}"' for name in PASSES)
        for i, name in enumerate(value):
            if not isinstance(name, str) or name not in PASSES:
                guess = suggest(name, PASSES)
                raise self.fail(f"render.passes[{i}]",
                                f"must be one of {listed}, got {_fmt(name)}" +
                                (f' (did you mean "{guess}"?)' if guess else ""))
            if name in value[:i]:
                raise self.fail(f"render.passes[{i}]", f'"{name}" is listed twice')
        return tuple(name for name in PASSES if name in value)

    def gamma(self, value: Any) -> float | str:
        if value == "srgb":
            return value
        if not _is_number(value):
            raise self.fail("render.gamma",
                            f'must be "srgb" or a number > 0, got {_type_name(value)}')
        return self.number(value, "render.gamma", lo=0.0, lo_open=True)

    def camera(self, value: Any) -> Camera:
        t = self.table(value, "camera", ("position", "look_at", "up", "fov", "fit", "fit_margin"))
        self.fit = self.boolean(t.get("fit", False), "camera.fit")
        self.fit_margin = self.number(t.get("fit_margin", DEFAULT_FIT_MARGIN), "camera.fit_margin",
                                      0.0, MAX_FIT_MARGIN)
        if "fit_margin" in t and not self.fit:
            self.warnings.append(f"{self.source}: camera.fit_margin: has no effect without "
                                 "camera.fit = true")
        return Camera(
            position=self.vec3(self.require(t, "position", "camera"), "camera.position"),
            look_at=self.vec3(self.require(t, "look_at", "camera"), "camera.look_at"),
            up=self.vec3(t.get("up", [0, 1, 0]), "camera.up", nonzero=True),
            fov=self.number(t.get("fov", 45), "camera.fov", 0.0, 180.0, lo_open=True, hi_open=True),
        )

    def materials(self, value: Any) -> tuple[tuple[Material, ...], dict[str, int]]:
        if not isinstance(value, dict):
            raise self.fail("materials",
                            f"must be a table of named materials, got {_type_name(value)}")
        out: list[Material] = []
        names: dict[str, int] = {}
        for name, body in value.items():
            path = f"materials.{display(name)}"
            t = self.table(body, path, ("diffuse", "ambient", "specular", "shininess", "emission"))
            diffuse = self.color(t.get("diffuse", [0.8, 0.8, 0.8]), f"{path}.diffuse")
            out.append(Material(
                name=name,
                diffuse=diffuse,
                ambient=self.color(t.get("ambient", list(diffuse)), f"{path}.ambient"),
                specular=self.color(t.get("specular", [0, 0, 0]), f"{path}.specular"),
                shininess=self.number(t.get("shininess", 1), f"{path}.shininess", lo=0.0,
                                      hi=MAX_EXPONENT),
                emission=self.color(t.get("emission", [0, 0, 0]), f"{path}.emission"),
            ))
            names[name] = len(out) - 1
        return tuple(out), names

    def lights(self, value: Any) -> tuple[Light, ...]:
        if not isinstance(value, list):
            raise self.fail("lights", f"must be an array of tables, got {_type_name(value)}")
        keys = {
            "point": ("type", "position", "intensity", "attenuation"),
            "spot": ("type", "position", "direction", "intensity", "attenuation", "cutoff",
                     "falloff"),
            "directional": ("type", "direction", "intensity"),
        }
        out = []
        for i, body in enumerate(value):
            path = f"lights[{i}]"
            if not isinstance(body, dict):
                raise self.fail(path, f"must be a table, got {_type_name(body)}")
            kind = self.choice(self.require(body, "type", path), f"{path}.type", LIGHT_KINDS)
            t = self.table(body, path, keys[kind])
            light = Light(kind=kind,
                          intensity=self.color(t.get("intensity", [1, 1, 1]), f"{path}.intensity"))
            if kind in ("point", "spot"):
                light = dataclasses.replace(
                    light,
                    position=self.vec3(self.require(t, "position", path), f"{path}.position"),
                    attenuation=self.vec3(t.get("attenuation", [1, 0, 0]), f"{path}.attenuation",
                                          nonneg=True))
            if kind in ("spot", "directional"):
                light = dataclasses.replace(
                    light, direction=self.vec3(self.require(t, "direction", path),
                                               f"{path}.direction", nonzero=True))
            if kind == "spot":
                light = dataclasses.replace(
                    light,
                    cutoff=self.number(self.require(t, "cutoff", path), f"{path}.cutoff", 0.0, 90.0,
                                       lo_open=True),
                    falloff=self.number(t.get("falloff", 0), f"{path}.falloff", lo=0.0,
                                        hi=MAX_EXPONENT))
            out.append(light)
        return tuple(out)

    def objects(self, value: Any, materials: dict[str, int]) -> tuple:
        if not isinstance(value, list):
            raise self.fail("objects", f"must be an array of tables, got {_type_name(value)}")
        keys = {
            "sphere": ("type", "center", "radius", "material"),
            "plane": ("type", "point", "normal", "material"),
            "triangle": ("type", "vertices", "material"),
            "mesh": ("type", "file", "smooth", "transform", "material"),
        }
        out = []
        for i, body in enumerate(value):
            path = f"objects[{i}]"
            if not isinstance(body, dict):
                raise self.fail(path, f"must be a table, got {_type_name(body)}")
            kind = self.choice(self.require(body, "type", path), f"{path}.type", OBJECT_KINDS)
            t = self.table(body, path, keys[kind])
            if kind == "mesh" and "material" not in t:  # its file may bring materials
                out.append(self.mesh(t, path, None))
                continue
            name = self.require(t, "material", path)
            if not isinstance(name, str):
                raise self.fail(f"{path}.material",
                                f"must be a material name, got {_type_name(name)}")
            if name not in materials:
                names = sorted(materials)
                known = ", ".join(map(display, names[:12])) + (", ..." if len(names) > 12 else "") \
                    or "none defined"
                raise self.fail(f"{path}.material",
                                f"unknown material {quoted(name)} (materials: {known})")
            material = materials[name]
            if kind == "sphere":
                out.append(Sphere(
                    center=self.vec3(self.require(t, "center", path), f"{path}.center"),
                    radius=self.number(self.require(t, "radius", path), f"{path}.radius",
                                       lo=0.0, lo_open=True),
                    material=material))
            elif kind == "plane":
                out.append(Plane(
                    point=self.vec3(self.require(t, "point", path), f"{path}.point"),
                    normal=self.vec3(self.require(t, "normal", path), f"{path}.normal",
                                     nonzero=True),
                    material=material))
            elif kind == "triangle":
                out.append(Triangle(self.triangle(self.require(t, "vertices", path),
                                                  f"{path}.vertices"), material))
            else:
                out.append(self.mesh(t, path, material))
        return tuple(out)

    def triangle(self, value: Any, path: str) -> tuple[Vec3, Vec3, Vec3]:
        if not isinstance(value, (list, tuple)) or len(value) != 3:
            raise self.fail(path, "must be a list of 3 vertices [[x,y,z], [x,y,z], [x,y,z]]")
        v = [self.vec3(item, f"{path}[{k}]") for k, item in enumerate(value)]
        if degenerate_triangles(np.array(v)):
            raise self.fail(path, "degenerate triangle (its corners are collinear: no area)")
        return tuple(v)  # type: ignore[return-value]

    def mesh(self, t: dict, path: str, material: int | None) -> Mesh:
        """A mesh object; `material` None when the scene names none (the
        file's materials then apply, and the default where it has none)."""
        from ..meshes.arrays import MeshError  # mesh parsing is only needed by mesh scenes
        from ..meshes.formats import peak_bytes_per_file_byte
        from ..meshes.load import load_mesh

        file = self.require(t, "file", path)
        if not isinstance(file, str) or not file:
            raise self.fail(f"{path}.file", f"must be a file path, got {_type_name(file)}")
        smooth = self.smooth(t.get("smooth"), f"{path}.smooth")
        transform = self.transform(t.get("transform", {}), f"{path}.transform")
        full = self.base_dir / file
        data = self.read_file(file, f"{path}.file")
        peak = peak_bytes_per_file_byte(file)
        needed, available = len(data) * peak, available_host_bytes()
        if available is not None and needed > available:  # planned before it is spent
            raise self.fail(f"{path}.file", f"{display(file)}: reading it needs about "
                                            f"{gib(needed)}, more than the {gib(available)} of "
                                            "memory available")
        try:
            mesh = load_mesh(full, transform, smooth, data,
                             self.sibling_reader(file, len(data), peak))
        except MeshError as exc:
            raise self.fail(f"{path}.file", str(exc)) from None
        where = f"{self.source}: {path}.file: {display(file)}"
        if mesh.dropped:
            self.warnings.append(f"{where}: dropped {mesh.dropped} degenerate "
                                 f"face{'s' if mesh.dropped != 1 else ''}")
        if mesh.file.free_form:
            kinds = ", ".join(sorted(mesh.file.free_form))
            self.warnings.append(f"{where}: {sum(mesh.file.free_form.values())} free-form "
                                 f"geometry statements ({kinds}) ignored: only polygons render")
        self.warnings += [f"{where}: {w}" for w in mesh.warnings]
        face_material = None
        if material is None:
            if not mesh.file.material_names:
                raise self.fail(f"{path}.material", "missing required key (its file brings no "
                                                    f"materials: {_no_materials(file)})")
            face_material = self.file_materials.faces(file, path, mesh)
            material = self.file_materials.default()
        return Mesh(full, material, smooth, transform, mesh.corners, mesh.normals, face_material,
                    mesh.texcoords, len(mesh.file.positions), mesh.texcoord_shift)

    def sibling_reader(self, file: str, read: int, peak: int):
        """The read_sibling of the mesh file `file` (meshes.formats.parse_mesh):
        the files it names (a glTF's buffers and images), relative to its
        folder, under the scene's read policy, so that `..` and absolute
        paths are checked as the scene's own are. Its parse takes `peak`
        bytes per byte read (the file's own `read` bytes and these): checked
        after each file is read, before that memory is spent."""
        folder = Path(file.replace("\\", "/")).parent
        held = read

        def read_sibling(relative: str) -> bytes:
            nonlocal held
            try:
                data = self.policy.read(folder / relative, self.base_dir)
            except ReadError:
                raise
            except ValueError:  # a lone surrogate in the uri (the policy refuses NUL bytes)
                raise ReadError("not a usable path") from None
            held += len(data)
            needed, available = held * peak, available_host_bytes()
            if available is not None and needed > available:
                raise ReadError(f"reading it with {display(file)} needs about {gib(needed)}, "
                                f"more than the {gib(available)} of memory available")
            return data

        return read_sibling

    def fitted(self, camera: Camera, objects: tuple, render: RenderSettings) -> Camera:
        bounds = scene_bounds(objects)
        if bounds is None:
            raise self.fail("camera.fit", "the scene has no bounded object to fit (only planes)")
        # fit keeps the view direction and up: check them as check_frame would,
        # before they are used.
        self.check_camera(camera, "camera.fit: ")
        fitted = fit_camera(camera, bounds, render.width, render.height, self.fit_margin)
        if not all(map(math.isfinite, fitted.position)):
            raise self.fail("camera.fit", "placed the camera beyond the double range "
                                          "(the scene's bounds are too large to frame)")
        return dataclasses.replace(fitted, fitted=True)

    def smooth(self, value: Any, path: str) -> bool | float | None:
        """A mesh's `smooth`: unset (None), true, false, or a crease angle in degrees."""
        if value is None or isinstance(value, bool):
            return value
        if _is_number(value):
            return self.number(value, path, 0.0, 180.0)
        raise self.fail(path, f"must be true, false or a crease angle in degrees (0 to 180), "
                              f"got {_fmt(value)}")

    def transform(self, value: Any, path: str) -> Transform:
        t = self.table(value, path, ("scale", "rotate", "translate"))
        scale = t.get("scale", 1.0)
        if _is_number(scale):
            s = self.number(scale, f"{path}.scale", lo=0.0, lo_open=True)
            scale3 = (s, s, s)
        else:
            scale3 = self.vec3(scale, f"{path}.scale")
            for k, s in enumerate(scale3):
                self.number(s, f"{path}.scale[{k}]", lo=0.0, lo_open=True)
        return Transform(scale3, self.vec3(t.get("rotate", [0, 0, 0]), f"{path}.rotate"),
                         self.vec3(t.get("translate", [0, 0, 0]), f"{path}.translate"))

    def animation(self, value: Any, scene: Scene) -> Animation:
        t = self.table(value, "animation", ("frames", "keys"))
        frames = self.integer(self.require(t, "frames", "animation"), "animation.frames",
                              1, MAX_FRAMES)
        keys = t.get("keys", [])
        if not isinstance(keys, list):
            raise self.fail("animation.keys", f"must be an array of tables, got {_type_name(keys)}")
        out: dict[int, tuple] = {}
        for i, body in enumerate(keys):
            kpath = f"animation.keys[{i}]"
            if not isinstance(body, dict):
                raise self.fail(kpath, f"must be a table, got {_type_name(body)}")
            frame = self.integer(self.require(body, "frame", kpath), f"{kpath}.frame", 1, frames)
            if frame in out:
                raise self.fail(f"{kpath}.frame", f"frame {frame} is keyed twice")
            values = []
            for name, v in body.items():
                if name == "frame":
                    continue
                shown = f'"{name}"' if display(name) == name else display(name)
                values.append((name, self.animated_value(scene, name, v, f"{kpath}.{shown}")))
            out[frame] = tuple(values)
        return Animation(frames, tuple(sorted(out.items())))

    def animated_value(self, scene: Scene, name: str, value: Any, path: str) -> Any:
        key = parse_path(name)
        if key is None:
            raise self.fail(path, f"unknown animated path ({PATHS_HELP})")
        if key.group == "camera":
            if key.attr == "fov":
                return self.number(value, path, 0.0, 180.0, lo_open=True, hi_open=True)
            return self.vec3(value, path)
        group, index, attr = key.group, key.index, key.attr
        items = scene.lights if group == "lights" else scene.objects
        if index >= len(items):
            raise self.fail(path, f"no {group}[{index}]: the scene has {len(items)}")
        item = items[index]
        if group == "lights":
            if attr not in ("position", "direction", "intensity") or getattr(item, attr) is None:
                raise self.fail(path, f"a {item.kind} light has no animated {quoted(attr)}")
            if attr == "intensity":
                return self.color(value, path)
            return self.vec3(value, path, nonzero=attr == "direction")
        if attr != "center" or not isinstance(item, Sphere):
            raise self.fail(path, "only objects[i].center of a sphere can be animated")
        return self.vec3(value, path)

    def check_frame(self, scene: Scene, prefix: str) -> None:
        """Checks that depend on several keys (and so on each animation frame)."""
        self.check_camera(scene.camera, prefix)
        for i, light in enumerate(scene.lights):
            if light.direction is not None and not any(light.direction):
                raise self.fail(f"lights[{i}].direction", prefix + "must not be the zero vector")

    def check_camera(self, cam: Camera, prefix: str) -> None:
        if tuple(cam.look_at) == tuple(cam.position):
            raise self.fail("camera.look_at", prefix + "must differ from camera.position")
        # Halves, so that points 1e308 apart still give a finite difference;
        # both vectors scaled to unit size first, so that 1e-300 components
        # are judged by direction alone (their products would underflow to
        # "parallel"). Plain Python: this runs for every animation frame.
        view = _unit_scaled([a / 2 - b / 2 for a, b in zip(cam.look_at, cam.position,
                                                           strict=True)])
        up = _unit_scaled(cam.up)
        cross = (view[1] * up[2] - view[2] * up[1], view[2] * up[0] - view[0] * up[2],
                 view[0] * up[1] - view[1] * up[0])
        if math.hypot(*cross) <= 1e-9 * math.hypot(*view) * math.hypot(*up):
            raise self.fail("camera.up", prefix + "must not be parallel to the view direction")


def _unit_scaled(v) -> tuple[float, float, float]:
    """`v` times the power of two that brings its largest component into
    [0.5, 1) (exact: geometry.unit_vectors' scaling, for three floats)."""
    exponent = math.frexp(max(map(abs, v)))[1]
    return tuple(math.ldexp(c, -exponent) for c in v)


def suggest(key: Any, allowed: tuple[str, ...]) -> str | None:
    """The valid key a mistyped `key` most likely meant, or None: a close
    spelling (difflib), else the key whose initials the words of `key` give
    (`field_of_view` -> fov), else one that is a word of `key` or has `key`
    as a word (`margin` -> fit_margin)."""
    if not isinstance(key, str) or len(key) > 64:
        return None
    lower = key.lower()
    close = difflib.get_close_matches(lower, allowed, n=1, cutoff=0.8)
    if close:  # 0.8: "widht" -> width, but not "fp16" -> fp64
        return close[0]
    words = [w for w in re.split(r"[_\W]+", lower) if w]
    initials = "".join(w[0] for w in words)
    for name in allowed:
        if len(name) > 1 and (initials == name or name in words or lower in name.split("_")):
            return name
    return None


def _no_materials(file: str) -> str:
    """Why the mesh file `file` brings no materials, by its format."""
    from ..meshes.arrays import MeshError
    from ..meshes.formats import mesh_format

    try:
        return mesh_format(file).no_materials
    except MeshError:  # not read at all: the loader has said why already
        return "not a mesh file"


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _type_name(value: Any) -> str:
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, str):
        return f"the string {quoted(value)}"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list):
        return "a list"
    if _is_number(value):
        return _fmt(value)
    return type(value).__name__
