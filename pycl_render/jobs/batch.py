"""What a batch on the command line needs around the job loop: the scene
inputs (files, folders, globs), frame ranges, the progress bars, the summary,
lines that survive a closed pipe, and Ctrl-C (SIGTERM, SIGHUP) that stops
between bands and a second one that kills.
"""

from __future__ import annotations

import contextlib
import glob
import os
import signal
import sys
import threading
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

from ..errors import UserError
from ..output.atomic import STOP_SIGNALS
from ..scene.load import SCENE_SUFFIXES
from ..text import printable, quoted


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


@dataclass(frozen=True)
class FrameRanges:
    """The frames --frames names, as ranges: clipped to an animation's
    length before they are expanded, so `1-10000000` costs no more than its
    animation's frames."""
    ranges: tuple[tuple[int, int], ...]  # (first, last), 1-based, inclusive, disjoint, sorted

    def of(self, count: int) -> list[int]:
        """The chosen frames of an animation of `count` frames, in order."""
        chosen: list[int] = []
        for first, last in self.ranges:
            chosen.extend(range(first, min(last, count) + 1))
        return chosen


def parse_frames(text: str) -> FrameRanges:
    """`1-10,20,30-40` (1-based, inclusive) as FrameRanges."""
    spans = []
    for part in text.split(","):
        part = part.strip()
        first, dash, last = part.partition("-")
        try:
            lo = int(first)
            hi = int(last) if dash else lo
        except ValueError:
            raise UserError(f"--frames: {quoted(part, 40)} is not a frame or a range like 1-10 "
                            f"(frames are numbered from 1)") from None
        if not 1 <= lo <= hi:
            raise UserError(f"--frames: {quoted(part, 40)} must be a frame or a range a-b with "
                            f"1 <= a <= b")
        spans.append((lo, hi))
    merged: list[tuple[int, int]] = []
    for lo, hi in sorted(spans):  # overlapping ranges once: no frame is listed twice
        if merged and lo <= merged[-1][1] + 1:
            merged[-1] = (merged[-1][0], max(hi, merged[-1][1]))
        else:
            merged.append((lo, hi))
    return FrameRanges(tuple(merged))


def write_line(text: str, stream=None) -> None:
    """Print one line to `stream` (stdout); when its reader has gone
    (`pycl-render render ... | head -1`), the rest goes to /dev/null and the
    batch goes on writing its files."""
    stream = stream or sys.stdout
    try:
        print(printable(text), file=stream, flush=True)
    except BrokenPipeError:
        discard(stream)


def discard(stream) -> None:
    """Point `stream`'s file descriptor at /dev/null (Python's advice for a
    broken pipe): neither later lines nor the flush at exit raise again."""
    with contextlib.suppress(OSError, ValueError, AttributeError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, stream.fileno())
        os.close(devnull)


# A frame is counted in pixels too (a 16384x16384 frame takes a minute) once
# it has taken this long: shorter ones show the frames' bar alone.
BAND_BAR_AFTER_S = 2.0


class Progress:
    """A bar of frames done with an ETA on stderr, only when stderr is a
    terminal (tqdm), and the per-output lines on stdout, which the bar
    stays clear of. A frame that takes more than BAND_BAR_AFTER_S gets a
    second bar, of its pixels done, band by band."""

    def __init__(self, total: int, enabled: bool | None = None,
                 band_after_s: float = BAND_BAR_AFTER_S):
        if enabled is None:
            enabled = sys.stderr.isatty()
        self.bar = self.pixels = None
        self.band_after_s = band_after_s
        self._frame = None  # the job the pixel bar counts
        if enabled and total > 0:
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="frame", file=sys.stderr, dynamic_ncols=True,
                            leave=False)

    def line(self, text: str, stream=None) -> None:
        stream = stream or sys.stdout
        if self.bar is not None:
            try:
                self.bar.write(printable(text), file=stream)
            except BrokenPipeError:
                discard(stream)
        else:
            write_line(text, stream)

    def band(self, job, pixels: int) -> None:
        """`pixels` more of `job`'s frame are done (0: it starts)."""
        if self.bar is None:
            return
        if self._frame is not job:
            from tqdm import tqdm

            self._close_pixels()
            settings = job.scene.render  # animation never changes the render settings
            self._frame = job
            self.pixels = tqdm(total=settings.width * settings.height, unit="px",
                               unit_scale=True, file=sys.stderr, dynamic_ncols=True,
                               leave=False, position=1, delay=self.band_after_s,
                               desc=job.output.name)
        if pixels:
            self.pixels.update(pixels)

    def _close_pixels(self) -> None:
        if self.pixels is not None:
            self.pixels.close()
            self.pixels = self._frame = None

    def advance(self) -> None:
        self._close_pixels()
        if self.bar is not None:
            self.bar.update(1)

    def close(self) -> None:
        self._close_pixels()
        if self.bar is not None:
            self.bar.close()
            self.bar = None


class Interrupted(KeyboardInterrupt):
    """SIGINT, SIGTERM or SIGHUP: the run stops as on Ctrl-C (the render at
    the end of its band, the file being written removed); `signum` says
    which, for the exit status (128 + signum)."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum




def raise_interrupted(signum, frame):
    """A signal handler: the signal as Interrupted."""
    raise Interrupted(signum)


@contextlib.contextmanager
def second_interrupt_kills() -> Iterator[None]:
    """The first Ctrl-C (or SIGTERM, SIGHUP) raises Interrupted, a
    KeyboardInterrupt (the render stops at the end of its band, and the
    file being written is removed); from then on, a second one kills the
    process at once. A signal the caller ignores or handles its own way is
    left alone."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    ours = (signal.default_int_handler, raise_interrupted, signal.SIG_DFL)
    previous = {signum: signal.getsignal(signum) for signum in STOP_SIGNALS}
    taken = [signum for signum, handler in previous.items() if handler in ours]

    def first(signum, frame):
        for each in taken:
            signal.signal(each, signal.SIG_DFL)
        raise Interrupted(signum)

    for signum in taken:
        signal.signal(signum, first)
    try:
        yield
    finally:
        for signum in taken:
            if signal.getsignal(signum) in (first, signal.SIG_DFL):
                signal.signal(signum, previous[signum])


def summary(rendered: int, skipped: int, failed: int) -> str:
    parts = [f"{rendered} rendered"]
    if skipped:
        parts.append(f"{skipped} skipped (already there)")
    parts.append(f"{failed} failed")
    return ", ".join(parts)

