"""What a batch on the command line needs around the job loop: the scene
inputs (files, folders, globs), frame ranges, the progress bar, the summary,
and Ctrl-C that stops between bands and a second one that kills.
"""

from __future__ import annotations

import contextlib
import glob
import signal
import sys
import threading
from collections.abc import Iterable, Iterator
from pathlib import Path

from .errors import UserError
from .files import quoted

SCENE_SUFFIXES = (".toml", ".json")
MAX_FRAME = 10 ** 7  # far beyond any animation (scene.MAX_FRAMES), bounds a range's size


def expand_inputs(items: Iterable[str]) -> tuple[list[Path], list[tuple[str, str]]]:
    """The scene files that `items` name, in order, each once: a file as
    given; a folder's .toml and .json files directly inside it, sorted; a
    glob pattern's matches, sorted. Returns (paths, [(item, why)] for the
    items that name nothing)."""
    paths: dict[Path, None] = {}
    nothing = []
    for item in items:
        path = Path(item)
        if path.is_dir():
            found = sorted(p for p in path.iterdir()
                           if p.suffix.lower() in SCENE_SUFFIXES and p.is_file())
            if not found:
                nothing.append((item, "a folder without .toml or .json scenes"))
        elif glob.has_magic(item) and not path.exists():
            found = sorted(Path(p) for p in glob.glob(item, recursive=True)
                           if Path(p).suffix.lower() in SCENE_SUFFIXES and Path(p).is_file())
            if not found:
                nothing.append((item, "matches no .toml or .json file"))
        else:
            found = [path]  # load_scene says what is wrong with it, if anything
        paths.update(dict.fromkeys(found))
    return list(paths), nothing


def parse_frames(text: str) -> frozenset[int]:
    """`1-10,20,30-40` as the set of frame numbers (1-based, inclusive)."""
    frames: set[int] = set()
    for part in text.split(","):
        part = part.strip()
        first, dash, last = part.partition("-")
        try:
            lo = int(first)
            hi = int(last) if dash else lo
        except ValueError:
            raise UserError(f"--frames: {quoted(part, 40)} is not a frame or a range like 1-10 "
                            f"(frames are numbered from 1)") from None
        if not 1 <= lo <= hi <= MAX_FRAME:
            raise UserError(f"--frames: {quoted(part, 40)} must be a frame or a range a-b with "
                            f"1 <= a <= b <= {MAX_FRAME}")
        frames.update(range(lo, hi + 1))
    return frozenset(frames)


class Progress:
    """A bar of frames done with an ETA on stderr, only when stderr is a
    terminal (tqdm), and the per-output lines on stdout, which the bar
    stays clear of."""

    def __init__(self, total: int, enabled: bool | None = None):
        if enabled is None:
            enabled = sys.stderr.isatty()
        self.bar = None
        if enabled and total > 0:
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="frame", file=sys.stderr, dynamic_ncols=True,
                            leave=False)

    def line(self, text: str, stream=None) -> None:
        stream = stream or sys.stdout
        if self.bar is not None:
            self.bar.write(text, file=stream)
        else:
            print(text, file=stream, flush=True)

    def advance(self) -> None:
        if self.bar is not None:
            self.bar.update(1)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


@contextlib.contextmanager
def second_interrupt_kills() -> Iterator[None]:
    """The first Ctrl-C raises KeyboardInterrupt as usual (the render stops
    at the end of its band, and the file being written is removed); from
    then on, a second one kills the process at once."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.getsignal(signal.SIGINT)

    def first(signum, frame):
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        raise KeyboardInterrupt

    if previous is signal.default_int_handler:  # not where the caller chose otherwise
        signal.signal(signal.SIGINT, first)
    try:
        yield
    finally:
        if signal.getsignal(signal.SIGINT) in (first, signal.SIG_DFL) and \
                previous is signal.default_int_handler:
            signal.signal(signal.SIGINT, previous)


def summary(rendered: int, skipped: int, failed: int) -> str:
    parts = [f"{rendered} rendered"]
    if skipped:
        parts.append(f"{skipped} skipped (already there)")
    parts.append(f"{failed} failed")
    return ", ".join(parts)

