"""The `pycl-render` command: one module per subcommand, each with
`add_parser(subparsers)` and `run(args) -> exit status`."""

from __future__ import annotations

import argparse
import importlib.metadata
import os
import signal
import sys
import threading
import warnings

from ..errors import BuildError, DeviceError, DeviceWarning, OutputError, SceneError, UserError
from ..jobs.batch import STOP_SIGNALS, discard, raise_interrupted, write_line
from . import bench, devices, info, profile, render, tradeoff, validate
from .options import error_text

VERBOSE_ENV = "PYCL_RENDER_VERBOSE"
COMMANDS = {"render": render, "validate": validate, "devices": devices, "bench": bench,
            "tradeoff": tradeoff, "profile": profile, "info": info}
# The guide page of each command, in docs/ (the site's source); every
# option of every command is on docs/reference/cli.md.
GUIDE = {"render": "guide/rendering.md", "validate": "guide/rendering.md",
         "info": "guide/rendering.md", "devices": "guide/devices.md",
         "bench": "guide/profiling.md", "tradeoff": "guide/tradeoff.md",
         "profile": "guide/profiling.md"}


def version() -> str:
    """The installed distribution's version (pycl_render.__version__ when built)."""
    try:
        return importlib.metadata.version("pycl-render")
    except importlib.metadata.PackageNotFoundError:  # run from a checkout, not installed
        return "unknown (not installed)"


def parser() -> argparse.ArgumentParser:
    top = argparse.ArgumentParser(prog="pycl-render",
                                  description="Render Phong-shaded scenes with OpenCL.",
                                  epilog="Documentation: docs/index.md in the source tree "
                                         "(a Sphinx site: python -m sphinx docs SITE).")
    top.add_argument("--version", action="version", version=f"%(prog)s {version()}")
    sub = top.add_subparsers(dest="command", required=True)
    for module in COMMANDS.values():
        module.add_parser(sub)
    for name, command in sub.choices.items():
        command.add_argument(
            "--verbose", action="store_true",
            help=f"after an error's line, the rest: a compiler's log and the options of the "
                 f"build ({VERBOSE_ENV}=1 does the same)")
        command.epilog = (f"Guide: docs/{GUIDE[name]}; every option: docs/reference/cli.md "
                          "(the documentation site's sources).")
    return top


def _report(exc: Exception, verbose: bool) -> None:
    print(error_text(exc, verbose), file=sys.stderr)


def _stop_on_signals() -> dict:
    """SIGTERM and SIGHUP unwind like Ctrl-C (temporary files are removed on
    the way out); only in the main thread, and not where the caller chose
    to ignore them (`nohup`). Returns the handlers replaced."""
    replaced = {}
    if threading.current_thread() is not threading.main_thread():
        return replaced
    for signum in STOP_SIGNALS:
        if signum != signal.SIGINT and signal.getsignal(signum) is signal.SIG_DFL:
            replaced[signum] = signal.signal(signum, raise_interrupted)
    return replaced


_python_show_warning = warnings.showwarning


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """A DeviceWarning as the CLI's other warnings are, one line; others as Python shows them."""
    if issubclass(category, DeviceWarning):
        write_line(f"warning: {message}", sys.stderr)
    else:
        _python_show_warning(message, category, filename, lineno, file, line)


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    replaced = _stop_on_signals()
    args.verbose = args.verbose or os.environ.get(VERBOSE_ENV, "").strip() not in ("", "0")
    try:
        with warnings.catch_warnings():
            # NumPy's RuntimeWarnings (overflow, invalid value) name a line of
            # our code, not the user's input: every input they could come from
            # is checked and said in one line, and images are checked finite
            # before they are written. They are for the tests, not a terminal.
            warnings.simplefilter("ignore", RuntimeWarning)
            warnings.showwarning = _show_warning
            return COMMANDS[args.command].run(args)
    except (SceneError, UserError) as exc:
        _report(exc, args.verbose)
        return 2
    except (BuildError, DeviceError, OutputError) as exc:  # the device, or the disk: not the input
        _report(exc, args.verbose)
        return 1
    except KeyboardInterrupt as exc:
        return 128 + getattr(exc, "signum", signal.SIGINT)
    except BrokenPipeError:  # `pycl-render devices | head -1`: the reader has what it wanted
        discard(sys.stdout)
        return 1
    finally:
        for signum, handler in replaced.items():
            signal.signal(signum, handler)


__all__ = ["main", "parser"]
