"""The image formats, each listed once: its suffix, its encoder, what it
can hold, and how a whole file of it is recognised. Every other place asks
this registry (`image_format`, SUFFIXES), never a suffix of its own."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from . import exr, npy, pfm, png


class Encoder(Protocol):
    """What ImageWriter asks of a format: rows as they come, top to bottom."""

    def __init__(self, f, width: int, height: int, gamma: float | str, half: bool, *,
                 passes: tuple[str, ...] = (), camera: str | None = None): ...

    def rows(self, y: int, linear: np.ndarray,
             passes_band: dict[str, np.ndarray] | None = None) -> None: ...

    def finish(self) -> None: ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class ImageFormat:
    suffix: str                # with its dot, lower case
    encoder: type[Encoder]
    # (open file, its size, width, height) -> whether it holds a whole image
    # of that size, reading headers only (for --skip-existing)
    complete: Callable[..., bool]
    passes: bool = False       # whether it goes with passes at all
    # (path, pass names) -> whether the file's own channels hold them; None
    # for a format whose passes go beside it (a .npy file each)
    pass_channels: Callable[[Path, tuple[str, ...]], bool] | None = None
    half: bool = False         # whether it can store 16-bit half floats (--exr-half)
    library: Callable[[Path], object] | None = None  # imports what it needs, or UserError


FORMATS: dict[str, ImageFormat] = {f.suffix: f for f in (
    ImageFormat(".png", png.PngEncoder, png.complete_png, passes=True),
    ImageFormat(".npy", npy.NpyEncoder, npy.complete_npy, passes=True),
    ImageFormat(".pfm", pfm.PfmEncoder, pfm.complete_pfm),
    ImageFormat(".exr", exr.ExrEncoder, exr.complete_exr, passes=True,
                pass_channels=exr.has_pass_channels, half=True, library=exr.openexr),
)}
SUFFIXES = tuple(FORMATS)  # ".png", ".npy", ".pfm", ".exr"
DEFAULT_SUFFIX = ".png"  # of the images written into a folder without --format
PASS_SUFFIXES = tuple(s for s, f in FORMATS.items() if f.passes)
HALF_SUFFIXES = tuple(s for s, f in FORMATS.items() if f.half)


def image_format(path: str | Path) -> ImageFormat:
    """The format the suffix of `path` names (any case); ValueError if none."""
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        raise ValueError(f"unsupported image format {suffix!r}")
    return FORMATS[suffix]


def require_format(path: str | Path) -> None:
    """UserError if the format of `path` needs a library that is not
    installed (an EXR without OpenEXR's bindings): said before a run
    renders anything."""
    fmt = FORMATS.get(Path(path).suffix.lower())
    if fmt is not None and fmt.library is not None:
        fmt.library(Path(path))
