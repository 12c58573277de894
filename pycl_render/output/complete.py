"""Whether an output is already there, whole (for --skip-existing): the
image as its format's registry entry recognises one, and every file
written with it. A stub, an empty file or a directory is not one; only
headers and lengths are read."""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path

from ..scene.passes import pass_shape
from .formats import image_format
from .npy import complete_array, pass_file_dtype
from .sidecars import camera_path, pass_path


def is_complete_image(path: str | Path, width: int, height: int) -> bool:
    """Whether `path` is a regular file holding a whole `width` x `height`
    image of the format its suffix names, as ImageWriter writes it (each
    format's check: formats.ImageFormat.complete)."""
    path = Path(path)
    fmt = image_format(path)  # ValueError for an unsupported one
    if fmt.library is not None:
        fmt.library(path)  # a missing library is the user's to fix, not a missing file
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):
            return False
        with open(path, "rb") as f:
            return fmt.complete(f, os.fstat(f.fileno()).st_size, width, height)
    except (OSError, ValueError, RuntimeError):  # unreadable, or a header that does not parse
        return False


def is_complete_output(path: str | Path, width: int, height: int,
                       passes: tuple[str, ...] = (), camera: bool = False) -> bool:
    """Whether the image `path` and every file ImageWriter writes with it
    for `passes` and `camera` are there and whole (is_complete_image; a
    pass file: its .npy header's shape and dtype and its length; passes in
    the image's own channels: those channels in its header; the camera's:
    a JSON object of that width and height)."""
    path = Path(path)
    if not is_complete_image(path, width, height):
        return False
    fmt = image_format(path)
    if fmt.pass_channels is not None:
        if passes and not fmt.pass_channels(path, passes):
            return False
    else:
        for name in passes:
            if not _complete_file(pass_path(path, name), _complete_pass(name, width, height)):
                return False
    return not camera or _complete_file(camera_path(path), _complete_camera(width, height))


def _complete_file(path: Path, check) -> bool:
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):
            return False
        with open(path, "rb") as f:
            return check(f, os.fstat(f.fileno()).st_size)
    except (OSError, ValueError):  # unreadable, or a header that does not parse
        return False


def _complete_pass(name: str, width: int, height: int):
    return complete_array(pass_shape(name, height, width), pass_file_dtype(name))


def _complete_camera(width: int, height: int):
    def check(f, size: int) -> bool:
        data = json.loads(f.read(size))
        return (isinstance(data, dict) and data.get("width") == width and
                data.get("height") == height)
    return check
