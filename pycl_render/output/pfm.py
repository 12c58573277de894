"""PFM: one linear colour image, float32, rows bottom to top (no passes:
nothing beside it)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


class PfmEncoder:
    """PFM: rows bottom to top, so each band goes to its place from the end."""

    def __init__(self, f, width: int, height: int, gamma: float | str, half: bool, *,
                 passes: tuple[str, ...] = (), camera: str | None = None):
        self.f, self.height, self.row_bytes = f, height, width * 12
        header = f"PF\n{width} {height}\n-1.0\n".encode("ascii")  # -1.0: little-endian
        f.write(header)
        self.start = len(header)

    def rows(self, y: int, linear: np.ndarray, passes_band: dict | None = None) -> None:
        self.f.seek(self.start + (self.height - y - len(linear)) * self.row_bytes)
        self.f.write(np.ascontiguousarray(linear[::-1], "<f4").tobytes())

    def finish(self) -> None:
        pass

    def close(self) -> None:
        pass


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


def complete_pfm(f, size: int, width: int, height: int) -> bool:
    """The header's colour image and size, and the length."""
    parts = f.read(64).split(b"\n", 3)
    if len(parts) < 4 or parts[0] != b"PF":
        return False
    header = sum(len(part) + 1 for part in parts[:3])
    return ([int(x) for x in parts[1].split()] == [width, height] and float(parts[2]) != 0
            and size >= header + width * height * 12)
