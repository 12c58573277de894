"""Finding kernels/, and building programs once per (context, entry file, options)."""

from __future__ import annotations

import hashlib
import os
import re
import threading
import time
import warnings
from collections import OrderedDict
from collections.abc import Callable
from functools import cache
from pathlib import Path

import pyopencl as cl

from ..errors import BuildError

# A successful build's log is no news to our users (Intel's compiler lists
# what it vectorised, in a warning at every build), unless they asked
# pyopencl for it.
if not os.environ.get("PYOPENCL_COMPILER_OUTPUT"):
    warnings.filterwarnings("ignore", category=cl.CompilerWarning)

__all__ = ["BuildError", "ProgramCache", "build_program", "failure_reason", "kernel_dir",
           "source_hash"]


@cache
def kernel_dir() -> Path:
    """The folder of .cl/.h sources: pycl_render/kernels in an installed
    package, or the repository's top-level kernels/ in a checkout."""
    package = Path(__file__).resolve().parent.parent
    for folder in (package / "kernels", package.parent / "kernels"):
        if (folder / "common.h").is_file():
            return folder
    raise BuildError(f"kernel sources not found beside {package} (a broken install?)")


@cache
def source_hash() -> str:
    """Hash of every kernel source: a driver cache that ignores #include'd
    headers still sees a new option string when any file changes."""
    digest = hashlib.sha256()
    for path in sorted(kernel_dir().glob("*.[ch]*")):
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def failure_reason(device: cl.Device, log: str) -> str:
    """The one line that says why a build failed, from the compiler's log:
    the first error it reports, or what a known failure means."""
    cpu = re.search(r"unknown target CPU '([^']*)'", log)
    if cpu:  # PoCL on a CPU its LLVM does not know (PoCL issue #1049)
        version = device.platform.version
        pocl, llvm = re.search(r"PoCL ([\w.]+)", version), re.search(r"LLVM (\d+)", version)
        who = (f"PoCL {pocl.group(1)}" + (f" (LLVM {llvm.group(1)})" if llvm else "")
               if pocl else device.platform.name.strip())
        return f"{who} cannot compile for this CPU (\"unknown target CPU '{cpu.group(1)}'\")"
    lines = [line.strip() for line in log.splitlines() if line.strip()]
    error = next((line for line in lines if re.search(r"\berror\b:", line, re.IGNORECASE)),
                 next((line for line in lines if "error" in line.lower()
                       and not line.startswith("Options used")), ""))
    # "<temporary file>.cl:13:2: error: what": what
    error = re.sub(r"^.*?\berror:\s*(\S+\.(cl|h):\d+(:\d+)?:\s*)?", "", error,
                   flags=re.IGNORECASE)
    return f"its compiler fails: {error[:200]}" if error else "its compiler fails (no error line)"


def build_program(context: cl.Context, entry: str, options: list[str]) -> cl.Program:
    """Build kernels/`entry` for the context's devices with `options` (no
    caching). A failure is a BuildError of one line (the device and the
    first error); its detail holds the options and the whole log."""
    folder = kernel_dir()
    full = ["-cl-std=CL1.2", f"-I{folder}", f"-DPR_SOURCE_HASH=0x{source_hash()}", *options]
    source = (folder / entry).read_text()
    try:
        return cl.Program(context, source).build(options=full)
    except cl.RuntimeError as exc:
        device = context.devices[0]
        label = f"{device.platform.name.strip()} / {device.name.strip()}"
        raise BuildError(f"{label}: building {entry} failed: {failure_reason(device, str(exc))}",
                         detail=f"options: {' '.join(full)}\n{exc}") from None


class ProgramCache:
    """The programs built for one context, by (entry file, options): at most
    `capacity`, the least recently used dropped first (each keeps its
    device binaries in memory; 32 hold every mode combination of a few
    scenes). Safe to share between threads: a program is built once even
    when several ask for it at the same time."""

    def __init__(self, context: cl.Context, capacity: int = 32):
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self.context = context
        self.capacity = capacity
        self._programs: OrderedDict[tuple, cl.Program] = OrderedDict()
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return len(self._programs)

    def has(self, entry: str, options: list[str]) -> bool:
        with self._lock:
            return (entry, tuple(options)) in self._programs

    def get(self, entry: str, options: list[str],
            prepare: Callable[[cl.Program], None] | None = None) -> tuple[cl.Program, float]:
        """The program and the seconds this call spent building it (0 when
        cached). `prepare(program)` runs after a new build, before the program
        is cached (so a program found here is always prepared); its time counts."""
        key = (entry, tuple(options))
        with self._lock:  # builds are serialised; PoCL builds one at a time anyway
            program = self._programs.get(key)
            if program is not None:
                self._programs.move_to_end(key)
                return program, 0.0
            start = time.perf_counter()
            program = build_program(self.context, entry, options)
            if prepare is not None:
                prepare(program)
            self._programs[key] = program
            while len(self._programs) > self.capacity:
                self._programs.popitem(last=False)
            return program, time.perf_counter() - start
