"""Finding kernels/, building programs once per (device, options)."""

from __future__ import annotations

import hashlib
from functools import cache
from importlib import resources
from pathlib import Path

import pyopencl as cl


class BuildError(RuntimeError):
    """An OpenCL build failed; carries the options and the compiler log."""


@cache
def kernel_dir() -> Path:
    """The folder of .cl/.h sources: pycl_render/kernels in a wheel, or the
    repository's top-level kernels/ when running from a checkout."""
    try:
        installed = Path(str(resources.files("pycl_render.kernels")))
        if (installed / "common.h").is_file():
            return installed
    except (ModuleNotFoundError, TypeError):
        pass
    checkout = Path(__file__).resolve().parent.parent / "kernels"
    if (checkout / "common.h").is_file():
        return checkout
    raise BuildError("kernel sources not found (pycl_render/kernels is missing from the install)")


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
