"""The `pycl-render` command: one module per subcommand, each with
`add_parser(subparsers)` and `run(args) -> exit status`."""

from __future__ import annotations

import argparse
import sys

from ..errors import BuildError, SceneError, UserError
from . import bench, devices, render, validate

COMMANDS = {"render": render, "validate": validate, "devices": devices, "bench": bench}


def parser() -> argparse.ArgumentParser:
    top = argparse.ArgumentParser(prog="pycl-render",
                                  description="Render Phong-shaded scenes with OpenCL.")
    sub = top.add_subparsers(dest="command", required=True)
    for module in COMMANDS.values():
        module.add_parser(sub)
    return top


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        return COMMANDS[args.command].run(args)
    except (SceneError, UserError) as exc:
        print(f"pycl-render: {exc}", file=sys.stderr)
        return 2
    except BuildError as exc:  # not the user's doing: the device's compiler refused the kernels
        print(f"pycl-render: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


__all__ = ["main", "parser"]
