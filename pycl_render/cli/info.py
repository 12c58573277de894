"""`pycl-render info`: a scene's objects, bounds, counts, materials, memory
and compiled features, without rendering (tools/info.py)."""

from __future__ import annotations

import argparse
import json
import sys

from ..text import printable
from . import options
from .scene_list import each_scene


def add_parser(sub) -> None:
    p = sub.add_parser(
        "info", help="what a scene holds: bounds, counts, materials, memory, features",
        description="Print, per object and in total, the bounds, the triangle and vertex "
                    "counts, the materials (per face for meshes), the device and host memory "
                    "a render will take, and the features its program compiles. Nothing is "
                    "rendered and no device is needed. Every scene is reported: a broken one "
                    "gets its error on stderr, and the exit status is 2 if any was.")
    p.add_argument("scenes", nargs="+", metavar="SCENE",
                   help=".toml or .json scene files, folders of them, or glob patterns")
    p.add_argument("--json", action="store_true", help="print a JSON list instead")
    options.add_allow_path(p)


def run(args: argparse.Namespace) -> int:
    from ..tools.info import format_info, scene_info

    infos, status = [], 0
    for _, scene in each_scene(args):
        if scene is None:
            status = 2
            continue
        info = scene_info(scene)
        if args.json:
            infos.append(info)
            continue
        for warning in scene.warnings:
            print(f"warning: {printable(warning)}", file=sys.stderr)
        print("\n".join(format_info(info)))
    if args.json:
        print(json.dumps(infos, indent=2))
    return status
