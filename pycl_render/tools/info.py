"""`pycl-render info`: what a scene holds, per object and in total, before
anything is rendered: bounds, triangle and vertex counts, materials and
textures, shading, each mesh's file format, the device memory it will take
and the features its program compiles."""

from __future__ import annotations

from collections import Counter
from typing import Any

import numpy as np

from ..kernel import memory
from ..kernel.bands import band_pixels
from ..kernel.features import Features, features_for
from ..kernel.tiles import Tiles
from ..meshes import formats
from ..resources import gib
from ..scene.framing import object_bounds, scene_bounds
from ..scene.model import Mesh, Plane, Scene, Sphere, Triangle
from ..text import display

FEATURE_FLAGS = ("spheres", "planes", "triangles", "smooth", "point", "spot", "directional",
                 "shadows", "bvh", "textures")
LANES = 8  # the packet width memory is estimated for (the device decides: 8 or 16)


def _vec(v) -> list[float]:
    return [float(x) for x in v]


def object_info(scene: Scene, index: int) -> dict[str, Any]:
    obj = scene.objects[index]
    kind = type(obj).__name__.lower()
    entry: dict[str, Any] = {"index": index, "type": kind}
    bounds = object_bounds(obj)
    if bounds is not None:
        entry["bounds"] = [_vec(bounds[0]), _vec(bounds[1])]
    if isinstance(obj, (Sphere, Plane, Triangle)):
        entry["materials"] = {scene.materials[obj.material].name: 1}
        entry["material_ids"] = {obj.material: 1}
        entry["triangles"] = 1 if isinstance(obj, Triangle) else 0
        return entry
    assert isinstance(obj, Mesh)
    counts = Counter(np.asarray(obj.face_materials()).tolist())
    entry.update(file=str(obj.file), format=mesh_format(obj.file), triangles=len(obj.corners),
                 vertices=obj.vertices,
                 shading="smooth" if obj.shaded_smooth else "flat",
                 texcoords=obj.texcoords is not None,
                 materials={scene.materials[k].name: n for k, n in sorted(counts.items())},
                 material_ids=dict(sorted(counts.items())))
    if obj.instance is not None:
        entry["instance"] = list(obj.instance)  # its [[objects]] table, its index there
    return entry


def mesh_format(file) -> str:
    """The format of a mesh file, as the registry names it ("obj", "ply",
    "stl", "gltf", "glb")."""
    return formats.mesh_format(str(file)).name


def scene_info(scene: Scene) -> dict[str, Any]:
    features = features_for(scene)
    tiles = Tiles(scene.render.width, scene.render.height, LANES, features.tile_width)
    estimate = memory.estimate(scene, features.precision, band_pixels=band_pixels(tiles, LANES))
    bounds = scene_bounds(scene.objects)
    objects = [object_info(scene, i) for i in range(len(scene.objects))]
    meshes = [o for o in scene.objects if isinstance(o, Mesh)]
    instances = [o for o in meshes if o.instance is not None]
    return {
        "scene": scene.source,
        "objects": objects,
        "total": {"objects": len(objects),
                  "triangles": sum(o.get("triangles", 0) for o in objects),
                  "vertices": sum(o.get("vertices", 0) for o in objects),
                  "bounds": None if bounds is None else [_vec(bounds[0]), _vec(bounds[1])],
                  "materials": len(scene.materials), "lights": len(scene.lights),
                  # distinct mesh files, the instances of mesh objects with
                  # transforms, and the triangles those place
                  "meshes": len({o.file for o in meshes}), "instances": len(instances),
                  "instanced_triangles": sum(len(o.corners) for o in instances)},
        "materials": [m.name for m in scene.materials],  # the table: the material pass's ids
        "device_bytes": estimate.device_bytes, "host_bytes": estimate.host_bytes,
        "features": _features(features),
        "samples": scene.render.samples,
        "camera": {"position": _vec(scene.camera.position),
                   "look_at": _vec(scene.camera.look_at), "fov": scene.camera.fov},
    }


def _features(f: Features) -> dict[str, Any]:
    return {"compiled": [name for name in FEATURE_FLAGS if getattr(f, name)],
            "model": f.model, "precision": f.precision, "triangle_test": f.triangle_test}


def _box(bounds) -> str:
    if bounds is None:
        return "unbounded"
    lo, hi = bounds
    return (f"[{', '.join(f'{x:.4g}' for x in lo)}] .. [{', '.join(f'{x:.4g}' for x in hi)}]"
            f"  (size {', '.join(f'{b - a:.4g}' for a, b in zip(lo, hi, strict=True))})")


MATERIALS_LISTED = 20  # per object: a mesh may name thousands


def _grouped(objects: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The object entries with each mesh object's instances as one entry:
    the first's, with `instances` (how many), `instanced` (the triangles
    they place), the bounds around all and the faces of each material
    summed."""
    out: list[dict[str, Any]] = []
    for o in objects:
        last = out[-1] if out else None
        if "instance" in o and last is not None and last.get("instance", [None])[0] == \
                o["instance"][0]:
            last["instances"] += 1
            last["instanced"] += o["triangles"]
            if "bounds" in o:
                lo, hi = last["bounds"]
                last["bounds"] = [[min(a, b) for a, b in zip(lo, o["bounds"][0], strict=True)],
                                  [max(a, b) for a, b in zip(hi, o["bounds"][1], strict=True)]]
            for k, n in o["material_ids"].items():
                last["material_ids"][k] = last["material_ids"].get(k, 0) + n
            continue
        o = dict(o, material_ids=dict(o["material_ids"]))
        if "instance" in o:
            o.update(instances=1, instanced=o["triangles"])
        out.append(o)
    for o in out:
        o["material_ids"] = dict(sorted(o["material_ids"].items()))
    return out


def format_info(info: dict[str, Any]) -> list[str]:
    """The text `info` prints. Every name that comes from a file (the
    scene's, a mesh's, MTL material names) is escaped: none may reach the
    terminal as a control sequence."""
    lines = [display(info["scene"], 200)]
    for o in _grouped(info["objects"]):
        head = f"  objects[{o['index']}] {o['type']}"
        if "instances" in o:
            head = f"  objects[{o['index']}..{o['index'] + o['instances'] - 1}] {o['type']}"
        if o["type"] == "mesh":
            head += (f" {display(o['file'], 200)} ({o['format']}): {o['triangles']:,} triangles, "
                     f"{o['vertices']:,} vertices, "
                     f"{o['shading']}{', texture coordinates' if o['texcoords'] else ''}")
        if "instances" in o:
            head += f"; {o['instances']:,} instances, {o['instanced']:,} triangles placed"
        lines.append(head)
        lines.append(f"    bounds     {_box(o.get('bounds'))}")
        # By their index in the material table: the `material` pass's ids
        named = [(k, info["materials"][int(k)], n) for k, n in o["material_ids"].items()]
        mats = ", ".join(f"[{k}] {display(name)} ({n:,} faces)" if o["type"] == "mesh" else
                         f"[{k}] {display(name)}" for k, name, n in named[:MATERIALS_LISTED])
        if len(named) > MATERIALS_LISTED:
            mats += f", and {len(named) - MATERIALS_LISTED:,} more"
        lines.append(f"    materials  {mats}")
    t = info["total"]
    lines.append(f"  total      {t['objects']} objects, {t['triangles']:,} triangles, "
                 f"{t['vertices']:,} mesh vertices, {t['materials']} materials, "
                 f"{t['lights']} lights")
    if t["instances"]:
        lines.append(f"  instances  {t['meshes']} mesh files, {t['instances']:,} instances "
                     f"placing {t['instanced_triangles']:,} triangles")
    lines.append(f"  bounds     {_box(t['bounds'])}")
    c = info["camera"]
    lines.append(f"  camera     position [{', '.join(f'{x:.4g}' for x in c['position'])}], "
                 f"look_at [{', '.join(f'{x:.4g}' for x in c['look_at'])}], fov {c['fov']:g}")
    lines.append(f"  memory     device {gib(info['device_bytes'])}, host "
                 f"{gib(info['host_bytes'])} (estimated)")
    f = info["features"]
    lines.append(f"  program    {' '.join(f['compiled']) or 'no primitives'}; {f['model']}, "
                 f"{f['precision']}, {f['triangle_test']} triangles, "
                 f"{info['samples']} spp")
    return lines
