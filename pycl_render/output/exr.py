"""OpenEXR: linear float32 or half channels, ZIP-compressed scanlines, with
the passes as more channels of the same file and the camera in its header.
Needs OpenEXR's own bindings (the `exr` extra)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..errors import UserError
from ..scene.passes import ID_PASSES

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
EXR_INSTALL_HINT = "EXR output needs OpenEXR's bindings: pip install 'pycl-render[exr]'"


def openexr(path: Path):
    """The OpenEXR module, or UserError naming `path` and what to install."""
    try:
        import Imath  # noqa: F401 - shipped with OpenEXR's bindings; the header needs it
        import OpenEXR
    except ImportError:
        raise UserError(f"{path}: {EXR_INSTALL_HINT}") from None
    return OpenEXR


class ExrEncoder:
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
        self.exr = openexr(Path(f.temporary))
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


def complete_exr(f, size: int, width: int, height: int) -> bool:
    """OpenEXR opens its header and the data window is that size (a
    cut-off tail is not seen: the writer's files are whole or absent)."""
    exr = openexr(Path(f.name))
    low, high = exr.File(str(f.name), header_only=True).header()["dataWindow"]
    return (int(high[0]) - int(low[0]) + 1, int(high[1]) - int(low[1]) + 1) == (width, height)


def has_pass_channels(path: Path, passes: tuple[str, ...]) -> bool:
    """Whether the EXR at `path` has every channel of `passes` in its header."""
    exr = openexr(path)
    try:
        channels = {c.name for c in exr.File(str(path), header_only=True).header()["channels"]}
    except (OSError, ValueError, RuntimeError):
        return False
    return all(set(EXR_PASS_CHANNELS[name]) <= channels for name in passes)
