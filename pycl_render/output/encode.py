"""Linear colours -> the 8 bits a display shows: the sRGB curve or a power
law, rounded to the nearest step, as every 8-bit output (PNG files, a
notebook's picture of a result) encodes them."""

from __future__ import annotations

import functools

import numpy as np

from ..scene.settings import SRGB


def encode_8bit(image: np.ndarray, gamma: float | str = SRGB) -> np.ndarray:
    """stored = floor(255 * encode(clamp(c, 0, 1)) + 0.5), as uint8, where
    encode is the sRGB curve (IEC 61966-2-1, the inverse of the textures'
    decode) for gamma "srgb" and c^(1/gamma) for a number; computed in
    float64, or for float32 and float16 images looked up (_StepTable)."""
    if isinstance(gamma, str) and gamma != SRGB:
        raise ValueError(f"gamma must be {SRGB!r} or a number, got {gamma!r}")
    image = np.asarray(image)
    table = _StepTable.of(gamma) if image.dtype in (np.float32, np.float16) else None
    if table is not None:
        return table.encode(image.astype(np.float32, copy=False))
    return _stored(np.clip(image.astype(np.float64), 0.0, 1.0), gamma).astype(np.uint8)


def _stored(clamped: np.ndarray, gamma: float | str) -> np.ndarray:
    """encode_8bit's formula on float64 values in [0, 1] (float64 result)."""
    if gamma == SRGB:
        encoded = np.where(clamped <= 0.0031308, 12.92 * clamped,
                           1.055 * clamped ** (1 / 2.4) - 0.055)
    else:
        encoded = clamped ** (1.0 / gamma)
    return np.floor(255.0 * encoded + 0.5)


_ONE_BITS = 0x3F800000  # 1.0f's bit pattern: float32 in [0, 1] sort as their patterns do


class _StepTable:
    """encode_8bit of float32 values without a power per value (the sRGB
    curve in float64 costs far more than the rest of the PNG:
    docs/performance.md, "Constants and their figures"): the stored byte
    only steps up, 255 times between 0 and 1, and the float32 values group
    by the top 16 bits of their pattern (sign, exponent, 7 bits of
    mantissa) into groups at most one step holds. So a value's byte is its
    group's first byte, plus one from the step's pattern on: two look-ups
    and a comparison, the same bytes as the formula (the steps are found on
    it, to the bit). A gamma whose curve takes two steps within a group
    (below about 0.5) has no table."""

    def __init__(self, first: np.ndarray, step: np.ndarray):
        self.first, self.step = first, step  # per group: uint8, uint32 pattern (none: 2^32-1)

    @staticmethod
    @functools.lru_cache(maxsize=8)
    def of(gamma: float | str) -> _StepTable | None:
        def stored(bits: np.ndarray) -> np.ndarray:
            return _stored(bits.astype(np.uint32).view(np.float32).astype(np.float64), gamma)

        # Bisection on the patterns, all steps at once: the first reaching byte k.
        k = np.arange(1, 256)
        low, high = np.zeros(255, np.int64), np.full(255, _ONE_BITS, np.int64)
        while (low < high).any():
            middle = (low + high) // 2
            reached = stored(middle) >= k
            high, low = np.where(reached, middle, high), np.where(reached, low, middle + 1)
        starts = np.arange((_ONE_BITS >> 16) + 1, dtype=np.int64) << 16
        inside = low[low & 0xFFFF != 0]  # a step at a group's start is in its first byte
        if len(np.unique(inside >> 16)) < len(inside):
            return None
        step = np.full(len(starts), 0xFFFFFFFF, np.uint32)
        step[inside >> 16] = inside
        return _StepTable(stored(starts).astype(np.uint8), step)

    def encode(self, image: np.ndarray) -> np.ndarray:
        bits = image.view(np.uint32)
        # clamp on the patterns: negatives (-0.0 too) to 0; past 1 (+inf, NaN) to 1
        bits = np.where(bits >= 0x80000000, np.uint32(0), np.minimum(bits, np.uint32(_ONE_BITS)))
        groups = bits >> 16
        return self.first[groups] + (bits >= self.step[groups])
