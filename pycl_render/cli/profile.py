"""`pycl-render profile`: per-launch kernel times, transfers, builds and the
host's share, per scene and device (tools/profile.py)."""

from __future__ import annotations

import argparse
import json
import sys

from ..errors import UserError
from ..output.atomic import atomic_write
from ..scene.load import load_with_overrides
from . import options


def add_parser(sub) -> None:
    p = sub.add_parser(
        "profile", help="where a render's time goes: kernels, copies, builds, host",
        description="Profile frame 1 of each scene on each --device: every kernel (global and "
                    "local size, launches per render, median/min/max event time over --repeat "
                    "renders), the copies each way (bytes, time, GB/s), the program build cold "
                    "(a fresh process with empty caches) and warm, the BVH build, the wall time "
                    "of one render and the share of it the device operations cover.")
    p.add_argument("scenes", nargs="+", metavar="SCENE", help=".toml or .json scene files")
    p.add_argument("--device", action="append", metavar="SPEC",
                   help="an OpenCL device (as for render); repeat it to profile each side by "
                        "side. Default: the default device")
    p.add_argument("--repeat", type=int, default=10, metavar="N",
                   help="timed renders per scene and device, after one warm-up (default 10)")
    p.add_argument("--json", metavar="PATH",
                   help="write a JSON list, one object per scene and device (its keys: "
                        "docs/guide/profiling.md)")
    p.add_argument("--trace", metavar="PATH.json",
                   help="write one render's timeline in the Trace Event Format (Perfetto, "
                        "chrome://tracing): a host track and a device track")
    p.add_argument("--counters", action="store_true",
                   help="also render once with a counting build and report, per ray kind, "
                        "the BVH nodes visited, boxes, triangles and spheres tested per ray "
                        "(mean and 99th percentile); the timed renders do not count")
    p.add_argument("--no-cold", action="store_true",
                   help="skip the cold build (a fresh process compiling from empty caches)")
    options.add_local_size(p)
    options.add_allow_path(p)
    options.add_overrides(p)


def run(args: argparse.Namespace) -> int:
    from ..opencl.renderer import Renderer
    from ..tools.profile import format_profile, format_side_by_side, profile_scene, write_trace

    if args.repeat < 1:
        raise UserError(f"--repeat: must be >= 1, got {args.repeat}")
    changes = options.overrides(args)
    json_path = options.output_file(args.json)
    trace_path = options.output_file(args.trace)
    if trace_path and json_path and trace_path.resolve() == json_path.resolve():
        raise UserError(f"{trace_path}: --json and --trace name the same file")
    policy = options.read_policy(args)
    for name in args.scenes:  # every scene is checked before any is profiled
        load_with_overrides(name, changes, policy)
    local = options.local_size(args)
    renderers = [Renderer(spec, local_size=local) for spec in (args.device or [None])]
    tty = sys.stderr.isatty()
    results, trace = [], None
    for name in args.scenes:
        of_scene = []
        for renderer in renderers:
            def progress(message: str, where=f"{name} on {renderer.label}") -> None:
                if tty:
                    print(f"\r\033[K  {where}: {message}", end="", file=sys.stderr, flush=True)

            result = profile_scene(renderer, name, args.repeat, changes, policy,
                                   cold=not args.no_cold, counters=args.counters,
                                   progress=progress)
            if tty:
                print("\r\033[K", end="", file=sys.stderr, flush=True)
            trace = trace if trace is not None else result.trace  # the first scene's first device
            print("\n".join(format_profile(result)), flush=True)
            results.append(result)
            of_scene.append(result)
        if len(of_scene) > 1:
            print("\n".join(format_side_by_side(of_scene)), flush=True)
    if json_path:
        text = json.dumps([r.to_json() for r in results], indent=2) + "\n"
        atomic_write(json_path, lambda f: f.write(text.encode()))
    if trace_path:
        write_trace(trace_path, trace)
    return 0
