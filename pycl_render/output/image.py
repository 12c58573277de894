"""Writing images: PNG (8-bit, sRGB or power-law encoded), .npy, .pfm and
.exr (linear float32, or half in EXR), atomically, with their passes
(depth, normals, ids, ...: passes.py) and camera metadata beside them.

Images are written as they are rendered, a band of rows at a time
(`ImageWriter`), so writing a 16384x16384 frame never holds it whole: a PNG
is deflated band by band, .npy and .pfm rows go straight to their place in
the file, and OpenEXR's writer takes the rows as they come (see _Exr). The
passes of an EXR are more channels of the same file; beside a PNG or .npy
image each pass is its own `<stem>.<pass>.npy`, streamed the same way.
"""

from __future__ import annotations

import contextlib
import functools
import json
import math
import os
import signal
import stat
import struct
import threading
import time
import zlib
from pathlib import Path

import numpy as np

from ..errors import OutputError, UserError
from ..files import STOP_SIGNALS, create_temporary
from ..scene.passes import ID_PASSES, PASSES, pass_shape

FORMATS = (".png", ".npy", ".pfm", ".exr")
PASS_FORMATS = (".png", ".npy", ".exr")  # a .pfm holds one colour image and nothing beside it
# An EXR's channels per pass (the layer, then its channels); ids as UINT,
# a miss's -1 as 0xFFFFFFFF.
EXR_PASS_CHANNELS = {
    "depth": ("depth.Z",), "z": ("z.Z",), "normal": ("normal.X", "normal.Y", "normal.Z"),
    "albedo": ("albedo.R", "albedo.G", "albedo.B"), "object": ("object.id", "object.face"),
    "material": ("material.id",), "uv": ("uv.U", "uv.V"),
}
# Passes whose values locate things (distances, texture coordinates) stay
# float32 in a half-float EXR: half's 11 bits put a point 100 units away
# 0.06 units off.
EXR_FULL_FLOAT_PASSES = ("depth", "z", "uv")
ROWS_PER_CHUNK = 64  # rows converted at a time by write_image: bounds its copies
SRGB = "srgb"  # render.gamma's default: the sRGB curve, not a power law
# A PNG's deflate stream is cut into IDAT chunks of this many bytes (the
# last one shorter), whatever bands the rows came in: the same image gives
# the same bytes from a local render and a cluster's.
IDAT_BYTES = 1 << 16
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
PNG_IEND = struct.pack(">I", 0) + b"IEND" + struct.pack(">I", zlib.crc32(b"IEND"))
EXR_INSTALL_HINT = "EXR output needs OpenEXR's bindings: pip install 'pycl-render[exr]'"
CAMERA_SUFFIX = ".camera.json"


def pass_path(output: str | Path, name: str) -> Path:
    """Where pass `name` of a PNG or .npy image `output` goes: `<stem>.<name>.npy`."""
    output = Path(output)
    return output.with_name(f"{output.stem}.{name}.npy")


def camera_path(output: str | Path) -> Path:
    """Where the camera metadata of the image `output` goes: `<stem>.camera.json`."""
    output = Path(output)
    return output.with_name(output.stem + CAMERA_SUFFIX)


def sidecar_paths(output: str | Path, passes: tuple[str, ...] = (),
                  camera: bool = False) -> list[Path]:
    """The files ImageWriter writes beside the image `output`: a pass file
    per pass (none for an EXR, whose channels hold them), then the camera
    metadata's."""
    output = Path(output)
    files = [] if output.suffix.lower() == ".exr" else [pass_path(output, n) for n in passes]
    return files + ([camera_path(output)] if camera else [])


def pass_file_dtype(name: str) -> np.dtype:
    """The dtype of a pass's .npy file: int32 ids, float32 otherwise (the
    render's float64 is rounded, as the .npy image's is)."""
    return np.dtype("<i4") if name in ID_PASSES else np.dtype("<f4")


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
    curve in float64 cost 1.6 s a 16384x256 band, ten times the rest of
    the PNG): the stored byte only steps up, 255 times between 0 and 1, and
    the float32 values group by the top 16 bits of their pattern (sign,
    exponent, 7 bits of mantissa) into groups at most one step holds. So a
    value's byte is its group's first byte, plus one from the step's
    pattern on: two look-ups and a comparison, the same bytes as the
    formula (the steps are found on it, to the bit). A gamma whose curve
    takes two steps within a group (below about 0.5) has no table."""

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


class _Png:
    """8-bit RGB PNG, deflated as rows arrive. Every row uses the Up filter
    (the byte above subtracted), which rendered images compress well with
    and which costs one vectorised subtraction. An sRGB-encoded image says
    so (an sRGB chunk); a power-law one carries no colour chunk, as
    before."""

    def __init__(self, f, width: int, height: int, gamma: float | str, half: bool):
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

    def rows(self, y: int, linear: np.ndarray) -> None:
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


class _NpyRows:
    """A .npy file (version 1.0 header) of `shape` and the little-endian
    `dtype`, filled by bands of rows in order."""

    def __init__(self, f, shape: tuple[int, ...], dtype: np.dtype):
        self.f, self.dtype = f, dtype
        np.lib.format.write_array_header_1_0(
            f, {"descr": dtype.str, "fortran_order": False, "shape": shape})

    def rows(self, band: np.ndarray) -> None:
        with np.errstate(over="ignore"):  # a float64 depth past float32's range is inf, as a miss
            self.f.write(np.ascontiguousarray(band, self.dtype).tobytes())


class _Npy:
    """The .npy format (version 1.0 header), float32 rows in order."""

    def __init__(self, f, width: int, height: int, gamma: float | str, half: bool):
        self.f, self.out = f, _NpyRows(f, (height, width, 3), np.dtype("<f4"))

    def rows(self, y: int, linear: np.ndarray) -> None:
        self.out.rows(linear)

    def finish(self) -> None:
        pass

    def close(self) -> None:
        pass


class _Pfm:
    """PFM: rows bottom to top, so each band goes to its place from the end."""

    def __init__(self, f, width: int, height: int, gamma: float | str, half: bool):
        self.f, self.height, self.row_bytes = f, height, width * 12
        header = f"PF\n{width} {height}\n-1.0\n".encode("ascii")  # -1.0: little-endian
        f.write(header)
        self.start = len(header)

    def rows(self, y: int, linear: np.ndarray) -> None:
        self.f.seek(self.start + (self.height - y - len(linear)) * self.row_bytes)
        self.f.write(np.ascontiguousarray(linear[::-1], "<f4").tobytes())

    def finish(self) -> None:
        pass

    def close(self) -> None:
        pass


def _openexr(path: Path):
    """The OpenEXR module, or UserError naming `path` and what to install."""
    try:
        import Imath  # noqa: F401 - shipped with OpenEXR's bindings; _Exr's header needs it
        import OpenEXR
    except ImportError:
        raise UserError(f"{path}: {EXR_INSTALL_HINT}") from None
    return OpenEXR


def require_format(path: str | Path) -> None:
    """UserError if the format of `path` needs a library that is not
    installed (an EXR without OpenEXR's bindings): said before a run
    renders anything."""
    if Path(path).suffix.lower() == ".exr":
        _openexr(Path(path))


class _Exr:
    """OpenEXR: a scanline image, ZIP-compressed, channels R, G, B, float32
    or (`half`) 16-bit half floats, then the `passes` as layers
    (EXR_PASS_CHANNELS: ids UINT, depth, z and uv float32, normal and albedo
    as the colour), and `camera` (JSON text) as the string attribute
    "camera" of the header. The bindings' OutputFile takes rows as
    they come and writes each 16-row block as it fills: the file grows
    while rows arrive and memory stays one band, as for PNG. OutputFile is
    deprecated in openexr 3.x, whose own writer (OpenEXR.File) writes a
    whole image: where OutputFile is gone, the frame is gathered here and
    written at the end through File, holding 12 (half: 6) bytes a pixel.
    Both open the temporary file by name (neither takes a Python file
    object before openexr 3.5)."""

    def __init__(self, f, width: int, height: int, gamma: float | str, half: bool, *,
                 passes: tuple[str, ...] = (), camera: str | None = None):
        self.f, self.passes, self.camera = f, passes, camera
        self.exr = _openexr(Path(f.temporary))
        self.dtype = np.float16 if half else np.float32
        self.out = self.whole = None
        if hasattr(self.exr, "OutputFile"):
            import Imath

            kinds = {np.dtype(np.float16): Imath.PixelType.HALF,
                     np.dtype(np.float32): Imath.PixelType.FLOAT,
                     np.dtype(np.uint32): Imath.PixelType.UINT}
            header = self.exr.Header(width, height)
            header["channels"] = {  # ZIP by default
                name: Imath.Channel(Imath.PixelType(kinds[dtype]))
                for name, dtype in self._channel_types().items()}
            if camera is not None:
                header["camera"] = camera.encode()  # the bindings write bytes as a string attribute
            self.out = self.exr.OutputFile(os.fspath(f.temporary), header)
        else:
            self.whole = {name: np.empty((height, width), dtype)
                          for name, dtype in self._channel_types().items()}

    def _channel_types(self) -> dict[str, np.dtype]:
        types = {c: np.dtype(self.dtype) for c in "RGB"}
        for name in self.passes:
            dtype = (np.uint32 if name in ID_PASSES else
                     np.float32 if name in EXR_FULL_FLOAT_PASSES else self.dtype)
            types.update(dict.fromkeys(EXR_PASS_CHANNELS[name], np.dtype(dtype)))
        return types

    def _planes(self, linear: np.ndarray, passes_band: dict[str, np.ndarray]):
        """(channel name, (n, width) array of the file's type) of a band."""
        yield from zip("RGB", np.moveaxis(linear.astype(self.dtype, copy=False), -1, 0),
                       strict=True)
        types = self._channel_types()
        for name in self.passes:
            band = passes_band[name]
            if name in ID_PASSES:
                band = band.astype(np.int32, copy=False).view(np.uint32)  # -1: 0xFFFFFFFF
            planes = [band] if band.ndim == 2 else np.moveaxis(band, -1, 0)
            for channel, plane in zip(EXR_PASS_CHANNELS[name], planes, strict=True):
                with np.errstate(over="ignore"):  # past the file's floats is inf, as a miss
                    yield channel, plane.astype(types[channel], copy=False)

    def rows(self, y: int, linear: np.ndarray,
             passes_band: dict[str, np.ndarray] | None = None) -> None:
        planes = self._planes(linear, passes_band or {})
        if self.out is None:
            for channel, plane in planes:
                self.whole[channel][y:y + len(linear)] = plane
            return
        self.out.writePixels({c: np.ascontiguousarray(plane).tobytes() for c, plane in planes},
                             len(linear))

    def finish(self) -> None:
        if self.out is None:
            header = {"compression": self.exr.ZIP_COMPRESSION, "type": self.exr.scanlineimage}
            if self.camera is not None:
                header["camera"] = self.camera
            self.exr.File(header, self.whole).write(os.fspath(self.f.temporary))
        self.close()

    def close(self) -> None:
        """Closes OutputFile's own handle on the temporary file (before it is
        renamed or removed); again is harmless."""
        if self.out is not None:
            self.out.close()
            self.out = None


_ENCODERS = {".png": _Png, ".npy": _Npy, ".pfm": _Pfm, ".exr": _Exr}


class ImageWriter:
    """Writes a (height, width, 3) linear image to `path`, given as
    successive bands of rows, top to bottom; the suffix picks the format.

        with ImageWriter(path, width, height, gamma) as out:
            out.write_rows(rows)   # (n, width, 3), any float dtype
            ...

    `gamma` encodes a PNG ("srgb", or a power-law exponent; see
    encode_8bit); the float formats are linear. `half` writes an EXR's
    channels as 16-bit half floats (other formats have none: ignored).

    `passes` (names, passes.PASSES order) are written with the image:
    write_rows then takes each band's passes too, a dict name -> (n,
    width[, channels]) array. An EXR holds them as layers (see _Exr); beside
    a PNG or .npy image each is a .npy file (pass_path: float32, ids
    int32); a .pfm holds none (ValueError). `camera`, JSON text (see
    camera_metadata.py), is written to camera_path(path), and into an EXR's
    header.

    The files appear complete when the block ends, or not at all: each is
    written under a temporary name (see `atomic_file`) and renamed once every
    row has come and every pixel is finite, the files beside the image first
    and the image last; should a rename fail, the files already renamed are
    removed (a pass file is never left without its image, nor the image
    without its passes). An image with NaN or infinite
    pixels is never written (a PNG would show them as black or white
    without a word): UserError, naming the count; in half floats, a value
    beyond 65504 is infinite too. `seconds` is the time
    spent converting and writing.
    """

    def __init__(self, path: str | Path, width: int, height: int, gamma: float | str = SRGB, *,
                 half: bool = False, passes: tuple[str, ...] = (),
                 camera: str | None = None):
        self.path = Path(path)
        suffix = self.path.suffix.lower()
        if suffix not in _ENCODERS:
            raise ValueError(f"unsupported image format {suffix!r}")
        self.passes, self.camera = tuple(passes), camera
        unknown = [name for name in self.passes if name not in PASSES]
        if unknown or (self.passes and suffix not in PASS_FORMATS):
            raise ValueError(f"{self.path}: cannot hold the passes {', '.join(self.passes)}")
        self.width, self.height, self.gamma = width, height, gamma
        self.half = half and suffix == ".exr"
        self._dtype = np.float16 if self.half else np.float32  # what the file holds
        self._exr = suffix == ".exr"
        self._encoder_type = _ENCODERS[suffix]
        self._stack = contextlib.ExitStack()
        self._pass_files: dict[str, _NpyRows] = {}
        self._renamed: list[Path] = []  # the files beside the image, once renamed into place
        self.rows_written = 0
        self.bad_pixels = 0
        self.seconds = 0.0

    def __enter__(self) -> ImageWriter:
        start = time.perf_counter()
        try:
            self._stack.push(self._remove_renamed)  # exits last: after the image's rename
            with _interrupts_held():  # until the file's removal is registered
                f = self._stack.enter_context(atomic_file(self.path))
            if self._exr:
                self._encoder = _Exr(f, self.width, self.height, self.gamma, self.half,
                                     passes=self.passes, camera=self.camera)
            else:
                self._encoder = self._encoder_type(f, self.width, self.height, self.gamma,
                                                   self.half)
            self._stack.callback(self._encoder.close)  # runs before the file is renamed
            if self.camera is not None:
                self._beside(camera_path(self.path)).write(self.camera.encode())
            for name in () if self._exr else self.passes:
                self._pass_files[name] = _NpyRows(
                    self._beside(pass_path(self.path, name)),
                    pass_shape(name, self.height, self.width), pass_file_dtype(name))
        except BaseException as exc:
            self._abort(exc)
        self.seconds += time.perf_counter() - start
        return self

    def _beside(self, path: Path):
        """A file to write beside the image, renamed into place before it
        (entered after the image's: the stack exits in reverse)."""
        def note_renamed(kind, value, traceback) -> bool:
            if kind is None:  # atomic_file's block ended and renamed the file
                self._renamed.append(path)
            return False

        self._stack.push(note_renamed)
        with _interrupts_held():
            return self._stack.enter_context(atomic_file(path))

    def _remove_renamed(self, kind, value, traceback) -> bool:
        """On an error once some files beside the image were renamed (the
        image's own rename failed, or a later file's): remove them."""
        if kind is not None:
            with _interrupts_held():
                for path in self._renamed:
                    path.unlink(missing_ok=True)
        return False

    def _abort(self, exc: BaseException):
        """Remove the temporary file and raise: atomic_file's OutputError for
        an OSError (a full disk), else `exc` itself."""
        self._stack.__exit__(type(exc), exc, exc.__traceback__)
        raise exc

    def write_rows(self, rows: np.ndarray,
                   passes_band: dict[str, np.ndarray] | None = None) -> None:
        start = time.perf_counter()
        if rows.ndim != 3 or rows.shape[1:] != (self.width, 3) or \
                self.rows_written + len(rows) > self.height:
            raise ValueError(f"{self.path}: rows of shape {rows.shape} do not continue a "
                             f"{self.width}x{self.height} image at row {self.rows_written}")
        passes_band = {} if passes_band is None else passes_band
        self._check_passes(passes_band, len(rows))
        with np.errstate(over="ignore"):  # a value beyond the file's floats becomes inf: counted
            linear = np.asarray(rows, dtype=self._dtype)
        self.bad_pixels += int(np.count_nonzero(~np.isfinite(linear).all(axis=-1)))
        if not self.bad_pixels:  # once one is bad, nothing will be written: stop encoding
            if self._exr:
                self._encoder.rows(self.rows_written, linear, passes_band)
            else:
                self._encoder.rows(self.rows_written, linear)
            for name, out in self._pass_files.items():
                out.rows(passes_band[name])
        self.rows_written += len(rows)
        self.seconds += time.perf_counter() - start

    def _check_passes(self, passes_band: dict[str, np.ndarray], count: int) -> None:
        if set(passes_band) != set(self.passes):
            raise ValueError(f"{self.path}: a band with the passes {sorted(passes_band)}, not "
                             f"{list(self.passes)}")
        for name, band in passes_band.items():
            if np.shape(band) != pass_shape(name, count, self.width):
                raise ValueError(f"{self.path}: pass {name!r} of shape {np.shape(band)} for "
                                 f"{count} rows of {self.width}")

    def __exit__(self, kind, value, traceback) -> bool:
        start = time.perf_counter()
        held = _interrupts_held() if kind is None else contextlib.nullcontext()
        if kind is None:
            try:
                if self.bad_pixels:
                    why = ("values beyond 65504, the largest half float: leave out --exr-half?"
                           if self.half else "values beyond what the precision holds?")
                    raise UserError(
                        f"{self.path}: {self.bad_pixels} of {self.width * self.height} pixels are "
                        f"NaN or infinite ({why}); nothing written")
                if self.rows_written != self.height:
                    raise ValueError(f"{self.path}: {self.rows_written} of {self.height} rows "
                                     "were given")
                self._encoder.finish()
            except BaseException as exc:
                self._abort(exc)
        with held:  # the renames, image and files beside it, are done together
            result = self._stack.__exit__(kind, value, traceback)
        self.seconds += time.perf_counter() - start
        return result


def write_image(path: str | Path, image: np.ndarray, gamma: float | str = SRGB, *,
                half: bool = False, passes: dict[str, np.ndarray] | None = None,
                camera: str | None = None) -> None:
    """Write the whole (H, W, 3) linear image to `path`, with its `passes`
    (name -> full-frame array) and `camera` metadata (see ImageWriter)."""
    image = np.asarray(image)
    passes = passes or {}
    height, width = image.shape[:2]
    names = tuple(passes)
    with ImageWriter(path, width, height, gamma, half=half, passes=names, camera=camera) as out:
        for y in range(0, height, ROWS_PER_CHUNK):
            out.write_rows(image[y:y + ROWS_PER_CHUNK],
                           {name: passes[name][y:y + ROWS_PER_CHUNK] for name in names})


def is_complete_image(path: str | Path, width: int, height: int) -> bool:
    """Whether `path` is a regular file holding a whole `width` x `height`
    image of the format its suffix names, as ImageWriter writes it (for
    --skip-existing: a stub, an empty file or a directory is not one). PNG:
    the signature, IHDR's size and the IEND chunk at the end; .npy: the
    header's float32 (height, width, 3) and the file's length; .pfm: the
    header's colour image and size and the length; .exr: OpenEXR opens its
    header and the data window is that size (a cut-off tail is not seen:
    ImageWriter's files are whole or absent). Reads headers only."""
    path = Path(path)
    check = _COMPLETE.get(path.suffix.lower())
    if check is None:
        raise ValueError(f"unsupported image format {path.suffix!r}")
    if path.suffix.lower() == ".exr":
        _openexr(path)  # a missing library is the user's to fix, not a missing file
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):
            return False
        with open(path, "rb") as f:
            return check(f, os.fstat(f.fileno()).st_size, width, height)
    except (OSError, ValueError, RuntimeError):  # unreadable, or a header that does not parse
        return False


def is_complete_output(path: str | Path, width: int, height: int,
                       passes: tuple[str, ...] = (), camera: bool = False) -> bool:
    """Whether the image `path` and every file ImageWriter writes with it
    for `passes` and `camera` are there and whole (is_complete_image; a
    pass file: its .npy header's shape and dtype and its length; an EXR's
    passes: their channels in its header; the camera's: a JSON object of
    that width and height)."""
    path = Path(path)
    if not is_complete_image(path, width, height):
        return False
    if path.suffix.lower() == ".exr":
        if passes and not _exr_has_channels(path, passes):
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
    return _complete_array(pass_shape(name, height, width), pass_file_dtype(name))


def _complete_array(shape: tuple[int, ...], dtype: np.dtype):
    """The check of a whole .npy file of `shape` and `dtype`."""
    def check(f, size: int) -> bool:
        got_shape, fortran_order, got_dtype = _npy_header(f)
        return (got_shape == shape and not fortran_order and got_dtype == dtype and
                size == f.tell() + math.prod(shape) * dtype.itemsize)
    return check


def _complete_camera(width: int, height: int):
    def check(f, size: int) -> bool:
        data = json.loads(f.read(size))
        return (isinstance(data, dict) and data.get("width") == width and
                data.get("height") == height)
    return check


def _exr_has_channels(path: Path, passes: tuple[str, ...]) -> bool:
    exr = _openexr(path)
    try:
        channels = {c.name for c in exr.File(str(path), header_only=True).header()["channels"]}
    except (OSError, ValueError, RuntimeError):
        return False
    return all(set(EXR_PASS_CHANNELS[name]) <= channels for name in passes)


def _npy_header(f):
    version = np.lib.format.read_magic(f)
    read_header = (np.lib.format.read_array_header_1_0 if version == (1, 0) else
                   np.lib.format.read_array_header_2_0)
    return read_header(f)


def _complete_png(f, size: int, width: int, height: int) -> bool:
    head = f.read(24)  # the signature, then IHDR's length, type, width and height
    if len(head) < 24 or head[:8] != PNG_SIGNATURE or head[12:16] != b"IHDR":
        return False
    f.seek(max(size - len(PNG_IEND), 0))
    return struct.unpack(">II", head[16:24]) == (width, height) and f.read() == PNG_IEND


def _complete_npy(f, size: int, width: int, height: int) -> bool:
    return _complete_array((height, width, 3), np.dtype("<f4"))(f, size)


def _complete_pfm(f, size: int, width: int, height: int) -> bool:
    parts = f.read(64).split(b"\n", 3)
    if len(parts) < 4 or parts[0] != b"PF":
        return False
    header = sum(len(part) + 1 for part in parts[:3])
    return ([int(x) for x in parts[1].split()] == [width, height] and float(parts[2]) != 0
            and size >= header + width * height * 12)


def _complete_exr(f, size: int, width: int, height: int) -> bool:
    exr = _openexr(Path(f.name))
    low, high = exr.File(str(f.name), header_only=True).header()["dataWindow"]
    return (int(high[0]) - int(low[0]) + 1, int(high[1]) - int(low[1]) + 1) == (width, height)


_COMPLETE = {".png": _complete_png, ".npy": _complete_npy, ".pfm": _complete_pfm,
             ".exr": _complete_exr}


@contextlib.contextmanager
def _interrupts_held():
    """Neither Ctrl-C nor SIGTERM acts inside the block; one that came is
    acted on as it ends. Blocking the signals is not enough: one already
    received runs its Python handler (KeyboardInterrupt) at the next
    bytecode, even inside the block, so in the main thread the Python
    handlers are swapped for one that only notes the signal."""
    deferred: list[tuple[int, object]] = []
    saved = {}
    if threading.current_thread() is threading.main_thread():
        for signum in STOP_SIGNALS:
            handler = signal.getsignal(signum)
            if callable(handler):
                saved[signum] = handler
                signal.signal(signum, lambda number, frame: deferred.append((number, frame)))
    blocked = hasattr(signal, "pthread_sigmask")
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS) if blocked else None
    try:
        yield
    finally:
        if blocked:
            signal.pthread_sigmask(signal.SIG_SETMASK, previous)
        for signum, handler in saved.items():
            signal.signal(signum, handler)
        if deferred:  # now, outside the block: KeyboardInterrupt, SystemExit, ...
            number, frame = deferred[0]
            saved[number](number, frame)


@contextlib.contextmanager
def atomic_file(path: str | Path, *, exclusive: bool = False):
    """A binary file to write, under a temporary name beside `path`; renamed
    over `path` when the block ends without an error, removed otherwise:
    readers see the old file or the complete new one, and no interrupt
    (Ctrl-C, SIGTERM) leaves the temporary file behind.

    With `exclusive`, the file is linked to `path` only if nothing is there
    yet (hard links are atomic and never replace), so of several writers of
    the same file exactly one writes it; the others drop theirs.

    The file gets the usual mode, 0666 less the umask, applied by the OS as it
    creates the file (reading the umask means setting it, which races
    between threads).
    """
    path = Path(path)
    fd = tmp = None
    try:
        with _interrupts_held():
            fd, tmp = create_temporary(path)  # as files.remove_stale_temporaries expects
        with os.fdopen(fd, "wb") as f:
            fd = None  # the file object closes it now
            f.temporary = tmp  # for a writer that opens the file by name (OpenEXR's)
            yield f
        if not exclusive:
            os.replace(tmp, path)
        else:
            with contextlib.suppress(FileExistsError):
                os.link(tmp, path)
            with _interrupts_held():
                tmp.unlink()
    except BaseException as exc:
        with _interrupts_held():
            if fd is not None:
                os.close(fd)
            if tmp is not None:
                tmp.unlink(missing_ok=True)
        if isinstance(exc, OSError) and not isinstance(exc, OutputError):
            # a full disk, a directory in the way, ...: nothing is left behind
            raise OutputError(f"{path}: cannot write: {exc.strerror or exc}") from None
        raise


def atomic_write(path: str | Path, write) -> None:
    """Call write(binary file) on a file that appears complete at `path`, or
    not at all (see atomic_file)."""
    with atomic_file(path) as f:
        write(f)
