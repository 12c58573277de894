"""`pycl-render bench`: stage timings and ray throughput, optionally against Embree."""

from __future__ import annotations

import dataclasses
import statistics
import threading
import time

import numpy as np

from . import bvh
from .device import version_line, versions
from .errors import UserError
from .features import features_for
from .files import ReadPolicy
from .reference import primary_ray
from .render import Renderer
from .result import mrays_per_s
from .scene import Mesh, Scene, Sphere, Triangle, load_scene
from .scene_arrays import primitive_boxes, scene_triangles
from .tiles import Tiles


def _median(values) -> float:
    return float(statistics.median(values))


def bench_scene(renderer: Renderer, path: str, repeat: int, changes: dict,
                compare_embree: bool = False, generic: bool = False,
                policy: ReadPolicy | None = None) -> dict:
    """Render `path` once to warm up, then `repeat` times; medians of kernel time.

    generic=True builds every feature in (all primitives, lights, smooth
    normals, BVH) instead of only what the scene uses: the baseline for the
    gain of specialisation.
    """
    start = time.perf_counter()
    scene = load_scene(path, policy)
    if changes:
        scene = scene.with_render(**changes)
    scene = scene.at_frame(1)
    load_s = time.perf_counter() - start
    features = features_for(scene)
    if generic:
        features = features.generic()
    _, program_s = renderer.program(features)
    # Packed and uploaded once (the BVH built or found in the cache), reused by the renders.
    packed, _, _ = renderer.upload(scene, features)
    warm = renderer.render(scene, features)
    runs = [renderer.render(scene, features) for _ in range(repeat)]
    primary_s = _median(r.stage_s["primary"] for r in runs)
    shade_s = _median(r.stage_s["shade"] for r in runs)
    total_s = _median(r.stage_s["primary"] + r.stage_s["shade"] for r in runs)
    rays = warm.rays
    triangles = len(packed.triangle_order)
    result = {
        "scene": str(path),
        "device": renderer.label,
        "versions": versions(renderer.device),
        "local_size": renderer.local_size,
        "width": scene.render.width,
        "height": scene.render.height,
        "samples": scene.render.samples,
        "build": "generic" if generic else "specialised",
        "triangles": triangles,
        "rays": dict(rays),
        "build_s": {"load": load_s, "program": program_s,
                    "accel": packed.bvh.build_s if packed.bvh is not None else 0.0},
        "stage_s": {"primary": primary_s, "shade": shade_s, "total": total_s},
        "mrays_per_s": mrays_per_s(rays, primary_s, shade_s, total_s),
    }
    if packed.bvh is not None:
        spheres = [o for o in scene.objects if isinstance(o, Sphere)]
        boxes = primitive_boxes(spheres, scene_triangles(scene)[0])  # for the comparison build only
        result["accel"] = {
            "nodes": packed.bvh.node_count,
            "depth": packed.bvh.wide_depth,
            "binary_depth": packed.bvh.depth,
            "bytes_per_triangle": packed.triangle_bytes() / triangles if triangles else None,
            "normal_bytes_per_triangle": packed.normal_bytes() / triangles if triangles else None,
            "sah_cost": packed.bvh.sah_cost,
            "sah_cost_median_split": bvh.build(*boxes,
                                               params=bvh.BvhParams(split="median")).sah_cost,
        }
    if compare_embree:
        result["embree"] = compare_with_embree(renderer, scene, repeat)
    return result


def compare_with_embree(renderer: Renderer, scene: Scene, repeat: int) -> dict:
    """Trace the same primary rays (one per pixel centre) through the
    scene's triangles with Embree and with our kernels, in this run."""
    try:
        from embreex import mesh_construction, rtcore_scene
    except ImportError:
        raise UserError("--compare-embree needs the bench extra: pip install '.[bench]'") from None
    triangles_only = dataclasses.replace(
        scene, objects=tuple(o for o in scene.objects if isinstance(o, (Triangle, Mesh))),
        render=dataclasses.replace(scene.render, samples=1))
    corners, _, _, _ = scene_triangles(triangles_only)
    if not len(corners):
        raise UserError(f"{scene.source}: --compare-embree needs triangles in the scene")
    # Pixel centres in the renderer's tile order (packets of nearby rays);
    # Embree gets the very same array.
    shape = renderer.resolve(features_for(triangles_only))
    tiles = Tiles(scene.render.width, scene.render.height, shape.lanes, shape.tile_width)
    pixels = tiles.pixel_order()
    origins, directions = primary_ray(triangles_only, pixels, 0)
    origins, directions = np.ascontiguousarray(origins), np.ascontiguousarray(directions)

    start = time.perf_counter()
    embree = rtcore_scene.EmbreeScene()
    mesh_construction.TriangleMesh(embree, corners.astype(np.float32))
    o32, d32 = origins.astype(np.float32), directions.astype(np.float32)
    embree_ids = embree.run(o32, d32)  # the first call also builds Embree's BVH
    embree_build_s = time.perf_counter() - start

    def embree_run(threads: int) -> float:
        parts = [(o32[i::threads].copy(), d32[i::threads].copy()) for i in range(threads)]
        workers = [threading.Thread(target=embree.run, args=part) for part in parts]
        start = time.perf_counter()
        for w in workers:
            w.start()
        for w in workers:
            w.join()
        return time.perf_counter() - start

    embree_1 = _median(embree_run(1) for _ in range(repeat))
    embree_2 = _median(embree_run(2) for _ in range(repeat))
    ours = []
    for _ in range(repeat + 1):
        _, prim, seconds = renderer.trace_rays(triangles_only, origins, directions)
        ours.append(seconds)
    ours_s = _median(ours[1:])
    n = len(origins)
    best = min(embree_1, embree_2)
    return {
        "rays": n,
        "hits": int(np.count_nonzero(prim >= 0)),
        "embree_hits": int(np.count_nonzero(embree_ids >= 0)),
        "embree_build_s": embree_build_s,
        "mrays_per_s": n / ours_s / 1e6,
        "embree_mrays_per_s": {"1": n / embree_1 / 1e6, "2": n / embree_2 / 1e6},
        "ratio": best / ours_s,
    }


def format_result(r: dict) -> list[str]:
    b, s, m = r["build_s"], r["stage_s"], r["mrays_per_s"]
    lines = [
        f"{r['scene']}: {r['width']}x{r['height']}, {r['samples']} spp, "
        f"{r['triangles']} triangles, {r['device']}",
        f"  versions {version_line(r['versions'])}, local size {r['local_size'] or 'driver'}",
        f"  build   load {b['load']:.3f} s  program {b['program']:.3f} s  accel {b['accel']:.3f} s",
        f"  stages  primary {s['primary']:.4f} s  shade {s['shade']:.4f} s  "
        f"total {s['total']:.4f} s",
        f"  rays    primary {r['rays']['primary']}  shadow {r['rays']['shadow']}",
        f"  Mrays/s primary {m['primary']:.1f}  shadow {m['shadow']:.1f}  total {m['total']:.1f}",
    ]
    if "accel" in r:
        a = r["accel"]
        per_triangle = (f"{a['bytes_per_triangle']:.1f} B/triangle "
                        f"(+{a['normal_bytes_per_triangle']:.1f} vertex normals), "
                        if a["bytes_per_triangle"] else "")
        lines.append(f"  bvh     {a['nodes']} 8-wide nodes, depth {a['depth']}, "
                     f"{per_triangle}SAH cost {a['sah_cost']:.1f} "
                     f"(median split: {a['sah_cost_median_split']:.1f})")
    if "embree" in r:
        e = r["embree"]
        lines.append(
            f"  embree  ours {e['mrays_per_s']:.1f} Mrays/s, "
            f"Embree {e['embree_mrays_per_s']['1']:.1f} (1 thread) / "
            f"{e['embree_mrays_per_s']['2']:.1f} (2 threads): ratio {e['ratio']:.2f}x; "
            f"hits {e['hits']} vs {e['embree_hits']}")
    return lines

