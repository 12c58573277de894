"""`pycl-render bench`: stage timings and ray throughput (tools/bench.py)."""

from __future__ import annotations

import argparse
import json

from ..errors import UserError
from ..output.atomic import atomic_write
from ..scene.load import load_with_overrides
from . import options


def add_parser(sub) -> None:
    p = sub.add_parser(
        "bench", help="time each stage and ray throughput",
        description="Render each scene once to warm up, then --repeat times; print the median "
                    "kernel time of each stage (OpenCL profiling events) and Mrays/s.")
    p.add_argument("scenes", nargs="+", metavar="SCENE", help=".toml or .json scene files")
    p.add_argument("--repeat", type=int, default=5, metavar="N",
                   help="timed renders per scene, after one warm-up (default 5)")
    p.add_argument("--json", metavar="PATH", help="write the results as JSON, one object per scene")
    options.add_device(p)
    options.add_local_size(p)
    options.add_allow_path(p)
    options.add_overrides(p)
    p.add_argument("--generic", action="store_true",
                   help="compile every feature in, not only what the scene uses (the baseline "
                        "of the specialisation gain)")
    p.add_argument("--compare-embree", action="store_true",
                   help="also trace the same primary rays (one per pixel centre) and the shadow "
                        "rays of their hits through the scene's triangles with Embree, 1 and 2 "
                        "threads (pip install '.[bench]')")
    p.add_argument("--compare-mitsuba", action="store_true",
                   help="also trace the same primary rays as one Mitsuba 3 packet, and time "
                        "whole frames of the scene's triangles and lights with Mitsuba's "
                        "direct integrator against ours (pip install '.[bench]'; Mitsuba's "
                        "LLVM backend needs LLVM >= 16)")


def run(args: argparse.Namespace) -> int:
    from ..opencl.renderer import Renderer
    from ..tools.bench import bench_scene, format_result

    if args.repeat < 1:
        raise UserError(f"--repeat: must be >= 1, got {args.repeat}")
    changes = options.overrides(args)
    json_path = options.output_file(args.json)
    policy = options.read_policy(args)
    for name in args.scenes:  # every scene is checked before any is timed
        load_with_overrides(name, changes, policy)
    renderer = Renderer(args.device, local_size=options.local_size(args))
    results = []
    for name in args.scenes:
        result = bench_scene(renderer, name, args.repeat, changes, args.compare_embree,
                             args.generic, policy, args.compare_mitsuba)
        print("\n".join(format_result(result)), flush=True)
        results.append(result)
    if json_path:
        text = json.dumps([r.to_json() for r in results], indent=2) + "\n"
        atomic_write(json_path, lambda f: f.write(text.encode()))
    return 0
