"""The `pycl-render` command: one module per subcommand, each with
`add_parser(subparsers)` and `run(args) -> exit status`."""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading

from ..errors import BuildError, DeviceError, OutputError, SceneError, UserError
from . import bench, devices, info, profile, render, tradeoff, validate
from .options import error_text

VERBOSE_ENV = "PYCL_RENDER_VERBOSE"
COMMANDS = {"render": render, "validate": validate, "devices": devices, "bench": bench,
            "tradeoff": tradeoff, "profile": profile, "info": info}


def parser() -> argparse.ArgumentParser:
    top = argparse.ArgumentParser(prog="pycl-render",
                                  description="Render Phong-shaded scenes with OpenCL.")
    sub = top.add_subparsers(dest="command", required=True)
    for module in COMMANDS.values():
        module.add_parser(sub)
    for command in sub.choices.values():
        command.add_argument(
            "--verbose", action="store_true",
            help=f"after an error's line, the rest: a compiler's log and the options of the "
                 f"build ({VERBOSE_ENV}=1 does the same)")
    return top


def _report(exc: Exception, verbose: bool) -> None:
    print(error_text(exc, verbose), file=sys.stderr)


def _terminated(signum, frame):
    # SIGTERM unwinds like Ctrl-C: temporary files are removed on the way out.
    raise SystemExit(128 + signum)


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    # Only in the main thread, and not where the caller chose to ignore SIGTERM.
    previous = None
    if threading.current_thread() is threading.main_thread() and \
            signal.getsignal(signal.SIGTERM) is not signal.SIG_IGN:
        previous = signal.signal(signal.SIGTERM, _terminated)
    args.verbose = args.verbose or os.environ.get(VERBOSE_ENV, "").strip() not in ("", "0")
    try:
        return COMMANDS[args.command].run(args)
    except (SceneError, UserError) as exc:
        _report(exc, args.verbose)
        return 2
    except (BuildError, DeviceError, OutputError) as exc:  # the device, or the disk: not the input
        _report(exc, args.verbose)
        return 1
    except KeyboardInterrupt:
        return 130
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


__all__ = ["main", "parser"]
