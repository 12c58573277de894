"""`pycl-render validate`: check scene files without rendering."""

from __future__ import annotations

import argparse
import sys

from ..errors import SceneError
from ..scene import check_extent, load_scene
from . import options


def add_parser(sub) -> None:
    p = sub.add_parser("validate", help="check scene files",
                       description="Load and check each scene (and its meshes); print "
                                   "'<file>: ok' on stdout or the error on stderr. Exit status "
                                   "2 if any is invalid.")
    p.add_argument("scenes", nargs="+", metavar="SCENE", help=".toml or .json scene files")
    options.add_allow_path(p)


def run(args: argparse.Namespace) -> int:
    status = 0
    policy = options.read_policy(args)
    for name in args.scenes:
        try:
            scene = load_scene(name, policy)
            check_extent(scene)  # in the file's own precision
        except SceneError as exc:
            print(exc, file=sys.stderr)
            status = 2
            continue
        for warning in scene.warnings:
            print(f"warning: {warning}", file=sys.stderr)
        print(f"{name}: ok")
    return status
