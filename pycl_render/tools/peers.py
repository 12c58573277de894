"""The same work by other ray tracers, in the same run as ours, for `bench`:
Embree (embreex: rtcIntersect1 and rtcOccluded1, one ray per call, on 1
and 2 threads) and Mitsuba 3 (its LLVM backend: packets of every ray at
once, and whole frames by its `direct` integrator). Both need the bench
extra (`pip install '.[bench]'`).

Every comparison runs on the scene's triangles only (spheres and planes
are ours alone), over rays that both sides get as the same float32 arrays:
primary rays through pixel centres in our tile order, and the shadow rays
the contract traces from those rays' hits (reference.shadow_rays, offset
as an fp32 build offsets them), light by light.
"""

from __future__ import annotations

import dataclasses
import functools
import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable

import numpy as np

from ..errors import UserError
from ..kernel.features import features_for
from ..kernel.tiles import Tiles
from ..opencl.renderer import Renderer
from ..reference import renderer as reference
from ..reference.renderer import primary_ray
from ..scene.arrays import camera_basis
from ..scene.model import Mesh, Scene, Triangle
from .stats import median


def triangles_only(scene: Scene) -> Scene:
    """The scene's triangles and meshes, one sample per pixel."""
    return dataclasses.replace(
        scene, objects=tuple(o for o in scene.objects if isinstance(o, (Triangle, Mesh))),
        render=dataclasses.replace(scene.render, samples=1))


@dataclasses.dataclass
class Rays:
    """The rays a comparison traces, float32, and our kernel's answers."""
    scene: Scene                   # triangles only
    geometry: reference.Geometry   # its triangles (corners, normals) in float64, scene order
    origins: np.ndarray            # (N, 3) primary rays, our tile order
    directions: np.ndarray
    hits: np.ndarray               # our pr_hit per primary ray (prim in scene numbering)
    primary_s: list[float]         # our kernel seconds per timed trace

    @property
    def corners(self) -> np.ndarray:
        """(T, 3, 3) float32."""
        return np.ascontiguousarray(self.geometry.corners, np.float32)

    def shadow(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The shadow rays of the hits (origins, directions, tmax), light by light."""
        hits, hit = self.hits, self.hits["prim"] >= 0
        parts = reference.shadow_rays(
            self.scene, self.geometry, self.origins[hit].astype(np.float64),
            self.directions[hit].astype(np.float64), hits["t"][hit].astype(np.float64),
            hits["prim"][hit].astype(np.int64), hits["u"][hit].astype(np.float64),
            hits["v"][hit].astype(np.float64), np.float32)
        return tuple(np.ascontiguousarray(np.concatenate([part[k] for part in parts]))
                     for k in (1, 2, 3))


def _ours(trace: Callable[[], tuple[object, float]], repeat: int) -> tuple[object, list[float]]:
    """`trace()` (a result and its kernel seconds) run `repeat` + 1 times: the
    last result, and the seconds of every run but the first (which compiles)."""
    runs = [trace() for _ in range(repeat + 1)]
    return runs[-1][0], [seconds for _, seconds in runs[1:]]


def same_rays(renderer: Renderer, scene: Scene, repeat: int) -> Rays:
    """Our primary rays of `scene` (triangles only), traced `repeat` + 1
    times by our kernel (the first untimed)."""
    only = triangles_only(scene)
    geometry = reference.geometry_of(only, grid=False)
    if not len(geometry.corners):
        raise UserError(f"{scene.source}: comparing with Embree or Mitsuba needs triangles "
                        f"in the scene")
    # Pixel centres in the renderer's tile order (packets of nearby rays);
    # the peers get the very same arrays.
    shape = renderer.resolve(features_for(only))
    tiles = Tiles(scene.render.width, scene.render.height, shape.tile_pixels, shape.tile_width)
    origins, directions = primary_ray(only, tiles.pixel_order(), 0)
    o32 = np.ascontiguousarray(origins, np.float32)
    d32 = np.ascontiguousarray(directions, np.float32)
    hits, seconds = _ours(lambda: renderer.nearest_hits(only, o32, d32), repeat)
    return Rays(only, geometry, o32, d32, hits, seconds)


# --------------------------------------------------------------------------
# Embree


def _embree_scene(corners: np.ndarray):
    try:
        from embreex import mesh_construction, rtcore_scene
    except ImportError:
        raise UserError("--compare-embree needs the bench extra: pip install '.[bench]'") from None
    embree = rtcore_scene.EmbreeScene()
    mesh_construction.TriangleMesh(embree, corners)
    return embree


def _threaded(run: Callable, arrays: list[np.ndarray], threads: int) -> float:
    """Seconds for `threads` threads to run `run` over interleaved slices of `arrays`."""
    parts = [[a[i::threads].copy() for a in arrays] for i in range(threads)]
    workers = [threading.Thread(target=run, args=part) for part in parts]
    start = time.perf_counter()
    for w in workers:
        w.start()
    for w in workers:
        w.join()
    return time.perf_counter() - start


def compare_with_embree(renderer: Renderer, rays: Rays, repeat: int) -> dict:
    """The primary rays and the shadow rays through Embree and our kernels."""
    start = time.perf_counter()
    embree = _embree_scene(rays.corners)
    embree_ids = embree.run(rays.origins, rays.directions)  # the first call also builds the BVH
    build_s = time.perf_counter() - start

    def occluded(o, d, t):
        return embree.run(o, d, dists=t, query="OCCLUDED")

    def threads_seconds(run: Callable, arrays: list[np.ndarray]) -> dict[str, float]:
        return {str(k): median(_threaded(run, arrays, k) for _ in range(repeat)) for k in (1, 2)}

    primary = threads_seconds(embree.run, [rays.origins, rays.directions])
    n = len(rays.origins)
    ours_s = median(rays.primary_s)
    result = {
        "rays": n,
        "hits": int(np.count_nonzero(rays.hits["prim"] >= 0)),
        "embree_hits": int(np.count_nonzero(embree_ids >= 0)),
        "embree_build_s": build_s,
        "mrays_per_s": n / ours_s / 1e6,
        "embree_mrays_per_s": {k: n / s / 1e6 for k, s in primary.items()},
        "ratio": min(primary.values()) / ours_s,
    }
    so, sd, st = rays.shadow()
    if len(so):
        shadow = threads_seconds(occluded, [so, sd, st])
        blocked, seconds = _ours(lambda: renderer.occluded_rays(rays.scene, so, sd, st), repeat)
        ours_shadow_s = median(seconds)
        m = len(so)
        result["shadow"] = {
            "rays": m,
            "occluded": int(np.count_nonzero(blocked)),
            "embree_occluded": int(np.count_nonzero(occluded(so, sd, st) >= 0)),
            "mrays_per_s": m / ours_shadow_s / 1e6,
            "embree_mrays_per_s": {k: m / s / 1e6 for k, s in shadow.items()},
            "ratio": min(shadow.values()) / ours_shadow_s,
        }
    return result


# --------------------------------------------------------------------------
# Mitsuba 3

MITSUBA_VARIANT = "llvm_ad_rgb"
# A fresh process starts the LLVM backend first: Dr.Jit aborts the whole
# process when it finds an LLVM it cannot use (LLVM 15 does that; Debian's
# libllvm19 works, found by itself or named by DRJIT_LIBLLVM_PATH).
_MITSUBA_PROBE = f"""
import mitsuba as mi
mi.set_variant("{MITSUBA_VARIANT}")
scene = mi.load_dict({{"type": "scene", "shape": {{"type": "sphere"}}}})
ray = mi.Ray3f(mi.Point3f(0, 0, -3), mi.Vector3f(0, 0, 1))
assert scene.ray_intersect_preliminary(ray).is_valid()[0]
"""


@functools.cache
def backend_failure() -> str | None:
    """Why Mitsuba's LLVM backend does not start in a fresh process (its last
    line of error), or None when it does: asked once per process."""
    probe = subprocess.run([sys.executable, "-c", _MITSUBA_PROBE], capture_output=True,
                           text=True, timeout=300)
    if probe.returncode == 0:
        return None
    return (probe.stderr.strip().splitlines() or ["(no message)"])[-1]


def _mitsuba():
    try:
        import drjit  # noqa: F401 - Mitsuba's own dependency, checked for the message
        import mitsuba  # noqa: F401
    except ImportError:
        raise UserError("--compare-mitsuba needs the bench extra: pip install '.[bench]'") \
            from None
    failure = backend_failure()
    if failure is not None:
        raise UserError(f"--compare-mitsuba: Mitsuba's LLVM backend did not start ({failure}); "
                        f"it needs LLVM 16 or later, e.g. Debian's libllvm19, found by "
                        f"Dr.Jit or named by DRJIT_LIBLLVM_PATH")
    import drjit as dr
    import mitsuba as mi
    mi.set_variant(MITSUBA_VARIANT)
    return mi, dr


def _mitsuba_mesh(mi, rays: Rays, material) -> object:
    """One Mitsuba mesh of the scene's triangles (corners unshared, as in
    our buffers), diffuse, with vertex normals where any face is smooth:
    a smooth face's own, a flat face's geometric normal at its corners."""
    geo = rays.geometry
    corners = rays.corners.reshape(-1, 3)
    smooth = geo.smooth_index >= 0
    props = mi.Properties()
    props["bsdf"] = mi.load_dict({"type": "diffuse", "reflectance": {
        "type": "rgb", "value": list(material.diffuse)}})
    mesh = mi.Mesh("triangles", len(corners), len(geo.corners), props=props,
                   has_vertex_normals=bool(smooth.any()))
    params = mi.traverse(mesh)
    params["vertex_positions"] = mi.Float(corners.ravel())
    params["faces"] = mi.UInt32(np.arange(len(corners), dtype=np.uint32))
    if smooth.any():
        normals = np.repeat(geo.tri_normals[:, None], 3, axis=1)
        normals[smooth] = geo.vertex_normals[geo.smooth_index[smooth]]
        params["vertex_normals"] = mi.Float(np.ascontiguousarray(normals, np.float32).ravel())
    params.update()
    return mesh


def _mitsuba_light(mi, light) -> dict:
    rgb = {"type": "rgb", "value": list(light.intensity)}
    if light.kind == "point":
        return {"type": "point", "position": list(light.position), "intensity": rgb}
    if light.kind == "directional":
        return {"type": "directional", "direction": list(light.direction), "irradiance": rgb}
    target = np.asarray(light.position) + np.asarray(light.direction)
    return {"type": "spot", "intensity": rgb, "cutoff_angle": float(light.cutoff),
            "to_world": mi.ScalarTransform4f().look_at(origin=list(light.position),
                                                      target=list(target), up=[0, 1, 0])}


def mitsuba_scene(mi, rays: Rays):
    """Our scene as Mitsuba sees it: the same triangles, pinhole camera
    (vertical field of view) and lights; the diffuse colour of the first
    mesh's material; `direct` with one emitter sample per light and no
    BSDF samples (ours traces one shadow ray per light and no other ray)."""
    scene = rays.scene
    eye, forward, _, up = camera_basis(scene)
    material = scene.materials[next(o.material for o in scene.objects
                                    if isinstance(o, (Mesh, Triangle)))]
    return mi.load_dict({
        "type": "scene",
        "integrator": {"type": "direct", "emitter_samples": len(scene.lights),
                       "bsdf_samples": 0},
        "sensor": {"type": "perspective", "fov": float(scene.camera.fov), "fov_axis": "y",
                   "to_world": mi.ScalarTransform4f().look_at(
                       origin=list(map(float, eye)), target=list(map(float, eye + forward)),
                       up=list(map(float, up))),
                   "film": {"type": "hdrfilm", "width": scene.render.width,
                            "height": scene.render.height, "rfilter": {"type": "box"}},
                   "sampler": {"type": "independent", "sample_count": 1}},
        "mesh": _mitsuba_mesh(mi, rays, material),
        **{f"light{i}": _mitsuba_light(mi, light) for i, light in enumerate(scene.lights)},
    })


def compare_with_mitsuba(renderer: Renderer, rays: Rays, repeat: int) -> dict:
    """Our primary rays as one Mitsuba packet (ray_intersect_preliminary),
    and whole frames: Mitsuba's `direct` integrator against our render of
    the same triangles and lights, wall time of each (its kernels are
    compiled by a warm-up call first, as ours are)."""
    mi, dr = _mitsuba()
    start = time.perf_counter()
    ms = mitsuba_scene(mi, rays)
    build_s = time.perf_counter() - start
    ray = mi.Ray3f(mi.Point3f(*(mi.Float(rays.origins[:, k].copy()) for k in range(3))),
                   mi.Vector3f(*(mi.Float(rays.directions[:, k].copy()) for k in range(3))))
    dr.eval(ray)

    def trace() -> tuple[float, object]:
        begin = time.perf_counter()
        si = ms.ray_intersect_preliminary(ray)
        dr.eval(si.t, si.prim_index)
        dr.sync_thread()
        return time.perf_counter() - begin, si

    trace()
    timed = [trace() for _ in range(repeat)]
    mitsuba_primary_s = median(t for t, _ in timed)
    mitsuba_hits = int(np.count_nonzero(np.isfinite(np.array(timed[-1][1].t))))

    def frame() -> float:
        begin = time.perf_counter()
        image = mi.render(ms, spp=1, seed=0)
        dr.eval(image)
        dr.sync_thread()
        return time.perf_counter() - begin

    frame()
    mitsuba_frame_s = median(frame() for _ in range(repeat))
    features = features_for(rays.scene)
    renderer.render(rays.scene, features)  # warm: the build and the BVH
    ours = [renderer.render(rays.scene, features) for _ in range(repeat)]
    frame_s = median(r.render_s for r in ours)
    kernel_s = median(sum(r.stage_s.values()) for r in ours)
    n = len(rays.origins)
    ours_primary_s = median(rays.primary_s)
    return {
        "variant": MITSUBA_VARIANT, "version": mi.__version__,
        "libllvm": os.environ.get("DRJIT_LIBLLVM_PATH", "found by Dr.Jit"),
        "threads": dr.thread_count(), "scene_build_s": build_s,
        "rays": n,
        "hits": int(np.count_nonzero(rays.hits["prim"] >= 0)), "mitsuba_hits": mitsuba_hits,
        "mrays_per_s": n / ours_primary_s / 1e6,
        "mitsuba_mrays_per_s": n / mitsuba_primary_s / 1e6,
        "primary_ratio": mitsuba_primary_s / ours_primary_s,
        "frame": {"lights": len(rays.scene.lights), "render_s": frame_s, "kernel_s": kernel_s,
                  "shadow_rays": ours[0].rays["shadow"], "mitsuba_s": mitsuba_frame_s,
                  "ratio": mitsuba_frame_s / frame_s},
    }
