"""Per-pixel passes a render can deliver beside the colour.

The names, their order (scene files and outputs list them in this order) and what each array
holds. Float passes come in the render's precision (float32 or float64); ids are int32.
"""

import numpy as np

PASSES = ("depth", "z", "normal", "albedo", "object", "material", "uv")

# name -> (dtype, channels): a dtype of None means the render's float precision.
PASS_DTYPES = {
    "depth": (None, 1),
    "z": (None, 1),
    "normal": (None, 3),
    "albedo": (None, 3),
    "object": (np.dtype(np.int32), 2),
    "material": (np.dtype(np.int32), 1),
    "uv": (None, 2),
}

ID_PASSES = ("object", "material")
FLOAT_PASSES = tuple(name for name in PASSES if name not in ID_PASSES)

# The value a pixel holds where no sample hit anything.
MISS_VALUES = {
    "depth": np.inf,
    "z": np.inf,
    "normal": 0.0,
    "albedo": 0.0,
    "object": -1,
    "material": -1,
    "uv": 0.0,
}


def pass_dtype(name, float_dtype):
    """The numpy dtype of pass `name` in a render whose float precision is `float_dtype`."""
    dtype, _ = PASS_DTYPES[name]
    return np.dtype(float_dtype) if dtype is None else dtype


def pass_shape(name, height, width):
    """The array shape of pass `name` for `height` rows of `width` pixels: (H, W) or (H, W, C)."""
    _, channels = PASS_DTYPES[name]
    return (height, width) if channels == 1 else (height, width, channels)


def normalise(names):
    """`names` in PASSES order; raises ValueError naming an unknown or repeated name."""
    names = tuple(names)
    for name in names:
        if name not in PASSES:
            raise ValueError(f"unknown pass {name!r}: valid passes are {', '.join(PASSES)}")
    repeated = sorted({name for name in names if names.count(name) > 1})
    if repeated:
        raise ValueError(f"pass {repeated[0]!r} is listed twice")
    return tuple(name for name in PASSES if name in names)


# --------------------------------------------------------------------------
# The kernels' side (kernels/common.h, kernels/passes.cl): float passes are
# summed per pixel, each at its offset in PR_PASS_FLOATS reals, then the
# count of samples that hit; ids are two ints a pixel (primitive, material).

SUMMED = (("depth", 1), ("z", 1), ("normal", 3), ("albedo", 3), ("uv", 2))


def sum_layout(names) -> tuple[dict[str, tuple[int, int]], int]:
    """{pass: (offset, channels)} of the float passes among `names` in a
    pixel's sums, and the offset of the hit count (PR_PASS_AT_* in
    kernels/common.h); the pixel holds count + 1 reals."""
    offsets, at = {}, 0
    for name, channels in SUMMED:
        if name in names:
            offsets[name] = (at, channels)
            at += channels
    return offsets, at


def has_sums(names) -> bool:
    return any(name in FLOAT_PASSES for name in names)


def has_ids(names) -> bool:
    return any(name in ID_PASSES for name in names)


def mean_passes(names, sums: np.ndarray, count: int, rows: int, width: int,
                float_dtype) -> dict[str, np.ndarray]:
    """The float passes of `names` from the kernels' sums of a band of
    `count` pixels (a flat array: each pass a block of (count, channels) in
    sum_layout's order, then the hit counts; rows * width of each block are
    the band's image rows, the rest unused): {name: (rows, width[, C])},
    each the mean over the samples that hit, the miss value where none did
    (a miss adds 0 to every sum, so 0 / count stays 0 but for depth and z)."""
    offsets, at_count = sum_layout(names)
    pixels = rows * width
    hits = sums[at_count * count:at_count * count + pixels].reshape(rows, width, 1)
    hit = hits > 0
    inverse = np.zeros(hits.shape, float_dtype)
    np.divide(1, hits, out=inverse, where=hit)
    out = {}
    for name, (at, channels) in offsets.items():
        block = sums[at * count:at * count + pixels * channels].reshape(rows, width, channels)
        mean = block * inverse
        if MISS_VALUES[name] != 0:
            np.copyto(mean, MISS_VALUES[name], where=~hit)
        out[name] = mean[..., 0] if channels == 1 else mean
    return out


def id_passes(names, ids: np.ndarray, count: int, rows: int, width: int,
              objects: np.ndarray | None) -> dict[str, np.ndarray]:
    """The id passes of `names` from the kernels' ids of a band of `count`
    pixels (a flat array: the primitives' numbers, then the materials, each
    a block of `count` whose first rows * width are the band's rows; -1 a
    miss): {name: (rows, width[, 2])}; objects (primitives + 1, 2) each
    primitive's (object, face), the last row (-1, -1) for a miss (needed for
    the object pass)."""
    out = {}
    pixels = rows * width
    if "object" in names:
        out["object"] = objects[ids[:pixels].reshape(rows, width)]  # -1 takes the last row
    if "material" in names:
        out["material"] = ids[count:count + pixels].reshape(rows, width).copy()
    return out
