"""A scene's sections, each read and checked: `[render]` (settings.py),
`[camera]`, `[ambient]`, `[materials]`, `[[lights]]`, `[[objects]]` (meshes
loaded from their files) and `[animation]`, then the checks that span
several keys (on every frame of an animation)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..files import ReadPolicy
from ..geometry import degenerate_triangles, transform_matrix
from ..limits import MAX_EXPONENT
from ..text import display, quoted
from .access import SceneFiles
from .animation import PATHS_HELP, Animation, apply_values, parse_path
from .file_materials import FileMaterials
from .framing import DEFAULT_FIT_MARGIN, MAX_FIT_MARGIN, fit_camera, scene_bounds
from .mesh_files import MeshFiles, placement_count
from .model import (
    Camera,
    Light,
    Material,
    MatrixTransform,
    Mesh,
    Plane,
    Scene,
    Sphere,
    Transform,
    Triangle,
)
from .reads import KeyReads, Vec3, is_number, shown, type_name
from .settings import RenderSettings, read_render

MAX_FRAMES = 100000
# Instances a scene may hold (mesh objects' `transforms`, all together):
# each is a placed copy of its mesh today (docs/scene-format.md, "Instances").
MAX_INSTANCES = 100_000
# An instance matrix's 3x3 part must be this well conditioned: 1 / the
# float64 epsilon, past which its inverse (which places normals) has no
# correct digit.
MAX_CONDITION = 1 / np.finfo(np.float64).eps


class SceneReader(KeyReads):
    """Reads one scene's sections; its files are read through `files`."""

    def __init__(self, source: str, base_dir: Path, policy: ReadPolicy | None):
        super().__init__(source)
        self.base_dir = base_dir
        self.files = SceneFiles(self, base_dir, policy)
        self.mesh_files = MeshFiles(self)

    def read_file(self, file: str, path: str) -> bytes:
        """The bytes of the file a scene names at key `path` (SceneFiles.read)."""
        return self.files.read(file, path)

    def scene(self, data: Any) -> Scene:
        data = self.table(data, "", ("render", "camera", "ambient", "materials", "lights",
                                     "objects", "animation"))
        render = read_render(self, data.get("render", {}))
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
                            f"must be a table of named materials, got {type_name(value)}")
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
        keys = {
            "point": ("type", "position", "intensity", "attenuation"),
            "spot": ("type", "position", "direction", "intensity", "attenuation", "cutoff",
                     "falloff"),
            "directional": ("type", "direction", "intensity"),
        }
        out = []
        for path, kind, t in self.typed_tables(value, "lights", keys):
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
        keys = {
            "sphere": ("type", "center", "radius", "material"),
            "plane": ("type", "point", "normal", "material"),
            "triangle": ("type", "vertices", "material"),
            "mesh": ("type", "file", "smooth", "transform", "transforms", "materials",
                     "material"),
        }
        out = []
        tables = list(self.typed_tables(value, "objects", keys))
        instances = sum(placement_count(t) for _, kind, t in tables if kind == "mesh")
        if instances > MAX_INSTANCES:
            raise self.fail("objects", f"its meshes' transforms place {instances:,} instances, "
                                       f"more than the {MAX_INSTANCES:,} a scene may hold")
        self.mesh_files.plan([(path, t) for path, kind, t in tables if kind == "mesh"])
        # The first object of each [[objects]] table: a mesh with transforms
        # is one object an instance (animation keys name the tables).
        self.object_index: list[int] = []
        for table, (path, kind, t) in enumerate(tables):
            self.object_index.append(len(out))
            if kind == "mesh" and ("transforms" in t or "materials" in t):
                out.extend(self.instances(t, path, table, materials))
                continue
            if kind == "mesh" and "material" not in t:  # its file may bring materials
                out.append(self.mesh(t, path, None))
                continue
            material = self.material_ref(self.require(t, "material", path), f"{path}.material",
                                         materials)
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

    def material_ref(self, name: Any, path: str, materials: dict[str, int]) -> int:
        """The index of the material an object's key at `path` names."""
        if not isinstance(name, str):
            raise self.fail(path, f"must be a material name, got {type_name(name)}")
        if name not in materials:
            names = sorted(materials)
            known = ", ".join(map(display, names[:12])) + (", ..." if len(names) > 12 else "") \
                or "none defined"
            raise self.fail(path, f"unknown material {quoted(name)} (materials: {known})")
        return materials[name]

    def instances(self, t: dict, path: str, table: int, materials: dict[str, int]) -> list[Mesh]:
        """The instances of a mesh object with `transforms` (and perhaps
        `materials`, one an instance): the mesh placed by the object's own
        `transform` (once for each material it takes), each instance that
        placement carried by its transform (Mesh.carried)."""
        if "transforms" not in t:
            raise self.fail(f"{path}.materials", "needs transforms: it gives one material per "
                                                 "instance")
        placements = self.placements(t["transforms"], f"{path}.transforms")
        overrides: list[int | None] = [None] * len(placements)
        if "materials" in t:
            names = t["materials"]
            if not isinstance(names, list) or len(names) != len(placements):
                got = f"{len(names)} items" if isinstance(names, list) else type_name(names)
                raise self.fail(f"{path}.materials", f"must be an array of {len(placements)} "
                                                     f"material names, one per instance, got {got}")
            overrides = [self.material_ref(name, f"{path}.materials[{k}]", materials)
                         for k, name in enumerate(names)]
        base = (self.material_ref(t["material"], f"{path}.material", materials)
                if "material" in t else None)
        placed: dict[int | None, Mesh] = {}
        out = []
        for k, (placement, material) in enumerate(zip(placements, overrides, strict=True)):
            material = base if material is None else material
            if material not in placed:
                placed[material] = self.mesh(t, path, material)
            out.append(placed[material].carried(transform_matrix(placement), (table, k)))
        return out

    def placements(self, value: Any, path: str) -> list[Transform | MatrixTransform]:
        """A mesh's `transforms`: each a {scale, rotate, translate} table, as
        `transform` is, or a 4x4 matrix (rows; the last [0, 0, 0, 1])."""
        if not isinstance(value, list) or not value:
            raise self.fail(path, "must be a non-empty array of transforms ({scale, rotate, "
                                  f"translate}} tables or 4x4 matrices), got {shown(value)}")
        out: list[Transform | MatrixTransform] = []
        for k, item in enumerate(value):
            where = f"{path}[{k}]"
            if isinstance(item, dict):
                out.append(self.transform(item, where))
            elif isinstance(item, list):
                out.append(self.matrix(item, where))
            else:
                raise self.fail(where, "must be a {scale, rotate, translate} table or a 4x4 "
                                       f"matrix, got {type_name(item)}")
        return out

    def matrix(self, value: list, path: str) -> MatrixTransform:
        """A 4x4 affine matrix, rows of numbers, its 3x3 part invertible."""
        if len(value) != 4 or not all(isinstance(r, list) and len(r) == 4 for r in value):
            raise self.fail(path, "must be a 4x4 matrix: 4 rows of 4 numbers")
        rows = [[self.number(x, f"{path}[{i}][{j}]") for j, x in enumerate(r)]
                for i, r in enumerate(value)]
        if rows[3] != [0.0, 0.0, 0.0, 1.0]:
            raise self.fail(f"{path}[3]", f"must be [0, 0, 0, 1] (an affine placement), "
                                          f"got {shown(value[3])}")
        linear = np.array(rows, np.float64)[:3, :3]
        size = float(np.abs(linear).max())
        # Judged at unit size: a uniform scale of 1e-300 or 1e300 is not singular.
        with np.errstate(all="ignore"):
            condition = float(np.linalg.cond(linear / size)) if size > 0 else math.inf
        if not condition < MAX_CONDITION:
            raise self.fail(path, "is singular or nearly: its 3x3 part has no stable inverse "
                                  f"(condition number {condition:.3g}; an instance must keep its "
                                  "volume)")
        return MatrixTransform(tuple(tuple(r) for r in rows[:3]))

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
        from ..meshes.load import place_mesh

        file = self.require(t, "file", path)
        if not isinstance(file, str) or not file:
            raise self.fail(f"{path}.file", f"must be a file path, got {type_name(file)}")
        smooth = self.smooth(t.get("smooth"), f"{path}.smooth")
        transform = self.transform(t.get("transform", {}), f"{path}.transform")
        full = self.base_dir / file
        parsed = self.mesh_files.parsed(file, path)  # read once, however many objects name it
        try:
            mesh = place_mesh(parsed, display(full.name), transform, smooth)
        except MeshError as exc:
            raise self.fail(f"{path}.file", str(exc)) from None
        where = f"{self.source}: {path}.file: {display(file)}"
        warn = self.mesh_files.warn
        if mesh.dropped:
            warn(file, where, f"dropped {mesh.dropped} degenerate "
                              f"face{'s' if mesh.dropped != 1 else ''}")
        if mesh.file.free_form:
            kinds = ", ".join(sorted(mesh.file.free_form))
            warn(file, where, f"{sum(mesh.file.free_form.values())} free-form geometry "
                              f"statements ({kinds}) ignored: only polygons render")
        for warning in mesh.warnings:
            warn(file, where, warning)
        face_material = None
        if material is None and not mesh.file.material_names:
            if mesh.colours is None:
                raise self.fail(f"{path}.material", "missing required key (its file brings no "
                                                    f"materials: {_no_materials(file)})")
            material = self.file_materials.white()  # its vertex colours colour it
        elif material is None:
            face_material = self.file_materials.faces(file, path, mesh)
            material = int(face_material[0])  # unused: every face has its own
        texcoords, shift = mesh.texcoords, mesh.texcoord_shift
        if texcoords is not None and face_material is not None:
            unmoved = self.file_materials.unmoved_faces(face_material)
            if unmoved.any():  # back to the file's: whole numbers, so exactly
                texcoords, shift = texcoords.copy(), shift.copy()
                texcoords[unmoved] += shift[unmoved, None]
                shift[unmoved] = 0.0
        tangents = None
        if texcoords is not None and face_material is not None:
            tangents = self.tangents(mesh, texcoords, shift, face_material, file, where)
        return Mesh(full, material, smooth, transform, mesh.corners, mesh.normals, face_material,
                    texcoords, len(mesh.file.positions), shift, mesh.flat, mesh.colours,
                    mesh.texcoords1, tangents)

    def tangents(self, mesh, texcoords, shift, face_material, file: str, where: str):
        """The mesh's tangent frames (Mesh.tangents) where its faces' materials
        have normal maps: the file's, else computed (meshes/tangents.py);
        None when no face has one. Faces that get no frame, or whose bump
        map's texture coordinates have no area, are counted in a warning
        (their interpolated normal is used)."""
        from ..meshes.tangents import face_frames

        sets, transforms, bumps = self.file_materials.shading_maps(face_material)
        if not (sets >= 0).any() and not bumps.any():
            return None
        uv = texcoords + shift[:, None] if shift is not None else texcoords
        if mesh.texcoords1 is not None:
            uv = np.where((sets == 1)[:, None, None], mesh.texcoords1, uv)
        tangents, unmapped = face_frames(mesh.corners, mesh.normals, uv, mesh.tangents,
                                         sets >= 0, bumps, transforms)
        if unmapped:
            self.mesh_files.warn(file, where, f"{unmapped:,} faces with normal or bump maps "
                                              "whose texture coordinates give no tangent frame "
                                              "(no area): they use their interpolated normal")
        return tangents

    def fitted(self, camera: Camera, objects: tuple, render: RenderSettings) -> Camera:
        bounds = scene_bounds(objects)
        if bounds is None:
            raise self.fail("camera.fit", "the scene has no bounded object to fit (only planes)")
        # fit keeps the view direction and up: check them as check_frame would,
        # before they are used.
        self.check_camera(camera, "camera.fit: ")
        fitted = fit_camera(camera, objects, render.width, render.height, self.fit_margin)
        if not all(map(math.isfinite, fitted.position)):
            raise self.fail("camera.fit", "placed the camera beyond the double range "
                                          "(the scene's bounds are too large to frame)")
        return dataclasses.replace(fitted, fitted=True)

    def smooth(self, value: Any, path: str) -> bool | float | None:
        """A mesh's `smooth`: unset (None), true, false, or a crease angle in degrees."""
        if value is None or isinstance(value, bool):
            return value
        if is_number(value):
            return self.number(value, path, 0.0, 180.0)
        raise self.fail(path, f"must be true, false or a crease angle in degrees (0 to 180), "
                              f"got {shown(value)}")

    def transform(self, value: Any, path: str) -> Transform:
        t = self.table(value, path, ("scale", "rotate", "translate"))
        scale = t.get("scale", 1.0)
        if is_number(scale):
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
            raise self.fail("animation.keys", f"must be an array of tables, got {type_name(keys)}")
        out: dict[int, tuple] = {}
        for i, body in enumerate(keys):
            kpath = f"animation.keys[{i}]"
            if not isinstance(body, dict):
                raise self.fail(kpath, f"must be a table, got {type_name(body)}")
            frame = self.integer(self.require(body, "frame", kpath), f"{kpath}.frame", 1, frames)
            if frame in out:
                raise self.fail(f"{kpath}.frame", f"frame {frame} is keyed twice")
            values = []
            for name, v in body.items():
                if name == "frame":
                    continue
                shown = f'"{name}"' if display(name) == name else display(name)
                value = self.animated_value(scene, name, v, f"{kpath}.{shown}")
                key = parse_path(name)
                if key.group == "objects":  # its table's object (instances before it count)
                    name = f"objects[{self.object_index[key.index]}].{key.attr}"
                values.append((name, value))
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
        count = len(items) if group == "lights" else len(self.object_index)
        if index >= count:
            raise self.fail(path, f"no {group}[{index}]: the scene has {count}")
        item = items[index] if group == "lights" else items[self.object_index[index]]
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


def _no_materials(file: str) -> str:
    """Why the mesh file `file` brings no materials, by its format."""
    from ..meshes.arrays import MeshError
    from ..meshes.formats import mesh_format

    try:
        return mesh_format(file).no_materials
    except MeshError:  # not read at all: the loader has said why already
        return "not a mesh file"
