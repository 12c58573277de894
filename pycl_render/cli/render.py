"""`pycl-render render`: scenes to images, through the job loop (jobs.py)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..image import atomic_write
from ..jobs import plan_jobs, run_jobs
from . import options


def add_parser(sub) -> None:
    p = sub.add_parser(
        "render", help="render scenes to images",
        description="Render each scene (every frame of an animation). All scenes are loaded and "
                    "checked before anything renders; every file is written under a temporary "
                    "name and renamed, so a failed render leaves nothing behind.")
    p.add_argument("scenes", nargs="+", metavar="SCENE", help=".toml or .json scene files")
    p.add_argument("-o", "--output", required=True, metavar="OUT",
                   help="one static scene: the image file, its extension the format (.png 8-bit "
                        "gamma-encoded; .npy, .pfm linear float32). Several scenes: a directory "
                        "(created if missing) receiving <scene stem>.png. An animated scene "
                        "writes <stem>_0001.png ... into a directory, or <OUT stem>_0001<ext> "
                        "... beside OUT when OUT is a file name")
    options.add_overrides(p)
    p.add_argument("--reference", action="store_true",
                   help="render with the NumPy float64 reference instead of OpenCL (slow)")
    options.add_device(p)
    options.add_allow_path(p)
    options.add_max_memory(p)
    p.add_argument("--timings", metavar="PATH",
                   help="write a JSON list, one object per scene (per frame of an animation): "
                        "scene, renderer, device, load_s, build_s, render_s, write_s[, frame]")


def _renderer_factory(args: argparse.Namespace):
    if args.reference:
        from ..reference import ReferenceRenderer

        return ReferenceRenderer
    from ..render import Renderer  # importing pyopencl is only needed here

    return lambda: Renderer(args.device)


def run(args: argparse.Namespace) -> int:
    changes = options.overrides(args)
    if args.reference:  # float64 NumPy: the scene is checked against fp64's range of scales
        changes["precision"] = "fp64"
    timings_path = options.output_file(args.timings)
    limit = options.max_memory(args)
    jobs = plan_jobs(args.scenes, Path(args.output), changes,
                     warn=lambda warning: print(f"warning: {warning}", file=sys.stderr),
                     policy=options.read_policy(args),
                     reserved={timings_path: "--timings"} if timings_path else None)
    results = run_jobs(jobs, _renderer_factory(args), max_memory=limit)
    for result in results:
        if not result.ok:
            raise result.error
    if timings_path:
        text = json.dumps([r.timings for r in results], indent=2) + "\n"
        atomic_write(timings_path, lambda f: f.write(text.encode()))
    return 0
