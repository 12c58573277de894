"""`pycl-render bench`: stage timings and ray throughput, optionally against
Embree and Mitsuba 3 on the same rays (peers.py)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

from ..files import ReadPolicy
from ..kernel import bvh
from ..kernel.features import features_for
from ..opencl.devices import version_line, versions
from ..opencl.renderer import Renderer
from ..scene.arrays import primitive_boxes, scene_triangles
from ..scene.load import load_with_overrides
from ..scene.model import Sphere
from . import peers
from .stats import Throughput, median, mrays_per_s, path_text, plain


@dataclass(frozen=True)
class BuildTimes:
    """Seconds before the timed renders."""

    load: float     # the scene file, its meshes read and placed
    program: float  # the program's build with its kernels' compile (0 when cached)
    accel: float    # the BVH build (what it took, even when the tree was cached)


@dataclass(frozen=True)
class StageTimes:
    """Median kernel seconds of one render, by stage (OpenCL profiling events)."""

    primary: float  # pr_trace_primary: primary rays, nearest hit
    shade: float    # pr_shade: shading with shadow rays
    total: float    # both, per render


@dataclass(frozen=True)
class TreeStats:
    """The BVH the renders traversed."""

    nodes: int
    layout: str                 # "8-wide", "binary" or "8-wide quantised"
    depth: int                  # levels of the 8-wide tree
    binary_depth: int           # levels of the binary tree it was collapsed from
    bytes_per_triangle: float | None         # triangles and tree on the device
    normal_bytes_per_triangle: float | None  # vertex normals, for smooth shading
    sah_cost: float             # surface area heuristic cost of the binary tree
    sah_cost_median_split: float  # the same of a median-split build, for comparison


@dataclass(frozen=True)
class BenchResult:
    """One scene's `bench` on one device; `to_json()` is its object in --json."""

    scene: str
    device: str
    versions: dict[str, str]    # pyopencl, opencl, driver, platform, pocl and llvm where named
    kernels: str                # the kernel path that ran: "packets" or "rays"
    lanes: int                  # rays per work-item
    ray_bvh: str | None         # the rays path's tree (None on packets)
    local_size: int | None      # of every launch (None: the driver's choice)
    width: int
    height: int
    samples: int
    build: str                  # "specialised" or "generic" (--generic)
    triangles: int
    rays: dict[str, int]        # "primary", "shadow" (shadow rays counted on the device)
    build_s: BuildTimes
    stage_s: StageTimes
    mrays_per_s: Throughput
    accel: TreeStats | None = None       # scenes with a BVH
    embree: dict[str, Any] | None = None   # --compare-embree: peers.compare_with_embree
    mitsuba: dict[str, Any] | None = None  # --compare-mitsuba: peers.compare_with_mitsuba

    def to_json(self) -> dict[str, Any]:
        return plain(self, omit_none=("accel", "embree", "mitsuba"))



def bench_scene(renderer: Renderer, path: str, repeat: int, changes: dict,
                compare_embree: bool = False, generic: bool = False,
                policy: ReadPolicy | None = None, compare_mitsuba: bool = False) -> BenchResult:
    """Render `path` once to warm up, then `repeat` times; medians of kernel time.

    generic=True builds every feature in (all primitives, lights, smooth
    normals, BVH) instead of only what the scene uses: the baseline for the
    gain of specialisation.
    """
    start = time.perf_counter()
    scene = load_with_overrides(path, changes, policy).at_frame(1)
    load_s = time.perf_counter() - start
    features = features_for(scene)
    if generic:
        features = features.generic()
    _, program_s = renderer.program(features)
    # Packed and uploaded once (the BVH built or found in the cache), reused by the renders.
    packed, _, _ = renderer.upload(scene, features)
    warm = renderer.render(scene, features)
    runs = [renderer.render(scene, features) for _ in range(repeat)]
    primary_s = median(r.stage_s["primary"] for r in runs)
    shade_s = median(r.stage_s["shade"] for r in runs)
    total_s = median(r.stage_s["primary"] + r.stage_s["shade"] for r in runs)
    rays = warm.rays
    triangles = len(packed.triangle_order)
    ran = warm.features  # resolved: the kernel path and its lanes
    accel = None
    if packed.bvh is not None:
        spheres = [o for o in scene.objects if isinstance(o, Sphere)]
        boxes = primitive_boxes(spheres, scene_triangles(scene)[0])  # for the comparison build only
        accel = TreeStats(
            nodes=len(packed.bvh_nodes),
            layout={"wide": "8-wide", "binary": "binary",
                    "wide_quantised": "8-wide quantised"}[ran.tree_layout],
            depth=packed.bvh.wide_depth, binary_depth=packed.bvh.depth,
            bytes_per_triangle=packed.triangle_bytes() / triangles if triangles else None,
            normal_bytes_per_triangle=packed.normal_bytes() / triangles if triangles else None,
            sah_cost=packed.bvh.sah_cost,
            sah_cost_median_split=bvh.build(*boxes,
                                            params=bvh.BvhParams(split="median")).sah_cost)
    embree = mitsuba = None
    if compare_embree or compare_mitsuba:
        same = peers.same_rays(renderer, scene, repeat)
        if compare_embree:
            embree = peers.compare_with_embree(renderer, same, repeat)
        if compare_mitsuba:
            mitsuba = peers.compare_with_mitsuba(renderer, same, repeat)
    return BenchResult(
        scene=str(path), device=renderer.label, versions=versions(renderer.device),
        kernels=ran.kernels, lanes=ran.lanes, ray_bvh=ran.ray_bvh,
        local_size=renderer.local_size, width=scene.render.width, height=scene.render.height,
        samples=scene.render.samples, build="generic" if generic else "specialised",
        triangles=triangles, rays=dict(rays),
        build_s=BuildTimes(load_s, program_s,
                           packed.bvh.build_s if packed.bvh is not None else 0.0),
        stage_s=StageTimes(primary_s, shade_s, total_s),
        mrays_per_s=mrays_per_s(rays, primary_s, shade_s, total_s),
        accel=accel, embree=embree, mitsuba=mitsuba)


def format_result(r: BenchResult) -> list[str]:
    b, s, m = r.build_s, r.stage_s, r.mrays_per_s
    lines = [
        f"{r.scene}: {r.width}x{r.height}, {r.samples} spp, {r.triangles} triangles, {r.device}",
        f"  versions {version_line(r.versions)}, local size {r.local_size or 'driver'}, "
        f"kernels {path_text(r.kernels, r.lanes, r.ray_bvh)}",
        f"  build   load {b.load:.3f} s  program {b.program:.3f} s  accel {b.accel:.3f} s",
        f"  stages  primary {s.primary:.4f} s  shade {s.shade:.4f} s  total {s.total:.4f} s",
        f"  rays    primary {r.rays['primary']}  shadow {r.rays['shadow']}",
        f"  Mrays/s primary {m.primary:.1f}  shadow {m.shadow:.1f}  total {m.total:.1f}",
    ]
    if r.accel is not None:
        a = r.accel
        per_triangle = (f"{a.bytes_per_triangle:.1f} B/triangle "
                        f"(+{a.normal_bytes_per_triangle:.1f} vertex normals), "
                        if a.bytes_per_triangle else "")
        depth = a.binary_depth if a.layout == "binary" else a.depth
        lines.append(f"  bvh     {a.nodes} {a.layout} nodes, depth {depth}, "
                     f"{per_triangle}SAH cost {a.sah_cost:.1f} "
                     f"(median split: {a.sah_cost_median_split:.1f})")
    if r.embree is not None:
        e = r.embree
        lines.append(
            f"  embree  primary: ours {e['mrays_per_s']:.1f} Mrays/s, "
            f"Embree {e['embree_mrays_per_s']['1']:.1f} (1 thread) / "
            f"{e['embree_mrays_per_s']['2']:.1f} (2 threads): ratio {e['ratio']:.2f}x; "
            f"hits {e['hits']} vs {e['embree_hits']}")
        if "shadow" in e:
            sh = e["shadow"]
            lines.append(
                f"          shadow: {sh['rays']} rays, ours {sh['mrays_per_s']:.1f} Mrays/s, "
                f"Embree {sh['embree_mrays_per_s']['1']:.1f} / "
                f"{sh['embree_mrays_per_s']['2']:.1f}: ratio {sh['ratio']:.2f}x; "
                f"occluded {sh['occluded']} vs {sh['embree_occluded']}")
    if r.mitsuba is not None:
        mt, f = r.mitsuba, r.mitsuba["frame"]
        lines.append(
            f"  mitsuba primary: ours {mt['mrays_per_s']:.1f} Mrays/s, Mitsuba "
            f"{mt['version']} {mt['variant']} packet {mt['mitsuba_mrays_per_s']:.1f} "
            f"({mt['threads']} threads): ratio {mt['primary_ratio']:.2f}x; "
            f"hits {mt['hits']} vs {mt['mitsuba_hits']}")
        lines.append(
            f"          frame ({f['lights']} lights, triangles only): ours {f['render_s']:.4f} s "
            f"(kernels {f['kernel_s']:.4f} s), Mitsuba direct {f['mitsuba_s']:.4f} s: "
            f"ratio {f['ratio']:.2f}x")
    return lines

