"""`pycl-render profile`: where a render's time goes, per kernel launch and
copy (the render's timeline), with the program build cold and warm, the BVH
build, and the host's share, and the same as a Trace Event Format file.
"""

from __future__ import annotations

import dataclasses
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from ..files import ReadPolicy
from ..kernel.bands import LOCAL_SIZE
from ..kernel.features import Features, features_for
from ..opencl import counters as traversal
from ..opencl.devices import device_spec, version_line, versions
from ..opencl.program import build_program
from ..opencl.renderer import Renderer
from ..operations import step_seconds
from ..scene.load import load_with_overrides
from .stats import Throughput, mrays_per_s, path_text, plain

_COLD_BUILD = """
import json, sys, time
from pycl_render.kernel.features import Features
from pycl_render.opencl.renderer import Renderer
fields = json.loads(sys.argv[2])
fields["extra_defines"] = tuple(tuple(x) for x in fields["extra_defines"])
renderer = Renderer(sys.argv[1], local_size=json.loads(sys.argv[3]))
start = time.perf_counter()
renderer.program(Features(**fields))  # the build and the render kernels' compile
print(time.perf_counter() - start)
"""


@dataclass(frozen=True)
class ProfileBuilds:
    """Seconds of the builds around the timed renders."""

    cold: float | None  # the build and its kernels' compile in a fresh process, empty caches
    warm: float         # the same with the disk caches warm
    accel: float        # the BVH build
    first_launch: float  # what the first render took beyond the median


@dataclass(frozen=True)
class KernelRow:
    """One kernel over the timed renders: its event time summed over a render."""

    name: str
    global_size: list[int]
    local_size: list[int]  # [] under the driver's choice
    launches: int          # per render: a band and a sample pass a launch
    median_s: float
    min_s: float
    max_s: float


@dataclass(frozen=True)
class TransferRow:
    """One direction of copies in a render."""

    direction: str  # "host to device" or "device to host"
    bytes: int
    copies: int
    median_s: float
    min_s: float
    max_s: float
    gb_per_s: float


# The wall of a render beyond the host's named steps.
UNNAMED = "unnamed (between steps)"


@dataclass(frozen=True)
class HostStageRow:
    """One of the host's steps of a render (operations.HOST_STAGES), over
    the timed renders: its seconds a render and its share of the wall."""

    name: str
    median_s: float
    min_s: float
    max_s: float
    share: float  # median_s / the median wall


@dataclass(frozen=True)
class ProfileResult:
    """One scene's `profile` on one device; `to_json()` is its object in --json."""

    scene: str
    device: str
    versions: dict[str, str]
    path: str               # the kernel path: "packets" or "rays"
    lanes: int
    ray_bvh: str | None
    width: int
    height: int
    samples: int
    triangles: int
    build_s: ProfileBuilds
    kernels: list[KernelRow]
    transfers: list[TransferRow]
    wall_s: float           # one render, build excluded (median)
    device_s: float         # the kernels and copies of it
    host_s: float           # the rest: Python, launches, waiting
    covered: float          # device_s / wall_s
    # The host's steps of a render, HOST_STAGES in order, then "unnamed":
    # the wall beyond them (Python between the steps). The host waits for
    # the device in "waiting for kernels" and "read-back".
    host_stages: list[HostStageRow]
    named: float            # the named steps' share of the wall (median over renders)
    rays: dict[str, int]    # "primary", "shadow"
    mrays_per_s: Throughput
    # --counters: per ray kind, "rays" and per count (counters.FIELDS) its
    # mean, p99 and max per ray; None without.
    counters: dict[str, Any] | None
    # The Trace Event Format events of the middle render (write_trace): not in --json.
    trace: list[dict[str, Any]] = field(default_factory=list, repr=False)

    def to_json(self) -> dict[str, Any]:
        return plain(self, omit=("trace",))


def cold_build_seconds(device: str, features: Features,
                       local_size: int | None = LOCAL_SIZE) -> float:
    """The program's build, with the render kernels' compile at their first
    launch, in a fresh process with empty PoCL and pyopencl caches (PoCL
    reads POCL_CACHE_DIR once, when it starts)."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, POCL_CACHE_DIR=cache, PYOPENCL_NO_CACHE="1")
        proc = subprocess.run([sys.executable, "-c", _COLD_BUILD, device,
                               json.dumps(dataclasses.asdict(features)), json.dumps(local_size)],
                              capture_output=True, text=True, env=env, timeout=600)
    if proc.returncode != 0:
        raise RuntimeError(f"cold build failed: {proc.stderr.strip()[-500:]}")
    return float(proc.stdout.split()[-1])


def _stats(values: list[float]) -> dict[str, float]:
    return {"median_s": float(statistics.median(values)), "min_s": float(min(values)),
            "max_s": float(max(values))}


def profile_scene(renderer: Renderer, path: str, repeat: int, changes: dict | None = None,
                  policy: ReadPolicy | None = None, cold: bool = True, counters: bool = False,
                  progress: Callable[[str], None] = lambda message: None) -> ProfileResult:
    """Profile frame 1 of the scene at `path` on `renderer`'s device."""
    host: list[tuple[str, float, float]] = []  # (step, start, end) on perf_counter

    def step(name: str, start: float) -> float:
        end = time.perf_counter()
        host.append((name, start, end))
        return end

    start = time.perf_counter()
    scene = load_with_overrides(path, changes, policy).at_frame(1)
    start = step("load", start)
    features = renderer.resolve(features_for(scene))
    progress("cold build (a fresh process, empty caches)" if cold else "build")
    cold_s = None
    if cold:
        cold_s = cold_build_seconds(device_spec(renderer.device), features, renderer.local_size)
        start = step("cold build (another process)", start)
    start = time.perf_counter()
    # With the disk caches warm now; built into the renderer's own cache,
    # unless it had the program already: then one build is timed apart.
    if renderer.program(features)[1] == 0.0:
        renderer.warm_up(build_program(renderer.context, "render.cl",
                                       renderer.build_options(features)), features)
    start = step("build", start)
    warm_s = host[-1][2] - host[-1][1]
    packed, _, _ = renderer.upload(scene, features)  # packed, the BVH built, copies made
    upload_ops = renderer.upload_timeline
    end = time.perf_counter()
    # The BVH's time as bench reports it: its build, whether now or for an
    # earlier upload; on the host track, the time this upload took apart.
    accel_s = packed.bvh.build_s if packed.bvh is not None else 0.0
    copies_s = sum(op.seconds for op in upload_ops)
    built_s = packed.accel_s
    pack_end = max(start, end - built_s - copies_s)
    host += [("pack", start, pack_end), ("bvh", pack_end, pack_end + built_s),
             ("upload", pack_end + built_s, end)]
    first_start = time.perf_counter()
    # The build already launched the kernels once (PoCL compiles at a first
    # launch); what this first render takes beyond the others is left over.
    renderer.render(scene, features)
    first_s = step("first render", first_start) - first_start
    runs, walls = [], []
    for k in range(repeat):
        progress(f"render {k + 1} of {repeat}")
        begin = time.perf_counter()
        result = renderer.render(scene, features)
        walls.append(step(f"render {k + 1}", begin) - begin)
        runs.append((begin, result))
    wall_s = float(statistics.median(walls))
    host_stages, named = _host_stage_rows([r.host_steps for _, r in runs], walls)
    kernels = _kernel_rows([r.timeline for _, r in runs])
    transfers = _transfer_rows([r.timeline for _, r in runs])
    device_s = sum(k.median_s for k in kernels) + sum(t.median_s for t in transfers)
    rays = runs[0][1].rays
    stage = {name: float(statistics.median(r.stage_s.get(name, 0.0) for _, r in runs))
             for name in ("primary", "shade")}
    trace_begin, trace_result = runs[len(runs) // 2]
    counts = None
    if counters:  # a build of its own, so the timed renders above paid nothing for it
        progress("counting render (a counting build)")
        counted = renderer.render(scene, dataclasses.replace(features, counters=True))
        counts = traversal.summary(counted.counters)
    return ProfileResult(
        scene=str(path), device=renderer.label, versions=versions(renderer.device),
        path=features.kernels, lanes=features.lanes, ray_bvh=features.ray_bvh,
        width=scene.render.width, height=scene.render.height, samples=scene.render.samples,
        triangles=len(packed.triangle_order),
        build_s=ProfileBuilds(cold_s, warm_s, accel_s, max(first_s - wall_s, 0.0)),
        kernels=kernels, transfers=transfers,
        wall_s=wall_s, device_s=device_s, host_s=max(wall_s - device_s, 0.0),
        covered=device_s / wall_s if wall_s > 0 else 0.0, host_stages=host_stages,
        named=named, rays=rays,
        mrays_per_s=mrays_per_s(rays, stage["primary"], stage["shade"],
                                stage["primary"] + stage["shade"]),
        counters=counts,
        trace=trace_events(host, upload_ops, trace_begin, trace_result.timeline,
                           trace_result.host_steps))


def _host_stage_rows(steps: list[tuple], walls: list[float]) -> tuple[list[HostStageRow], float]:
    """Per host stage over the renders (each render's steps and wall), and
    the median share of the wall the named stages hold."""
    per_render = [step_seconds(s) for s in steps]
    wall = statistics.median(walls)
    rows = []
    for name in [*per_render[0], UNNAMED]:
        values = [max(w - sum(p.values()), 0.0) if name == UNNAMED else p.get(name, 0.0)
                  for p, w in zip(per_render, walls, strict=True)]
        stats = _stats(values)
        rows.append(HostStageRow(name, **stats, share=stats["median_s"] / wall if wall else 0.0))
    named = statistics.median(sum(p.values()) / w for p, w in zip(per_render, walls, strict=True)
                              if w > 0) if any(w > 0 for w in walls) else 0.0
    return rows, float(named)


def _kernel_rows(timelines: list[tuple]) -> list[KernelRow]:
    """Per kernel, over the renders: launches per render and the median, min
    and max of its event time summed over one render."""
    names = list(dict.fromkeys(op.name for op in timelines[0] if op.kind == "kernel"))
    rows = []
    for name in names:
        ops = [op for op in timelines[0] if op.kind == "kernel" and op.name == name]
        per_render = [sum(op.seconds for op in t if op.kind == "kernel" and op.name == name)
                      for t in timelines]
        rows.append(KernelRow(name, list(ops[0].global_size), list(ops[0].local_size),
                              len(ops), **_stats(per_render)))
    return rows


def _transfer_rows(timelines: list[tuple]) -> list[TransferRow]:
    """Per direction, over the renders: bytes per render and the median time."""
    rows = []
    for kind in ("upload", "download"):
        ops = [op for op in timelines[0] if op.kind == kind]
        if not ops:
            continue
        per_render = [sum(op.seconds for op in t if op.kind == kind) for t in timelines]
        nbytes = sum(op.nbytes for op in ops)
        median = float(statistics.median(per_render))
        rows.append(TransferRow("host to device" if kind == "upload" else "device to host",
                                nbytes, len(ops), **_stats(per_render),
                                gb_per_s=nbytes / median / 1e9 if median > 0 else 0.0))
    return rows


def trace_events(host: list[tuple[str, float, float]], upload_ops: tuple, render_begin: float,
                 timeline: tuple, render_steps: tuple = ()) -> list[dict[str, Any]]:
    """Trace Event Format events (what Perfetto and chrome://tracing open):
    the host steps on one track, the host's steps inside one render on a
    second (operations.HostStep), the device's uploads of the scene and that
    render's kernels and copies on a third, in microseconds from the first
    host step. Device times are placed by their own clock, the first
    operation of each group at the host moment it was queued."""
    origin = host[0][1]
    events: list[dict[str, Any]] = []
    for pid, (process, thread) in enumerate((("host", "steps and renders"),
                                             ("device", "kernels and copies")), 1):
        events += [{"ph": "M", "name": "process_name", "pid": pid, "args": {"name": process}},
                   {"ph": "M", "name": "process_sort_index", "pid": pid,
                    "args": {"sort_index": pid}},
                   {"ph": "M", "name": "thread_name", "pid": pid, "tid": 1,
                    "args": {"name": thread}}]
    events.append({"ph": "M", "name": "thread_name", "pid": 1, "tid": 2,
                   "args": {"name": "inside one render"}})
    for name, start, end in host:
        events.append({"ph": "X", "name": name, "cat": "host", "pid": 1, "tid": 1,
                       "ts": (start - origin) * 1e6, "dur": (end - start) * 1e6})
    for s in render_steps:
        events.append({"ph": "X", "name": s.name, "cat": "host stage", "pid": 1, "tid": 2,
                       "ts": (s.start - origin) * 1e6, "dur": (s.end - s.start) * 1e6})
    upload_begin = next(s for n, s, _ in host if n == "upload")
    for ops, begin in ((upload_ops, upload_begin), (timeline, render_begin)):
        if not ops:
            continue
        first = min(op.queued_ns for op in ops)
        for op in ops:
            args = {"stage": op.stage}
            if op.kind == "kernel":
                args.update(global_size=list(op.global_size), local_size=list(op.local_size))
            else:
                args["bytes"] = op.nbytes
            events.append({"ph": "X", "name": op.name, "cat": op.kind, "pid": 2, "tid": 1,
                           "ts": (begin - origin) * 1e6 + (op.start_ns - first) / 1e3,
                           "dur": (op.end_ns - op.start_ns) / 1e3, "args": args})
    return events


def format_profile(r: ProfileResult) -> list[str]:
    """The table `profile` prints for one scene and device."""
    lines = [f"{r.scene} on {r.device} ({r.width}x{r.height}, {r.samples} spp, "
             f"{r.triangles} triangles)",
             f"  versions  {version_line(r.versions)}; kernels "
             f"{path_text(r.path, r.lanes, r.ray_bvh)}"]
    b = r.build_s
    cold = f"{b.cold:.3f} s cold (empty caches), " if b.cold is not None else ""
    lines.append(f"  build     program {cold}{b.warm:.3f} s warm; first launches "
                 f"+{b.first_launch:.3f} s; BVH {b.accel:.3f} s")
    lines.append(f"  {'kernel':<18} {'global':>9} {'local':>5} {'launches':>8} "
                 f"{'median ms':>10} {'min ms':>8} {'max ms':>8}")
    for k in r.kernels:
        local = k.local_size[0] if k.local_size else "drv"
        lines.append(f"  {k.name:<18} {k.global_size[0]:>9} {local:>5} "
                     f"{k.launches:>8} {k.median_s * 1e3:>10.3f} {k.min_s * 1e3:>8.3f} "
                     f"{k.max_s * 1e3:>8.3f}")
    for t in r.transfers:
        lines.append(f"  {t.direction:<18} {t.bytes:>9} B in {t.copies} copies "
                     f"{t.median_s * 1e3:>8.3f} ms  {t.gb_per_s:.2f} GB/s")
    m = r.mrays_per_s
    lines.append(f"  wall      {r.wall_s * 1e3:.3f} ms per render (build excluded): device "
                 f"{r.device_s * 1e3:.3f} ms ({r.covered:.0%}), host "
                 f"{r.host_s * 1e3:.3f} ms")
    lines.append(f"  host      the wall by the host's steps ({r.named:.0%} named):")
    for h in r.host_stages:
        lines.append(f"    {h.name:<26} {h.median_s * 1e3:>9.3f} ms {h.share:>5.0%}")
    lines.append(f"  Mrays/s   primary {m.primary:.1f}  shadow {m.shadow:.1f}  "
                 f"total {m.total:.1f}")
    if r.counters:
        lines.append(f"  {'per ray: mean / p99':<22}" +
                     "".join(f"{name:>16}" for name in traversal.FIELDS))
        for kind, entry in r.counters.items():
            cells = "".join(f"{entry[n]['mean']:>9.2f} / {entry[n]['p99']:<4}"
                            for n in traversal.FIELDS)
            lines.append(f"  {kind:<8} {entry['rays']:>9} rays  {cells}")
    return lines


def format_side_by_side(profiles: list[ProfileResult]) -> list[str]:
    """One scene's profiles on several devices as columns, one row per
    kernel and per figure."""
    names = [f"PoCL {p.versions['pocl']}" if "pocl" in p.versions else
             p.device.split(" / ")[-1][:28] for p in profiles]
    width = max(14, *(len(n) for n in names))
    lines = [f"{profiles[0].scene}: side by side",
             "  " + f"{'':<22}" + "".join(f"{n:>{width + 2}}" for n in names)]

    def row(label: str, values: list[str]) -> None:
        lines.append("  " + f"{label:<22}" + "".join(f"{v:>{width + 2}}" for v in values))

    kernels = list(dict.fromkeys(k.name for p in profiles for k in p.kernels))
    for name in kernels:
        row(f"{name} ms", [next((f"{k.median_s * 1e3:.3f}" for k in p.kernels
                                 if k.name == name), "-") for p in profiles])
    row("wall ms", [f"{p.wall_s * 1e3:.3f}" for p in profiles])
    row("host ms", [f"{p.host_s * 1e3:.3f}" for p in profiles])
    row("build cold / warm s", [f"{p.build_s.cold:.2f} / {p.build_s.warm:.3f}"
                                 if p.build_s.cold is not None else
                                 f"{p.build_s.warm:.3f}" for p in profiles])
    row("Mrays/s total", [f"{p.mrays_per_s.total:.1f}" for p in profiles])
    fastest = min(profiles, key=lambda p: p.wall_s)
    row("wall / fastest", [f"{p.wall_s / fastest.wall_s:.2f}x" for p in profiles])
    return lines


def write_trace(path, events: list[dict[str, Any]]) -> None:
    from ..output.atomic import atomic_write

    text = json.dumps({"traceEvents": events, "displayTimeUnit": "ms"}) + "\n"
    atomic_write(path, lambda f: f.write(text.encode()))
