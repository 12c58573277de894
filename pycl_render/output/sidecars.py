"""Where the files written with an image go: each pass in `<stem>.<pass>.npy`
beside it (unless its format holds passes in its own channels), and the
camera metadata in `<stem>.camera.json`."""

from __future__ import annotations

from pathlib import Path

from .formats import FORMATS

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
    per pass (none for a format holding them in its channels, EXR), then
    the camera metadata's."""
    output = Path(output)
    fmt = FORMATS.get(output.suffix.lower())
    inside = fmt is not None and fmt.pass_channels is not None
    files = [] if inside else [pass_path(output, n) for n in passes]
    return files + ([camera_path(output)] if camera else [])
