"""NumPy's .npy: the colour image as float32 rows, and each pass of a PNG
or .npy image in a file of its own beside it (`<stem>.<pass>.npy`: float32,
ids int32), all written row band by row band."""

from __future__ import annotations

import math

import numpy as np

from ..scene.passes import ID_PASSES


def pass_file_dtype(name: str) -> np.dtype:
    """The dtype of a pass's .npy file: int32 ids, float32 otherwise (the
    render's float64 is rounded, as the .npy image's is)."""
    return np.dtype("<i4") if name in ID_PASSES else np.dtype("<f4")


class NpyRows:
    """A .npy file (version 1.0 header) of `shape` and the little-endian
    `dtype`, filled by bands of rows in order."""

    def __init__(self, f, shape: tuple[int, ...], dtype: np.dtype):
        self.f, self.dtype = f, dtype
        np.lib.format.write_array_header_1_0(
            f, {"descr": dtype.str, "fortran_order": False, "shape": shape})

    def rows(self, band: np.ndarray) -> None:
        with np.errstate(over="ignore"):  # a float64 depth past float32's range is inf, as a miss
            self.f.write(np.ascontiguousarray(band, self.dtype).tobytes())


class NpyEncoder:
    """The .npy format (version 1.0 header), float32 rows in order."""

    def __init__(self, f, width: int, height: int, gamma: float | str, half: bool, *,
                 passes: tuple[str, ...] = (), camera: str | None = None):
        self.f, self.out = f, NpyRows(f, (height, width, 3), np.dtype("<f4"))

    def rows(self, y: int, linear: np.ndarray, passes_band: dict | None = None) -> None:
        self.out.rows(linear)

    def finish(self) -> None:
        pass

    def close(self) -> None:
        pass


def complete_array(shape: tuple[int, ...], dtype: np.dtype):
    """The check of a whole .npy file of `shape` and `dtype`: its header's
    and the file's length."""
    def check(f, size: int) -> bool:
        got_shape, fortran_order, got_dtype = _npy_header(f)
        return (got_shape == shape and not fortran_order and got_dtype == dtype and
                size == f.tell() + math.prod(shape) * dtype.itemsize)
    return check


def complete_npy(f, size: int, width: int, height: int) -> bool:
    return complete_array((height, width, 3), np.dtype("<f4"))(f, size)


def _npy_header(f):
    version = np.lib.format.read_magic(f)
    read_header = (np.lib.format.read_array_header_1_0 if version == (1, 0) else
                   np.lib.format.read_array_header_2_0)
    return read_header(f)
