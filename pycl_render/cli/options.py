"""Options several commands share, defined once: the scene overrides, the
device, and checks of output paths."""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

from ..errors import UserError
from ..files import ALLOW_PATHS_ENV, MAX_FILE_BYTES_ENV, ReadPolicy
from ..jobs.loop import check_output_file
from ..kernel.bands import LOCAL_SIZE
from ..kernel.memory import parse_size
from ..output.atomic import name_too_long
from ..scene.settings import (
    KERNEL_PATHS,
    MAX_SAMPLES,
    MAX_SIZE,
    MODELS,
    PRECISIONS,
    RAY_BVHS,
    TRIANGLE_TESTS,
)
from ..text import display, printable, quoted


def add_allow_path(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--allow-path", action="append", default=[], metavar="DIR",
        help="let scenes also read files (meshes) inside DIR; repeatable. By default a scene "
             "reads only regular files in its own folder tree, after symlinks. "
             f"{ALLOW_PATHS_ENV} adds folders too; {MAX_FILE_BYTES_ENV} bounds a file's size "
             "(default 2 GiB)")


def read_policy(args: argparse.Namespace) -> ReadPolicy:
    """The files.ReadPolicy of --allow-path and the environment (checked)."""
    for folder in args.allow_path:
        if not Path(folder).is_dir():
            raise UserError(f"--allow-path: {folder}: not a directory")
    try:
        return ReadPolicy.from_env(args.allow_path)
    except ValueError as exc:
        raise UserError(str(exc)) from None


MAX_MEMORY_ENV = "PYCL_RENDER_MAX_MEMORY"


def add_max_memory(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--max-memory", metavar="SIZE",
        help="refuse, before rendering, any scene whose estimated peak memory (host, and a CPU "
             "device's buffers) is above SIZE: bytes, or with K, M, G or T (binary: 8G is 8 "
             f"GiB). Default: {MAX_MEMORY_ENV}, else no limit beyond the memory available")


def max_memory(args: argparse.Namespace) -> int | None:
    """Bytes of --max-memory or its environment variable (checked); None: no limit."""
    value, name = args.max_memory, "--max-memory"
    if value is None:
        value, name = os.environ.get(MAX_MEMORY_ENV), MAX_MEMORY_ENV
    if value is None or not value.strip():
        return None
    try:
        size = parse_size(value)
    except ValueError as exc:
        raise UserError(f"{name}: {exc}") from None
    if size <= 0:
        raise UserError(f"{name}: must be more than 0 bytes, got {quoted(value, 40)}")
    return size


def add_local_size(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--local-size", metavar="N|driver", default=str(LOCAL_SIZE),
        help=f"work-group size of every kernel launch (default {LOCAL_SIZE}, measured best on "
             "PoCL; see the performance page's 'Work-group size'), or 'driver' for the "
             "driver's choice")


def local_size(args: argparse.Namespace) -> int | None:
    """--local-size as an int, or None for the driver's choice (the device checks the range)."""
    text = str(args.local_size).strip().lower()
    if text == "driver":
        return None
    try:
        return int(text)
    except ValueError:
        raise UserError(f"--local-size: a number of work-items or 'driver', got "
                        f"{quoted(args.local_size, 40)}") from None


def add_device(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--device", metavar="SPEC",
        help="OpenCL device: P:D indices as 'pycl-render devices' lists them, P (device 0 of "
             "platform P), or a case-insensitive substring of 'platform / device'. Default: "
             "PYOPENCL_CTX, else the first GPU that can render, else of several CPU devices the "
             "one that renders a calibration scene fastest (measured once, remembered in "
             "~/.cache/pycl-render/fastest-device.json)")


def add_overrides(parser: argparse.ArgumentParser) -> None:
    """The options that override a scene's [render] settings."""
    group = parser.add_argument_group("scene overrides (replace the scene's [render] values)")
    group.add_argument("--precision", choices=PRECISIONS,
                       help="render.precision: fp32, or fp64 (needs a device with cl_khr_fp64)")
    group.add_argument("--fast-math", action="store_true", default=None,
                       help="render.fast_math = true: build with -cl-fast-relaxed-math")
    add_size(group)
    group.add_argument("--samples", type=int, metavar="N",
                       help=f"render.samples: rays per pixel, a perfect square up to {MAX_SAMPLES}")
    group.add_argument("--triangle-test", choices=TRIANGLE_TESTS,
                       help="render.triangle_test: watertight (Woop et al. 2013: no ray slips "
                            "between triangles sharing an edge) or moller (Moller-Trumbore)")
    group.add_argument("--kernels", choices=KERNEL_PATHS,
                       help="render.kernels: packets (PR_LANES rays per work-item, the default "
                            "on CPUs) or rays (one ray per work-item, the default on GPUs)")
    group.add_argument("--ray-bvh", choices=RAY_BVHS,
                       help="render.ray_bvh: the rays path's tree, binary (the default: no "
                            "stack) or wide8 (8-wide nodes, boxes quantised to bytes)")
    group.add_argument("--model", choices=MODELS,
                       help="render.model: phong (R.V)^n or blinn (N.H)^n specular")
    group.add_argument("--no-shadows", action="store_true",
                       help="render.shadows = false: no shadow rays, nothing blocks any light")


def add_size(parser) -> None:
    """--width and --height (render.width, render.height)."""
    parser.add_argument("--width", type=int, metavar="W",
                        help=f"render.width, 1..{MAX_SIZE} pixels")
    parser.add_argument("--height", type=int, metavar="H",
                        help=f"render.height, 1..{MAX_SIZE} pixels")


def size_overrides(args: argparse.Namespace) -> dict:
    """The [render] width and height that --width and --height ask for (checked)."""
    changes = {}
    for name in ("width", "height"):
        value = getattr(args, name)
        if value is not None:
            if not 1 <= value <= MAX_SIZE:
                raise UserError(f"--{name}: must be in [1, {MAX_SIZE}], got {value}")
            changes[name] = value
    return changes


def sample_count(n: int, of_list: bool = False) -> int:
    """`n` as a --samples value, or one of a list of them (checked: a
    perfect square up to MAX_SAMPLES)."""
    if not 1 <= n <= MAX_SAMPLES or math.isqrt(n) ** 2 != n:
        each = "each " if of_list else ""
        raise UserError(f"--samples: {each}must be a perfect square in [1, {MAX_SAMPLES}], "
                        f"got {n}")
    return n


def overrides(args: argparse.Namespace) -> dict:
    """The [render] changes the override options ask for (checked)."""
    changes = size_overrides(args)
    if args.samples is not None:
        changes["samples"] = sample_count(args.samples)
    if args.precision:
        changes["precision"] = args.precision
    if args.fast_math:
        changes["fast_math"] = True
    if args.triangle_test:
        changes["triangle_test"] = args.triangle_test
    if args.model:
        changes["model"] = args.model
    if args.kernels:
        changes["kernels"] = args.kernels
    if args.ray_bvh:
        changes["ray_bvh"] = args.ray_bvh
    if args.no_shadows:
        changes["shadows"] = False
    return changes


def output_file(value: str | None, option: str = "the output file") -> Path | None:
    """The path of the output file option `option` (None when not given),
    checked as the images' paths are, before anything runs: its directory
    exists, nothing but a regular file is there, the file system takes its
    name."""
    if value is None:
        return None
    if not value.strip() or value.endswith(("/", os.sep)):
        raise UserError(f"{option}: needs a file name, got {quoted(value)}")
    path = Path(value)
    why = name_too_long(path)  # first: a stat of such a name fails
    if why:
        raise UserError(f"{display(value, 80)}: {why}")
    if not path.parent.is_dir():
        raise UserError(f"{path}: directory {path.parent} does not exist")
    if path.is_dir():
        raise UserError(f"{path}: is a directory; {option} needs a file name")
    return check_output_file(path)


def error_text(exc: Exception, verbose: bool) -> str:
    """An error as the CLI prints it: its one line, and with --verbose its
    detail (a compiler's log, the build's options) after it."""
    detail = getattr(exc, "detail", "") if verbose else ""
    # Escaped: a message may hold a path from a folder the user did not name.
    return f"pycl-render: {printable(exc)}" + (f"\n{detail.rstrip()}" if detail else "")
