"""Writing images: PNG (8-bit, gamma), .npy and .pfm (linear float32), atomically.

Images are written as they are rendered, a band of rows at a time
(`ImageWriter`), so writing a 16384x16384 frame never holds it whole: a PNG
is deflated band by band, .npy and .pfm rows go straight to their place in
the file.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import signal
import struct
import threading
import time
import zlib
from pathlib import Path

import numpy as np

from .errors import OutputError, UserError

FORMATS = (".png", ".npy", ".pfm")
ROWS_PER_CHUNK = 64  # rows converted at a time by write_image: bounds its copies


def encode_8bit(image: np.ndarray, gamma: float) -> np.ndarray:
    """stored = floor(255 * clamp(c, 0, 1)^(1/gamma) + 0.5), as uint8."""
    clamped = np.clip(np.asarray(image, dtype=np.float64), 0.0, 1.0)
    return np.floor(255.0 * clamped ** (1.0 / gamma) + 0.5).astype(np.uint8)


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
    and which costs one vectorised subtraction."""

    def __init__(self, f, width: int, height: int, gamma: float):
        self.f, self.gamma = f, gamma
        self.above = np.zeros((width, 3), np.uint8)  # the row before the first is zeros
        self.deflate = zlib.compressobj(6)
        f.write(b"\x89PNG\r\n\x1a\n")
        self._chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))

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
        data = self.deflate.compress(lines.tobytes())
        if data:
            self._chunk(b"IDAT", data)

    def finish(self) -> None:
        self._chunk(b"IDAT", self.deflate.flush())
        self._chunk(b"IEND", b"")


class _Npy:
    """The .npy format (version 1.0 header), float32 rows in order."""

    def __init__(self, f, width: int, height: int, gamma: float):
        self.f = f
        np.lib.format.write_array_header_1_0(
            f, {"descr": np.dtype("<f4").str, "fortran_order": False, "shape": (height, width, 3)})

    def rows(self, y: int, linear: np.ndarray) -> None:
        self.f.write(np.ascontiguousarray(linear, "<f4").tobytes())

    def finish(self) -> None:
        pass


class _Pfm:
    """PFM: rows bottom to top, so each band goes to its place from the end."""

    def __init__(self, f, width: int, height: int, gamma: float):
        self.f, self.height, self.row_bytes = f, height, width * 12
        header = f"PF\n{width} {height}\n-1.0\n".encode("ascii")  # -1.0: little-endian
        f.write(header)
        self.start = len(header)

    def rows(self, y: int, linear: np.ndarray) -> None:
        self.f.seek(self.start + (self.height - y - len(linear)) * self.row_bytes)
        self.f.write(np.ascontiguousarray(linear[::-1], "<f4").tobytes())

    def finish(self) -> None:
        pass


_ENCODERS = {".png": _Png, ".npy": _Npy, ".pfm": _Pfm}


class ImageWriter:
    """Writes a (height, width, 3) linear image to `path`, given as
    successive bands of rows, top to bottom; the suffix picks the format.

        with ImageWriter(path, width, height, gamma) as out:
            out.write_rows(rows)   # (n, width, 3), any float dtype
            ...

    The file appears complete when the block ends, or not at all: it is
    written under a temporary name (see `atomic_file`) and renamed once every
    row has come and every pixel is finite. An image with NaN or infinite
    pixels is never written (a PNG would show them as black or white
    without a word): UserError, naming the count. `seconds` is the time
    spent converting and writing. With `exclusive`, a file already at
    `path` is kept (see atomic_file).
    """

    def __init__(self, path: str | Path, width: int, height: int, gamma: float = 1.0, *,
                 exclusive: bool = False):
        self.path = Path(path)
        self.exclusive = exclusive  # see atomic_file
        suffix = self.path.suffix.lower()
        if suffix not in _ENCODERS:
            raise ValueError(f"unsupported image format {suffix!r}")
        self.width, self.height, self.gamma = width, height, gamma
        self._encoder_type = _ENCODERS[suffix]
        self._stack = contextlib.ExitStack()
        self.rows_written = 0
        self.bad_pixels = 0
        self.seconds = 0.0

    def __enter__(self) -> ImageWriter:
        start = time.perf_counter()
        try:
            with _interrupts_held():  # until the file's removal is registered
                f = self._stack.enter_context(atomic_file(self.path, exclusive=self.exclusive))
            self._encoder = self._encoder_type(f, self.width, self.height, self.gamma)
        except BaseException as exc:
            self._abort(exc)
        self.seconds += time.perf_counter() - start
        return self

    def _abort(self, exc: BaseException):
        """Remove the temporary file and raise: atomic_file's OutputError for
        an OSError (a full disk), else `exc` itself."""
        self._stack.__exit__(type(exc), exc, exc.__traceback__)
        raise exc

    def write_rows(self, rows: np.ndarray) -> None:
        start = time.perf_counter()
        if rows.ndim != 3 or rows.shape[1:] != (self.width, 3) or \
                self.rows_written + len(rows) > self.height:
            raise ValueError(f"{self.path}: rows of shape {rows.shape} do not continue a "
                             f"{self.width}x{self.height} image at row {self.rows_written}")
        with np.errstate(over="ignore"):  # a float64 value beyond float32 becomes inf: counted
            linear = np.asarray(rows, dtype=np.float32)
        self.bad_pixels += int(np.count_nonzero(~np.isfinite(linear).all(axis=-1)))
        if not self.bad_pixels:  # once one is bad, nothing will be written: stop encoding
            self._encoder.rows(self.rows_written, linear)
        self.rows_written += len(rows)
        self.seconds += time.perf_counter() - start

    def __exit__(self, kind, value, traceback) -> bool:
        start = time.perf_counter()
        if kind is None:
            try:
                if self.bad_pixels:
                    raise UserError(
                        f"{self.path}: {self.bad_pixels} of {self.width * self.height} pixels are "
                        "NaN or infinite (values beyond what the precision holds?); nothing "
                        "written")
                if self.rows_written != self.height:
                    raise ValueError(f"{self.path}: {self.rows_written} of {self.height} rows "
                                     "were given")
                self._encoder.finish()
            except BaseException as exc:
                self._abort(exc)
        result = self._stack.__exit__(kind, value, traceback)
        self.seconds += time.perf_counter() - start
        return result


def write_image(path: str | Path, image: np.ndarray, gamma: float = 1.0) -> None:
    """Write the whole (H, W, 3) linear image to `path` (see ImageWriter)."""
    image = np.asarray(image)
    height, width = image.shape[:2]
    with ImageWriter(path, width, height, gamma) as out:
        for y in range(0, height, ROWS_PER_CHUNK):
            out.write_rows(image[y:y + ROWS_PER_CHUNK])


# Held back while a temporary file is made or removed: an interrupt landing
# between the OS call and the bookkeeping would leave the file behind.
_INTERRUPTS = (signal.SIGINT, signal.SIGTERM)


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
        for signum in _INTERRUPTS:
            handler = signal.getsignal(signum)
            if callable(handler):
                saved[signum] = handler
                signal.signal(signum, lambda number, frame: deferred.append((number, frame)))
    blocked = hasattr(signal, "pthread_sigmask")
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, _INTERRUPTS) if blocked else None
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


def _create_beside(path: Path) -> tuple[int, Path]:
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0)
    for _ in range(16):
        tmp = path.parent / f".{path.name}.{secrets.token_hex(6)}.tmp"
        try:
            return os.open(tmp, flags, 0o666), tmp
        except FileExistsError:
            continue
        except OSError as exc:
            raise OutputError(f"{path}: cannot write: {exc.strerror or exc}") from None
    raise OutputError(f"{path}: cannot write: no free temporary name in {path.parent}")


@contextlib.contextmanager
def atomic_file(path: str | Path, *, exclusive: bool = False):
    """A binary file to write, under a temporary name beside `path`; renamed
    over `path` when the block ends without an error, removed otherwise:
    readers see the old file or the complete new one, and no interrupt
    (Ctrl-C, SIGTERM) leaves the temporary file behind.

    With `exclusive`, the file is linked to `path` only if nothing is there
    yet (hard links are atomic and never replace), so of several writers of
    the same file (a task retried after its worker seemed lost) exactly one
    writes it; the others drop theirs.

    The file gets the usual mode, 0666 less the umask, applied by the OS as it
    creates the file (reading the umask means setting it, which races
    between threads).
    """
    path = Path(path)
    fd = tmp = None
    try:
        with _interrupts_held():
            fd, tmp = _create_beside(path)
        with os.fdopen(fd, "wb") as f:
            fd = None  # the file object closes it now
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
