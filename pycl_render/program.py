"""Finding kernels/, building programs once per (device, options)."""

from __future__ import annotations

import hashlib
from functools import cache
from pathlib import Path

import pyopencl as cl


class BuildError(RuntimeError):
    """An OpenCL build failed; carries the options and the compiler log."""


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


_programs: dict[tuple, cl.Program] = {}


def build_program(context: cl.Context, entry: str, options: list[str]) -> cl.Program:
    """Build kernels/`entry` for the context's devices with `options`, once."""
    folder = kernel_dir()
    key = (context.int_ptr, entry, tuple(options))
    program = _programs.get(key)
    if program is not None:
        return program
    full = ["-cl-std=CL1.2", f"-I{folder}", f"-DPR_SOURCE_HASH=0x{source_hash()}", *options]
    source = (folder / entry).read_text()
    try:
        program = cl.Program(context, source).build(options=full)
    except cl.RuntimeError as exc:
        raise BuildError(f"building {entry} failed with options {' '.join(full)}:\n{exc}") from None
    _programs[key] = program
    return program
