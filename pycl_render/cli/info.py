"""`pycl-render info`: a scene's objects, bounds, counts, materials, memory
and compiled features, without rendering (info.py)."""

from __future__ import annotations

import argparse
import json
import sys

from ..scene import load_scene
from . import options


def add_parser(sub) -> None:
    p = sub.add_parser(
        "info", help="what a scene holds: bounds, counts, materials, memory, features",
        description="Print, per object and in total, the bounds, the triangle and vertex "
                    "counts, the materials (per face for meshes), the device and host memory "
                    "a render will take, and the features its program compiles; a hint when "
                    "a mesh looks Z-up. Nothing is rendered and no device is needed.")
    p.add_argument("scenes", nargs="+", metavar="SCENE", help=".toml or .json scene files")
    p.add_argument("--json", action="store_true", help="print a JSON list instead")
    options.add_allow_path(p)


def run(args: argparse.Namespace) -> int:
    from ..info import format_info, scene_info

    policy = options.read_policy(args)
    scenes = [load_scene(name, policy) for name in args.scenes]  # all checked first
    infos = [scene_info(scene) for scene in scenes]
    if args.json:
        print(json.dumps(infos, indent=2))
        return 0
    for scene, info in zip(scenes, infos, strict=True):
        for warning in scene.warnings:
            print(f"warning: {warning}", file=sys.stderr)
        print("\n".join(format_info(info)))
    return 0
