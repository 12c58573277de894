"""Writing images: PNG (8-bit, gamma), .npy and .pfm (linear float32), atomically."""

from __future__ import annotations

import os
import secrets
from pathlib import Path

import imageio.v3 as iio
import numpy as np

from .errors import OutputError, UserError

FORMATS = (".png", ".npy", ".pfm")


def encode_8bit(image: np.ndarray, gamma: float) -> np.ndarray:
    """stored = floor(255 * clamp(c, 0, 1)^(1/gamma) + 0.5), as uint8."""
    clamped = np.clip(np.asarray(image, dtype=np.float64), 0.0, 1.0)
    return np.floor(255.0 * clamped ** (1.0 / gamma) + 0.5).astype(np.uint8)


def _pfm_bytes(image: np.ndarray) -> bytes:
    height, width, _ = image.shape
    header = f"PF\n{width} {height}\n-1.0\n".encode("ascii")
    # PFM rows run bottom to top; -1.0 says little-endian.
    return header + np.ascontiguousarray(image[::-1], dtype="<f4").tobytes()


def read_pfm(path: str | Path) -> np.ndarray:
    """Read a colour PFM file as `write_image` writes it (for tests and
    tools); ValueError names what is wrong with any other."""
    data = Path(path).read_bytes()
    parts = data.split(b"\n", 3)
    if len(parts) < 4 or parts[0] != b"PF":
        raise ValueError(f"{path}: not a colour PFM file (no 'PF' header)")
    try:
        width, height = (int(x) for x in parts[1].split())
        scale = float(parts[2])
    except ValueError:
        raise ValueError(f"{path}: bad PFM header (width, height, scale)") from None
    if width < 1 or height < 1 or scale == 0:
        raise ValueError(f"{path}: bad PFM header: {width}x{height}, scale {scale}")
    if len(parts[3]) < width * height * 12:
        raise ValueError(f"{path}: PFM pixel data too short for {width}x{height}")
    dtype = "<f4" if scale < 0 else ">f4"
    pixels = np.frombuffer(parts[3], dtype=dtype, count=width * height * 3)
    return pixels.reshape(height, width, 3)[::-1].astype(np.float32)


def write_image(path: str | Path, image: np.ndarray, gamma: float = 1.0) -> None:
    """Write the (H, W, 3) linear image to `path`; the suffix picks the format.

    The file appears complete or not at all (see `atomic_write`). An image
    with NaN or infinite pixels is never written (a PNG would show them as
    black or white without a word): UserError, which names the count.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    with np.errstate(over="ignore"):  # a float64 value beyond float32 becomes inf: caught below
        linear = np.asarray(image, dtype=np.float32)
    bad = int(np.count_nonzero(~np.isfinite(linear).all(axis=-1)))
    if bad:
        raise UserError(f"{path}: {bad} of {linear.shape[0] * linear.shape[1]} pixels are NaN or "
                        "infinite (values beyond what the precision holds?); nothing written")
    if suffix == ".png":
        payload = iio.imwrite("<bytes>", encode_8bit(linear, gamma), extension=".png")
    elif suffix == ".npy":
        payload = None
    elif suffix == ".pfm":
        payload = _pfm_bytes(linear)
    else:
        raise ValueError(f"unsupported image format {suffix!r}")
    if payload is None:
        atomic_write(path, lambda f: np.save(f, linear))
    else:
        atomic_write(path, lambda f: f.write(payload))


def atomic_write(path: Path, write) -> None:
    """Call write(binary file) on a temporary file beside `path`, then rename
    it over `path`: readers see the old file or the complete new one.

    The file gets the usual mode, 0666 less the umask, applied by the OS as it
    creates the file (reading the umask means setting it, which races
    between threads).
    """
    path = Path(path)
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0)
    for _ in range(16):
        tmp = path.parent / f".{path.name}.{secrets.token_hex(6)}.tmp"
        try:
            fd = os.open(tmp, flags, 0o666)
            break
        except FileExistsError:
            continue
        except OSError as exc:
            raise OutputError(f"{path}: cannot write: {exc.strerror or exc}") from None
    else:
        raise OutputError(f"{path}: cannot write: no free temporary name in {path.parent}")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
        os.replace(tmp, path)
    except OSError as exc:  # a full disk, a directory in the way, ...: nothing is left behind
        tmp.unlink(missing_ok=True)
        raise OutputError(f"{path}: cannot write: {exc.strerror or exc}") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
