"""The one door of every device operation: kernel launches and copies go
through a Recorder, which notes each one's name, sizes or bytes and OpenCL
event, and turns them into the render's timeline (operations.Operation)."""

from __future__ import annotations

import numpy as np
import pyopencl as cl

from ..operations import Operation


class Recorder:
    """Enqueues operations on `queue` (which must have profiling enabled)
    and remembers them, in order."""

    def __init__(self, context: cl.Context, queue: cl.CommandQueue):
        self.context = context
        self.queue = queue
        self._pending: list[tuple[dict, cl.Event]] = []

    def upload(self, name: str, array: np.ndarray, stage: str) -> cl.Buffer:
        """A new read-only device buffer holding `array`."""
        buffer = cl.Buffer(self.context, cl.mem_flags.READ_ONLY, array.nbytes)
        self.write(name, buffer, array, stage)
        return buffer

    def write(self, name: str, buffer: cl.Buffer, array: np.ndarray, stage: str) -> cl.Event:
        """Copy `array` into `buffer` (queued; pyopencl keeps `array` alive until done)."""
        event = cl.enqueue_copy(self.queue, buffer, array, is_blocking=False)
        return self._note(event, name=name, kind="upload", stage=stage, nbytes=array.nbytes)

    def read(self, name: str, array: np.ndarray, buffer: cl.Buffer, stage: str,
             blocking: bool = True) -> cl.Event:
        """Copy `buffer` into `array`."""
        event = cl.enqueue_copy(self.queue, array, buffer, is_blocking=blocking)
        return self._note(event, name=name, kind="download", stage=stage, nbytes=array.nbytes)

    def launch(self, kernel: cl.Kernel, global_size: tuple[int, ...],
               local_size: tuple[int, ...] | None, stage: str) -> cl.Event:
        """Run `kernel` (its arguments set) over `global_size` work-items, in
        work-groups of `local_size` (None: the driver's choice, noted as ())."""
        event = cl.enqueue_nd_range_kernel(self.queue, kernel, global_size, local_size)
        return self._note(event, name=kernel.function_name, kind="kernel", stage=stage,
                          global_size=tuple(global_size), local_size=tuple(local_size or ()))

    def _note(self, event: cl.Event, **what) -> cl.Event:
        self._pending.append((what, event))
        return event

    def operations(self) -> tuple[Operation, ...]:
        """Every operation so far, timed (waits for them to finish)."""
        if self._pending:
            cl.wait_for_events([event for _, event in self._pending])
        for _, event in self._pending:
            event.wait()  # a copy's event lets go of its host array only here
        return tuple(Operation(**what, queued_ns=event.profile.queued, start_ns=event.profile.start,
                               end_ns=event.profile.end, event=event)
                     for what, event in self._pending)
