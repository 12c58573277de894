"""Diffuse textures (MTL `map_Kd`): image files -> 8-bit sRGB texels, and
the sampling the kernels (kernels/shade.cl pr_sample_texture) and the
reference share.

Sampling (docs/scene-format.md, "Textures"): texture coordinates wrap
(u - floor(u)); v runs up the image (OBJ's convention), texel centres at
half-integers; bilinear between the four nearest texels, in linear light:
each texel is decoded from sRGB through one 256-entry table (SRGB_TO_LINEAR)
before the blend, the same table in every renderer.

Files are read under the scene's ReadPolicy and decoded by imageio (PNG,
JPEG and what else it reads); their size is checked from the header before
any pixel is decoded, so that a small file cannot claim a huge image.
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

MAX_SIDE = 16384
MAX_TEXELS = 1 << 26  # per texture: 256 MiB of RGBA bytes at most
MAX_SCENE_TEXELS = 1 << 28  # in all of a scene's textures (1 GiB; offsets are int32 on the device)


def _srgb_to_linear(c: np.ndarray) -> np.ndarray:
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


SRGB_TO_LINEAR = _srgb_to_linear(np.arange(256) / 255.0)  # float64, the kernels' table too


class TextureError(ValueError):
    """A texture file that cannot be used (the message says why)."""


@dataclass(frozen=True, eq=False)
class Texture:
    name: str              # the file, as the material library names it
    texels: np.ndarray = field(repr=False)  # (H, W, 4) uint8, sRGB, row 0 the image's top

    @property
    def width(self) -> int:
        return self.texels.shape[1]

    @property
    def height(self) -> int:
        return self.texels.shape[0]

    @cached_property
    def digest(self) -> bytes:
        import hashlib

        return hashlib.blake2b(memoryview(np.ascontiguousarray(self.texels)).cast("B"),
                               digest_size=16).digest()

    def __repr__(self) -> str:  # short, with the content's digest, not the array's repr
        return f"Texture({self.name!r}, {self.width}x{self.height}, {self.digest.hex()})"


def decode(data: bytes, name: str) -> Texture:
    """The texture of an image file's bytes (TextureError if unusable)."""
    from PIL import Image  # imageio's PNG and JPEG reader

    try:
        with Image.open(io.BytesIO(data)) as image:
            width, height = image.size
            if not (0 < width <= MAX_SIDE and 0 < height <= MAX_SIDE) or \
                    width * height > MAX_TEXELS:
                raise TextureError(f"{width}x{height} texels: more than the limit "
                                   f"({MAX_SIDE} a side, {MAX_TEXELS:,} in all)")
    except TextureError:
        raise
    except Image.DecompressionBombError:  # Pillow's own guard, past ours
        raise TextureError(f"more texels than the limit ({MAX_SIDE} a side, {MAX_TEXELS:,} in "
                           "all)") from None
    except Exception as exc:  # noqa: BLE001 - any decoder complaint: not an image we read
        raise TextureError(f"not an image imageio reads ({type(exc).__name__})") from None
    import imageio.v3 as iio

    try:
        # The first frame only: an animated GIF or PNG would stack them all,
        # past the size checked above.
        pixels = np.asarray(iio.imread(data, index=0))
    except Exception as exc:  # noqa: BLE001
        raise TextureError(f"cannot decode it ({type(exc).__name__})") from None
    return Texture(name, to_rgba8(pixels))


def to_rgba8(pixels: np.ndarray) -> np.ndarray:
    """Any imageio image (grey, grey+alpha, RGB, RGBA; integers of any
    width, scaled by their type's range, or floats in [0, 1]) -> (H, W, 4) uint8."""
    if pixels.ndim == 2:
        pixels = pixels[..., None]
    if pixels.ndim != 3 or pixels.shape[2] not in (1, 2, 3, 4):
        raise TextureError(f"unusable image shape {pixels.shape}")
    if pixels.dtype != np.uint8:
        top = float(np.iinfo(pixels.dtype).max) if pixels.dtype.kind in "iu" else 1.0
        pixels = np.clip(np.rint(pixels.astype(np.float64) / top * 255), 0, 255).astype(np.uint8)
    colour = pixels[..., :3] if pixels.shape[2] >= 3 else np.repeat(pixels[..., :1], 3, axis=2)
    out = np.full(colour.shape[:2] + (4,), 255, np.uint8)
    out[..., :3] = colour
    return out


def sample(texture: Texture, uv: np.ndarray) -> np.ndarray:
    """(N, 3) float64 linear colours at (N, 2) texture coordinates: the
    kernels' pr_sample_texture in float64."""
    w, h = texture.width, texture.height
    u = uv[:, 0] - np.floor(uv[:, 0])
    v = uv[:, 1] - np.floor(uv[:, 1])
    x = u * w - 0.5
    y = (1.0 - v) * h - 0.5
    fx0, fy0 = np.floor(x), np.floor(y)
    fx, fy = (x - fx0)[:, None], (y - fy0)[:, None]
    x0, y0 = fx0.astype(np.int64), fy0.astype(np.int64)
    x0 = np.where(x0 < 0, x0 + w, x0)
    y0 = np.where(y0 < 0, y0 + h, y0)
    x1 = np.where(x0 + 1 == w, 0, x0 + 1)
    y1 = np.where(y0 + 1 == h, 0, y0 + 1)
    lut = SRGB_TO_LINEAR

    def texel(yy, xx):
        return lut[texture.texels[yy, xx, :3]]

    top = texel(y0, x0) + fx * (texel(y0, x1) - texel(y0, x0))
    bottom = texel(y1, x0) + fx * (texel(y1, x1) - texel(y1, x0))
    return top + fy * (bottom - top)


def memory_bytes(textures) -> int:
    return sum(t.texels.nbytes for t in textures)


__all__ = ["SRGB_TO_LINEAR", "Texture", "TextureError", "decode", "sample"]
