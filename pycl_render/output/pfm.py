"""PFM: one linear colour image, float32, rows bottom to top (no passes:
nothing beside it)."""

from __future__ import annotations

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


def complete_pfm(f, size: int, width: int, height: int) -> bool:
    """The header's colour image and size, and the length."""
    parts = f.read(64).split(b"\n", 3)
    if len(parts) < 4 or parts[0] != b"PF":
        return False
    header = sum(len(part) + 1 for part in parts[:3])
    return ([int(x) for x in parts[1].split()] == [width, height] and float(parts[2]) != 0
            and size >= header + width * height * 12)
