"""What a scene can make the renderer read.

A scene names other files (meshes, and the files they name). Scenes may come
from people who do not run the renderer (a render farm, a web service), so a
scene may read only:
- files that resolve, after symlinks, inside its own folder tree (the scene
  file's folder, or `base_dir` for a dict scene), or inside a folder the
  user allows with `--allow-path DIR` or PYCL_RENDER_ALLOW_PATHS (folders
  separated by os.pathsep);
- regular files (no FIFO, device, folder, or file of /proc or /sys, which
  say they are regular: whatever folders are allowed), of at most
  PYCL_RENDER_MAX_FILE_BYTES bytes (default 2 GiB, a 50M-triangle OBJ).
Scene files themselves are named by the user and may be anywhere; they are
read as regular files of at most MAX_SCENE_BYTES.
"""

from __future__ import annotations

import os
import stat
from dataclasses import dataclass
from pathlib import Path

from .text import is_count, quoted

ALLOW_PATHS_ENV = "PYCL_RENDER_ALLOW_PATHS"
MAX_FILE_BYTES_ENV = "PYCL_RENDER_MAX_FILE_BYTES"
DEFAULT_MAX_FILE_BYTES = 2 << 30
MAX_SCENE_BYTES = 16 << 20  # a scene file of its own (its meshes are separate files)


class ReadError(ValueError):
    """A file a scene names may not or cannot be read; the message says why
    (the caller adds the file and key)."""


def read_regular(path: Path, max_bytes: int, limit_name: str = MAX_FILE_BYTES_ENV,
                 roots: tuple[Path, ...] = ()) -> bytes:
    """The bytes of `path` if it is a regular file of at most `max_bytes`.
    Opened without blocking (a FIFO would wait for a writer forever) and
    checked on the open file, so what is read is what was checked; with
    `roots`, the open file must also lie inside one of them (where the OS
    tells an open file's path: a folder swapped for a symlink after the
    check is caught)."""
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0) | \
        getattr(os, "O_CLOEXEC", 0)
    fd = os.open(path, flags)
    try:
        if roots and os.path.isdir("/proc/self/fd"):
            opened = Path(os.path.realpath(f"/proc/self/fd/{fd}"))
            if not any(opened.is_relative_to(root) for root in roots):
                raise ReadError("outside the allowed folders once opened")
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode) or info.st_dev in _pseudo_devices():
            raise ReadError("not a regular file")
        if info.st_size > max_bytes:
            raise ReadError(f"{info.st_size} bytes, more than the limit of {max_bytes} "
                            f"({limit_name})")
        chunks, total = [], 0
        while True:  # also bounded for files whose size stat does not tell
            chunk = os.read(fd, min(1 << 24, max_bytes + 1 - total))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
            if total > max_bytes:
                raise ReadError(f"more than the limit of {max_bytes} bytes ({limit_name})")
        if total != info.st_size:  # a kernel's file (procfs, sysfs, debugfs) or one being written
            raise ReadError(f"not a regular file (read {total} bytes of the {info.st_size} its "
                            "size says)")
        return b"".join(chunks)
    finally:
        os.close(fd)


def _pseudo_devices() -> set[int]:
    """The devices of the kernel's own file systems, whose files say they
    are regular (/proc/self/environ, /sys/...) but are not."""
    devices = set()
    for folder in ("/proc", "/sys"):
        try:
            if os.path.ismount(folder):
                devices.add(os.stat(folder).st_dev)
        except OSError:
            pass
    return devices


@dataclass(frozen=True)
class ReadPolicy:
    """Where a scene's files may be (besides the scene's own tree) and how big."""

    allowed: tuple[Path, ...] = ()  # resolved on construction
    max_bytes: int = DEFAULT_MAX_FILE_BYTES

    def __post_init__(self):
        object.__setattr__(self, "allowed", tuple(Path(p).resolve() for p in self.allowed))

    @classmethod
    def from_env(cls, allow: list[str] | tuple[str, ...] = (),
                 environ: dict | None = None) -> ReadPolicy:
        """The policy of PYCL_RENDER_ALLOW_PATHS and PYCL_RENDER_MAX_FILE_BYTES,
        widened by `allow` (the --allow-path folders)."""
        environ = os.environ if environ is None else environ
        folders = [*filter(None, environ.get(ALLOW_PATHS_ENV, "").split(os.pathsep)), *allow]
        max_bytes = DEFAULT_MAX_FILE_BYTES
        text = environ.get(MAX_FILE_BYTES_ENV)
        if text:
            if not is_count(text.strip()):
                raise ValueError(f"{MAX_FILE_BYTES_ENV}: must be a number of bytes, "
                                 f"got {quoted(text)}")
            max_bytes = int(text)
        return cls(tuple(Path(f) for f in folders), max_bytes)

    def roots(self, base_dir: Path) -> tuple[Path, ...]:
        return (base_dir.resolve(), *self.allowed)

    def resolve(self, path: Path, base_dir: Path) -> Path:
        """The real path of `path` (relative to `base_dir`) if a scene in
        `base_dir` may read it, else ReadError. Checked before the file is
        looked for, so a scene cannot learn whether files outside exist."""
        try:
            real = (base_dir / path).resolve()
        except (OSError, RuntimeError, ValueError):  # a symlink loop, a NUL byte, ...
            raise ReadError("not a usable path") from None
        if not any(real.is_relative_to(root) for root in self.roots(base_dir)):
            raise ReadError(f"outside the scene's folder {base_dir.resolve()} (allow a folder "
                            f"with --allow-path DIR or {ALLOW_PATHS_ENV})")
        return real

    def read(self, path: Path, base_dir: Path) -> bytes:
        """The file's bytes (ReadError, FileNotFoundError or OSError if not)."""
        return read_regular(self.resolve(path, base_dir), self.max_bytes,
                            roots=self.roots(base_dir))
