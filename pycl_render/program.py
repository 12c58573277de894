"""Finding kernels/, and building programs once per (context, entry file, options)."""

from __future__ import annotations

import hashlib
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from functools import cache
from pathlib import Path

import pyopencl as cl

from .errors import BuildError

__all__ = ["BuildError", "ProgramCache", "build_program", "kernel_dir", "source_hash"]


@cache
def kernel_dir() -> Path:
    """The folder of .cl/.h sources: pycl_render/kernels in an installed
    package, or the repository's top-level kernels/ in a checkout."""
    package = Path(__file__).resolve().parent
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


def build_program(context: cl.Context, entry: str, options: list[str]) -> cl.Program:
    """Build kernels/`entry` for the context's devices with `options` (no caching)."""
    folder = kernel_dir()
    full = ["-cl-std=CL1.2", f"-I{folder}", f"-DPR_SOURCE_HASH=0x{source_hash()}", *options]
    source = (folder / entry).read_text()
    try:
        return cl.Program(context, source).build(options=full)
    except cl.RuntimeError as exc:
        raise BuildError(f"building {entry} failed with options {' '.join(full)}:\n{exc}") from None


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
