"""Writing an image as it is rendered, a band of rows at a time, with its
passes and camera metadata: so writing a 16384x16384 frame never holds it
whole. A PNG is deflated band by band, .npy and .pfm rows go straight to
their place in the file, and OpenEXR's writer takes the rows as they come.
The passes of an EXR are more channels of the same file; beside a PNG or
.npy image each pass is its own `<stem>.<pass>.npy`, streamed the same way.
"""

from __future__ import annotations

import contextlib
import time
from pathlib import Path

import numpy as np

from ..errors import UserError
from ..scene.passes import PASSES, pass_shape
from .atomic import atomic_file, interrupts_held
from .encode import SRGB
from .formats import image_format
from .npy import NpyRows, pass_file_dtype
from .sidecars import camera_path, pass_path

ROWS_PER_CHUNK = 64  # rows converted at a time by write_image: bounds its copies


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
    width[, channels]) array. An EXR holds them as layers (exr.ExrEncoder);
    beside a PNG or .npy image each is a .npy file (pass_path: float32, ids
    int32); a .pfm holds none (ValueError). `camera`, JSON text (see
    output/camera.py), is written to camera_path(path), and into an EXR's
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
        fmt = image_format(self.path)  # ValueError for an unsupported suffix
        self.passes, self.camera = tuple(passes), camera
        unknown = [name for name in self.passes if name not in PASSES]
        if unknown or (self.passes and not fmt.passes):
            raise ValueError(f"{self.path}: cannot hold the passes {', '.join(self.passes)}")
        self.width, self.height, self.gamma = width, height, gamma
        self.half = half and fmt.half
        self._dtype = np.float16 if self.half else np.float32  # what the file holds
        self._format = fmt
        self._stack = contextlib.ExitStack()
        self._pass_files: dict[str, NpyRows] = {}
        self._renamed: list[Path] = []  # the files beside the image, once renamed into place
        self.rows_written = 0
        self.bad_pixels = 0
        self.seconds = 0.0

    def __enter__(self) -> ImageWriter:
        start = time.perf_counter()
        try:
            self._stack.push(self._remove_renamed)  # exits last: after the image's rename
            with interrupts_held():  # until the file's removal is registered
                f = self._stack.enter_context(atomic_file(self.path))
            self._encoder = self._format.encoder(f, self.width, self.height, self.gamma,
                                                 self.half, passes=self.passes,
                                                 camera=self.camera)
            self._stack.callback(self._encoder.close)  # runs before the file is renamed
            if self.camera is not None:
                self._beside(camera_path(self.path)).write(self.camera.encode())
            beside = () if self._format.pass_channels is not None else self.passes
            for name in beside:
                self._pass_files[name] = NpyRows(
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
        with interrupts_held():
            return self._stack.enter_context(atomic_file(path))

    def _remove_renamed(self, kind, value, traceback) -> bool:
        """On an error once some files beside the image were renamed (the
        image's own rename failed, or a later file's): remove them."""
        if kind is not None:
            with interrupts_held():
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
            self._encoder.rows(self.rows_written, linear, passes_band)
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
        held = interrupts_held() if kind is None else contextlib.nullcontext()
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
