"""The timeline of a render's device operations: each kernel launch and
copy as plain data (no OpenCL object survives pickling), so a render's
result can travel from a worker process, and the stage times summed from
it; and the host's side of the same render, as named steps."""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass, field
from typing import Any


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


# The host's steps of a render (Renderer.render), in the order they first
# run: `profile` reports each, and what the wall holds beyond them.
HOST_STAGES = ("checks", "scene packing and upload", "program lookup", "frame buffers",
               "launches", "waiting for kernels", "read-back", "post-processing",
               "event timing")


@dataclass(frozen=True)
class HostStep:
    """One step of the host's, on time.perf_counter (seconds)."""

    name: str
    start: float
    end: float


class HostClock:
    """The host's steps of one render, in order: `with clock.step(name):`."""

    def __init__(self):
        self.steps: list[HostStep] = []

    @contextlib.contextmanager
    def step(self, name: str):
        start = time.perf_counter()
        try:
            yield
        finally:
            self.steps.append(HostStep(name, start, time.perf_counter()))


def step_seconds(steps) -> dict[str, float]:
    """Seconds per host stage over `steps` (HostStep), stages in HOST_STAGES order."""
    out = dict.fromkeys(HOST_STAGES, 0.0)
    for s in steps:
        out[s.name] = out.get(s.name, 0.0) + s.end - s.start
    return out
