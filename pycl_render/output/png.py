"""PNG: 8-bit RGB, sRGB-encoded (an sRGB chunk) or power-law encoded,
deflated band by band as rows arrive."""

from __future__ import annotations

import struct
import zlib

import numpy as np

from .encode import SRGB, encode_8bit

# A PNG's deflate stream is cut into IDAT chunks of this many bytes (the
# last one shorter), whatever bands the rows came in: the same image gives
# the same bytes from a local render and a cluster's.
IDAT_BYTES = 1 << 16
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
PNG_IEND = struct.pack(">I", 0) + b"IEND" + struct.pack(">I", zlib.crc32(b"IEND"))


class PngEncoder:
    """8-bit RGB PNG, deflated as rows arrive. Every row uses the Up filter
    (the byte above subtracted), which rendered images compress well with
    and which costs one vectorised subtraction. An sRGB-encoded image says
    so (an sRGB chunk); a power-law one carries no colour chunk."""

    def __init__(self, f, width: int, height: int, gamma: float | str, half: bool, *,
                 passes: tuple[str, ...] = (), camera: str | None = None):
        self.f, self.gamma = f, gamma
        self.above = np.zeros((width, 3), np.uint8)  # the row before the first is zeros
        self.deflate = zlib.compressobj(6)
        self.pending = b""  # deflated bytes not yet in an IDAT chunk (< IDAT_BYTES)
        f.write(PNG_SIGNATURE)
        self._chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))
        if gamma == SRGB:
            self._chunk(b"sRGB", b"\x00")  # rendering intent: perceptual

    def _chunk(self, kind: bytes, data: bytes) -> None:
        self.f.write(struct.pack(">I", len(data)) + kind + data +
                     struct.pack(">I", zlib.crc32(data, zlib.crc32(kind))))

    def rows(self, y: int, linear: np.ndarray, passes_band: dict | None = None) -> None:
        pixels = encode_8bit(linear, self.gamma)
        above = np.concatenate([self.above[None], pixels[:-1]])
        lines = np.empty((len(pixels), 1 + pixels[0].size), np.uint8)
        lines[:, 0] = 2  # filter type Up
        lines[:, 1:] = (pixels - above).reshape(len(pixels), -1)  # modulo 256, as PNG wants
        self.above = pixels[-1]
        self._idat(self.deflate.compress(lines.tobytes()))

    def _idat(self, data: bytes, last: bool = False) -> None:
        data = self.pending + data
        whole = len(data) if last else len(data) - len(data) % IDAT_BYTES
        for start in range(0, whole, IDAT_BYTES):
            self._chunk(b"IDAT", data[start:start + IDAT_BYTES])
        self.pending = data[whole:]

    def finish(self) -> None:
        self._idat(self.deflate.flush(), last=True)
        self._chunk(b"IEND", b"")

    def close(self) -> None:
        pass


def complete_png(f, size: int, width: int, height: int) -> bool:
    """The signature, IHDR's size and the IEND chunk at the end."""
    head = f.read(24)  # the signature, then IHDR's length, type, width and height
    if len(head) < 24 or head[:8] != PNG_SIGNATURE or head[12:16] != b"IHDR":
        return False
    f.seek(max(size - len(PNG_IEND), 0))
    return struct.unpack(">II", head[16:24]) == (width, height) and f.read() == PNG_IEND
