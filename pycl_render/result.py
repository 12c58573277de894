"""What a render returns: the image, its timings and the timeline of device
operations. Plain data (no OpenCL objects survive pickling), so a result can
travel from a worker process."""

from __future__ import annotations

import statistics
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Operation:
    """One device operation: a kernel launch or a copy, as the recorder
    (timeline.Recorder) noted it and its profiling event timed it."""

    name: str                           # kernel name, or what was copied
    kind: str                           # "kernel", "upload" (host to device) or "download"
    stage: str                          # the render step it belongs to ("primary", "shade", ...)
    global_size: tuple[int, ...] = ()   # kernels: work-items
    local_size: tuple[int, ...] = ()    # kernels: work-group size
    nbytes: int = 0                     # copies: bytes moved
    queued_ns: int = 0                  # device clock (CL_PROFILING_COMMAND_*), nanoseconds
    start_ns: int = 0
    end_ns: int = 0
    event: Any = field(default=None, compare=False, repr=False)  # the OpenCL event, in-process only

    @property
    def seconds(self) -> float:
        """Device time from start to end."""
        return (self.end_ns - self.start_ns) * 1e-9

    def __getstate__(self):
        state = dict(self.__dict__)
        state["event"] = None  # an OpenCL event does not leave its process
        return state

    def __setstate__(self, state):
        for name, value in state.items():
            object.__setattr__(self, name, value)


def stage_seconds(timeline: tuple[Operation, ...] | list[Operation]) -> dict[str, float]:
    """Kernel seconds per stage, stages in the order they first ran."""
    out: dict[str, float] = {}
    for op in timeline:
        if op.kind == "kernel":
            out[op.stage] = out.get(op.stage, 0.0) + op.seconds
    return out


def median(values) -> float:
    """The median of seconds (or any numbers), as a float."""
    return float(statistics.median(values))


def path_text(kernels: str, lanes: int, ray_bvh: str | None = None) -> str:
    """How `bench` and `profile` name the kernel path that ran: "packets
    (8 rays a work-item)", "rays (1 ray a work-item, binary tree)"."""
    tree = f", {ray_bvh or 'binary'} tree" if kernels == "rays" else ""
    return f"{kernels} ({lanes} {'ray' if lanes == 1 else 'rays'} a work-item{tree})"


def mrays_per_s(rays: dict[str, int], primary_s: float, shade_s: float,
                total_s: float) -> dict[str, float]:
    """Ray throughput of a render's stage times: primary rays per second of
    the primary stage, shadow rays per second of shading, all per total."""
    def rate(n: int, seconds: float) -> float:
        return n / seconds / 1e6 if n and seconds > 0 else 0.0

    return {"primary": rate(rays["primary"], primary_s), "shadow": rate(rays["shadow"], shade_s),
            "total": rate(rays["primary"] + rays["shadow"], total_s)}


@dataclass
class RenderResult:
    image: np.ndarray | None       # (H, W, 3), float32 or float64 (the precision); None when
                                   # the rows went elsewhere (Renderer.render(rows=...))
    build_s: float = 0.0           # program build (0 when it was cached)
    accel_s: float = 0.0           # BVH build (part of render_s; 0 for a reused tree)
    render_s: float = 0.0          # packing, BVH, uploads, launches, read-back (wall clock)
    timeline: tuple[Operation, ...] = ()                     # every device operation, in order
    rays: dict[str, int] = field(default_factory=dict)       # primary and shadow rays traced
    features: Any = None           # the features.Features it was built with, lanes resolved
    # Counting builds only (Features.counters): per ray kind ("primary",
    # "shadow"), each ray's (nodes, boxes, triangles, spheres), see counters.py.
    counters: dict[str, np.ndarray] | None = None
    # The per-pixel passes the render asked for (passes.py): {name: (H, W) or
    # (H, W, C)}, floats in the render's precision, ids int32; {} without
    # passes, and when the rows went to a `rows` callback (with their bands).
    passes: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def stage_s(self) -> dict[str, float]:
        """Kernel time per stage ("primary", "shade"), from the timeline."""
        return stage_seconds(self.timeline)
