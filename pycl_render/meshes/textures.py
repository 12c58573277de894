"""Textures (MTL maps, glTF textures): image files -> 8-bit texels, and
the sampling the kernels (kernels/shade.cl pr_sample_map) and the
reference share.

Sampling (docs/scene-format.md, "Textures"): texture coordinates wrap
(u - floor(u)); v runs up the image (OBJ's convention), texel centres at
half-integers; bilinear between the four nearest texels. Colour maps in
linear light: each texel is decoded from sRGB through one 256-entry
table (SRGB_TO_LINEAR) before the blend, the same table in every
renderer; data maps (and alpha) read byte / 255.

Files are read under the scene's ReadPolicy and decoded by Pillow (PNG,
JPEG and what else it reads; imageio's own reader for them). Loading a
scene reads only each file's header: its size is checked there, so that a
small file cannot claim a huge image, and counted in the memory estimate
(kernel/memory.py); the pixels are decoded when a render first needs them,
after that estimate has been checked. Pixel data that is truncated or
corrupt is then an error naming the file (a decoder would fill it in grey).
16-bit samples are rounded to 8 bits (Pillow alone would truncate 16-bit
colour); CMYK images are converted to RGB.
"""

from __future__ import annotations

import hashlib
import io
import zlib
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..errors import SceneError
from .arrays import srgb_to_linear

MAX_SIDE = 16384
MAX_TEXELS = 1 << 26  # per texture: 256 MiB of RGBA bytes at most
MAX_SCENE_TEXELS = 1 << 28  # in all of a scene's textures (1 GiB; offsets are int32 on the device)
# Host bytes per texel while one texture is decoded, beside its RGBA texels:
# Pillow's image (4 bytes a texel for RGB) and NumPy's copy of it; 16-bit
# colour decodes twice (high and low bytes) and combines them in uint32.
DECODE_BYTES_PER_TEXEL = {8: 12, 16: 40}
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


SRGB_TO_LINEAR = srgb_to_linear(np.arange(256) / 255.0)  # float64, the kernels' table too


class TextureError(ValueError):
    """A texture file that cannot be used (the message says why)."""


@dataclass(frozen=True, eq=False)
class Texture:
    """A texture: its texels, or its file's bytes, decoded on first use."""

    name: str              # the file, as the material library names it
    source: np.ndarray | bytes = field(repr=False)  # (H, W, 4) uint8 texels, or the file
    size: tuple[int, int] = (0, 0)  # (width, height): the header's, for a file
    sample_bits: int = 8   # of the file's samples (16 for 16-bit PNGs)
    where: str = ""        # the scene key that names the file, for a decoding error
    has_alpha: bool = False  # the file's image has an alpha channel (or a palette's)

    @cached_property
    def texels(self) -> np.ndarray:
        """(H, W, 4) uint8, sRGB, row 0 the image's top."""
        if isinstance(self.source, np.ndarray):
            return self.source
        try:
            texels = decode_texels(self.source)
        except TextureError as exc:
            raise SceneError(f"{self.where or self.name}: {exc}") from None
        if texels.shape[:2] != (self.height, self.width):  # as its header said
            raise SceneError(f"{self.where or self.name}: decoded to {texels.shape[1]}x"
                             f"{texels.shape[0]} texels, not its header's "
                             f"{self.width}x{self.height}")
        return texels

    @property
    def width(self) -> int:
        return self.source.shape[1] if isinstance(self.source, np.ndarray) else self.size[0]

    @property
    def height(self) -> int:
        return self.source.shape[0] if isinstance(self.source, np.ndarray) else self.size[1]

    @property
    def nbytes(self) -> int:
        """Of its RGBA texels, decoded or not."""
        return self.width * self.height * 4

    @property
    def decode_bytes(self) -> int:
        """Host bytes its decoding holds beside the texels (0 once decoded)."""
        if isinstance(self.source, np.ndarray) or "texels" in self.__dict__:
            return 0
        return self.width * self.height * DECODE_BYTES_PER_TEXEL[self.sample_bits]

    @cached_property
    def digest(self) -> bytes:
        """Of its content: the texels, or the file's bytes (which decode to them)."""
        content = self.source if isinstance(self.source, bytes) else \
            memoryview(np.ascontiguousarray(self.source)).cast("B")
        return hashlib.blake2b(content, digest_size=16).digest()

    def __repr__(self) -> str:  # short, with the content's digest, not the array's repr
        return f"Texture({self.name!r}, {self.width}x{self.height}, {self.digest.hex()})"


def decode(data: bytes, name: str, where: str = "") -> Texture:
    """The texture of an image file's bytes, its header checked (TextureError
    if unusable); its pixels are decoded when first used."""
    from PIL import Image

    try:
        with Image.open(io.BytesIO(data)) as image:
            width, height = image.size
            if not (0 < width <= MAX_SIDE and 0 < height <= MAX_SIDE) or \
                    width * height > MAX_TEXELS:
                raise TextureError(f"{width}x{height} texels: more than the limit "
                                   f"({MAX_SIDE} a side, {MAX_TEXELS:,} in all)")
            bits = 16 if _png_bit_depth(data) == 16 or image.mode.startswith("I;16") else 8
            alpha = "A" in image.mode or "transparency" in image.info
    except TextureError:
        raise
    except Image.DecompressionBombError:  # Pillow's own guard, past ours
        raise TextureError(f"more texels than the limit ({MAX_SIDE} a side, {MAX_TEXELS:,} in "
                           "all)") from None
    except Exception as exc:  # noqa: BLE001 - any decoder complaint: not an image we read
        raise TextureError(f"not an image Pillow reads ({type(exc).__name__})") from None
    return Texture(name, bytes(data), (width, height), bits, where, alpha)


def decode_texels(data: bytes) -> np.ndarray:
    """(H, W, 4) uint8 texels of an image file's first frame (TextureError
    for data that is truncated or corrupt)."""
    from PIL import Image

    try:
        _check_png_data(data)
        with Image.open(io.BytesIO(data)) as image:
            _check_jpeg_length(data, image)
            if _png_bit_depth(data) == 16 and _png_colour_type(data) in _PNG_16_RAWMODES:
                return to_rgba8(_png_16_colour(data))
            pixels = _pixels(image, _png_bit_depth(data) == 16)
    except TextureError:
        raise
    except Exception as exc:  # noqa: BLE001 - any decoder complaint: the data is bad
        raise TextureError(f"its pixel data is truncated or corrupt ({_reason(exc)})") from None
    return to_rgba8(pixels)


def _reason(exc: Exception) -> str:
    text = str(exc).split("(")[0].strip()
    return text[:60] if text else type(exc).__name__


def _pixels(image, png_16: bool) -> np.ndarray:
    """The decoded first frame as a NumPy array of what to_rgba8 reads."""
    mode = image.mode
    image.load()
    if mode in ("L", "LA", "RGB", "RGBA") or mode.startswith("I;16") or mode in ("I", "F"):
        pixels = np.asarray(image)
        if mode.startswith("I;16") or (mode == "I" and png_16):  # older Pillows: "I"
            pixels = pixels.astype(np.uint16)  # big- or little-endian: native
        return pixels
    if "A" in mode or "transparency" in image.info:  # a palette's transparency: its alpha
        return np.asarray(image.convert("RGBA"))
    return np.asarray(image.convert("RGB"))  # palette, 1-bit, CMYK, YCbCr, LAB, ...


# 16-bit colour PNGs: Pillow keeps only their high bytes. Its rawmodes of the
# same pixel size give the rest: on big-endian samples an unpacker for
# little-endian ones takes the low bytes; grey+alpha unpacked as plain RGBA
# is (L high, L low, A high, A low).
_PNG_16_RAWMODES = {2: ("RGB;16B", ("RGB;16B", "RGB;16L")),
                    6: ("RGBA;16B", ("RGBA;16B", "RGBA;16L")),
                    4: ("LA;16B", ("RGBA",))}


def _png_bit_depth(data: bytes) -> int:
    return data[24] if data.startswith(PNG_SIGNATURE) and len(data) > 25 else 0


def _png_colour_type(data: bytes) -> int:
    return data[25]


def _png_16_colour(data: bytes) -> np.ndarray:
    from PIL import Image

    default, rawmodes = _PNG_16_RAWMODES[_png_colour_type(data)]
    decoded = []
    for rawmode in rawmodes:
        with Image.open(io.BytesIO(data)) as image:
            if [t.args for t in image.tile] != [default]:
                raise TextureError(f"16-bit PNG layout {image.tile[0].args!r} not read")
            image.tile = [t._replace(args=rawmode) for t in image.tile]
            image.load()
            decoded.append(np.asarray(image).astype(np.uint16))
    if len(decoded) == 2:  # high and low bytes
        return (decoded[0] << 8) | decoded[1]
    both = decoded[0]  # L high, L low, A high, A low
    return (both[..., 0::2] << 8) | both[..., 1::2]


_PNG_CHANNELS = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}
# Adam7 passes: (x start, y start, x step, y step)
_ADAM7 = ((0, 0, 8, 8), (4, 0, 8, 8), (0, 4, 4, 8), (2, 0, 4, 4), (0, 2, 2, 4), (1, 0, 2, 2),
          (0, 1, 1, 2))


def _check_png_data(data: bytes) -> None:
    """A PNG's image data inflates to exactly the bytes its header's size
    needs (Pillow fills a short stream in black and says nothing); checked
    in pieces, so that it holds no more than a megabyte of output."""
    if not data.startswith(PNG_SIGNATURE) or len(data) < 33:
        return
    width, height = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    depth, colour, interlace = data[24], data[25], data[28]
    bits = depth * _PNG_CHANNELS.get(colour, 1)

    def row_bytes(w: int) -> int:
        return 1 + (w * bits + 7) // 8  # the filter byte, then the samples

    if interlace:
        passes = [(-(-(height - y0) // dy), -(-(width - x0) // dx))
                  for x0, y0, dx, dy in _ADAM7]
        expected = sum(h * row_bytes(w) for h, w in passes if h > 0 and w > 0)
    else:
        expected = height * row_bytes(width)
    inflater, produced = zlib.decompressobj(), 0
    for piece in _png_chunks(data, b"IDAT"):
        while piece and produced <= expected:
            produced += len(inflater.decompress(piece, 1 << 20))
            piece = inflater.unconsumed_tail
    if produced != expected or not inflater.eof:
        raise TextureError(f"its pixel data is truncated or corrupt ({produced:,} of "
                           f"{expected:,} bytes)")


def _png_chunks(data: bytes, wanted: bytes):
    """The data of each chunk of type `wanted`, up to IEND."""
    at = 8
    while at + 8 <= len(data):
        length = int.from_bytes(data[at:at + 4], "big")
        kind = data[at + 4:at + 8]
        if kind == b"IEND":
            return
        if kind == wanted:
            yield data[at + 8:at + 8 + length]
        at += 12 + length


_ARITHMETIC_SOF = {0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF}


def _check_jpeg_length(data: bytes, image) -> None:
    """A Huffman-coded JPEG spends at least a bit on each 8x8 block of its
    full-resolution component (its DC coefficient), so a file shorter than
    that is truncated (libjpeg fills the rest in grey, and Pillow says
    nothing). Arithmetic-coded ones can be shorter: not checked."""
    if image.format != "JPEG" or _jpeg_frame_marker(data) in _ARITHMETIC_SOF:
        return
    width, height = image.size
    blocks = -(-width // 8) * -(-height // 8)
    if len(data) * 8 < blocks:
        raise TextureError(f"its pixel data is truncated ({len(data):,} bytes cannot hold "
                           f"{width}x{height} texels)")


def _jpeg_frame_marker(data: bytes) -> int:
    """The SOFn marker of a JPEG (0 if not found)."""
    at = 2
    while at + 4 <= len(data) and data[at] == 0xFF:
        marker = data[at + 1]
        if marker == 0xFF:  # fill byte
            at += 1
            continue
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            return marker
        at += 2 + int.from_bytes(data[at + 2:at + 4], "big")
    return 0


def to_rgba8(pixels: np.ndarray) -> np.ndarray:
    """Any decoded image (grey, grey+alpha, RGB, RGBA; integers of any
    width, scaled by their type's range and rounded, or floats in [0, 1])
    -> (H, W, 4) uint8; alpha 255 where the image has none."""
    if pixels.ndim == 2:
        pixels = pixels[..., None]
    if pixels.ndim != 3 or pixels.shape[2] not in (1, 2, 3, 4):
        raise TextureError(f"unusable image shape {pixels.shape}")
    channels = pixels.shape[2]
    out = np.full(pixels.shape[:2] + (4,), 255, np.uint8)
    out[..., :3] = _to_bytes(pixels[..., :3] if channels >= 3 else pixels[..., :1])
    if channels in (2, 4):
        out[..., 3] = _to_bytes(pixels[..., -1])
    return out


def _to_bytes(samples: np.ndarray) -> np.ndarray:
    if samples.dtype == np.uint16:  # exact integer rounding, 4 bytes a sample
        return ((samples.astype(np.uint32) * 255 + 32767) // 65535).astype(np.uint8)
    if samples.dtype != np.uint8:
        top = float(np.iinfo(samples.dtype).max) if samples.dtype.kind in "iu" else 1.0
        return np.clip(np.rint(samples.astype(np.float64) / top * 255), 0, 255).astype(np.uint8)
    return samples


def sample(texture: Texture, uv: np.ndarray) -> np.ndarray:
    """(N, 3) float64 linear colours at (N, 2) texture coordinates."""
    return sample_map(texture, uv, colour=True)[:, :3]


def sample_map(texture: Texture, uv: np.ndarray, colour: bool) -> np.ndarray:
    """(N, 4) float64 texels at (N, 2) texture coordinates: the kernels'
    pr_sample_map in float64 (its texture transform applied by the
    caller). Colour maps are decoded from sRGB, data maps (and alpha) read
    byte / 255."""
    a, b, c, d, fx, fy = _texels_at(texture, uv, colour)
    top = a + fx * (b - a)
    bottom = c + fx * (d - c)
    return top + fy * (bottom - top)


def sample_gradient(texture: Texture, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, 4) and (N, 4): a data map's derivatives along u and v at (N, 2)
    texture coordinates, the bilinear blend's within the lookup's texel
    cell (the kernels' pr_map_gradient before the transform's chain rule)."""
    a, b, c, d, fx, fy = _texels_at(texture, uv, colour=False)
    along_x = (b - a) + fy * ((d - c) - (b - a))
    top, bottom = a + fx * (b - a), c + fx * (d - c)
    return texture.width * along_x, -texture.height * (bottom - top)


def _texels_at(texture: Texture, uv: np.ndarray, colour: bool):
    """The four texels around each lookup ((x0, y0), (x1, y0), (x0, y1),
    (x1, y1), each (N, 4)) and the lookups' fractions between them ((N, 1)
    each): the kernels' pr_texels_at in float64."""
    w, h = texture.width, texture.height
    with np.errstate(invalid="ignore"):  # inf - inf: pinned to 0 below, as the kernels do
        u = uv[:, 0] - np.floor(uv[:, 0])
        v = uv[:, 1] - np.floor(uv[:, 1])
    u = np.where(u > 0, np.where(u < 1, u, 1.0), 0.0)
    v = np.where(v > 0, np.where(v < 1, v, 1.0), 0.0)
    x = u * w - 0.5
    y = (1.0 - v) * h - 0.5
    fx0, fy0 = np.floor(x), np.floor(y)
    fx, fy = (x - fx0)[:, None], (y - fy0)[:, None]
    x0, y0 = fx0.astype(np.int64), fy0.astype(np.int64)
    x0 = np.where(x0 < 0, x0 + w, x0)
    y0 = np.where(y0 < 0, y0 + h, y0)
    x1 = np.where(x0 + 1 == w, 0, x0 + 1)
    y1 = np.where(y0 + 1 == h, 0, y0 + 1)

    def texel(yy, xx):
        raw = texture.texels[yy, xx]
        out = raw / 255.0
        if colour:
            out[:, :3] = SRGB_TO_LINEAR[raw[:, :3]]
        return out

    return texel(y0, x0), texel(y0, x1), texel(y1, x0), texel(y1, x1), fx, fy


def memory_bytes(textures) -> int:
    """Of the textures' RGBA texels, from their headers (nothing is decoded)."""
    return sum(t.nbytes for t in textures)


def decode_scratch_bytes(textures) -> int:
    """Host bytes the largest decoding holds at once (one texture at a time)."""
    return max((t.decode_bytes for t in textures), default=0)


__all__ = ["SRGB_TO_LINEAR", "Texture", "TextureError", "decode", "sample", "sample_gradient",
           "sample_map"]
