"""`pycl-render validate`: check scene files without rendering."""

from __future__ import annotations

import argparse
import sys

from ..scene.extent import check_extent
from ..text import display, printable
from . import options
from .scene_list import each_scene


def add_parser(sub) -> None:
    p = sub.add_parser("validate", help="check scene files",
                       description="Load and check each scene (and its meshes); print "
                                   "'<file>: ok' on stdout or the error on stderr. Every scene "
                                   "is checked; the exit status is 2 if any is invalid.")
    p.add_argument("scenes", nargs="+", metavar="SCENE",
                   help=".toml or .json scene files, folders of them, or glob patterns")
    options.add_allow_path(p)


def run(args: argparse.Namespace) -> int:
    status = 0
    # check_extent in the file's own precision
    for name, scene in each_scene(args, check=check_extent):
        if scene is None:
            status = 2
            continue
        for warning in scene.warnings:
            print(f"warning: {printable(warning)}", file=sys.stderr)
        print(f"{display(str(name), 200)}: ok")
    return status
