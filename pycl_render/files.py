"""What a scene can make the renderer read.

A scene names other files (meshes today, textures later). Scenes may come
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

import contextlib
import hashlib
import os
import re
import secrets
import signal
import socket
import stat
import time
from dataclasses import dataclass
from pathlib import Path

from .errors import OutputError

# The signals that stop a batch (cli.main) and that writing a file holds back
# (image.atomic_file). SIGHUP: the terminal closed, or `kill -HUP`; `nohup`
# sets it ignored, and stays so.
STOP_SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP")
                     if hasattr(signal, name))

try:
    import fcntl
except ImportError:  # not on Windows: the PID in a temporary's name is all there is
    fcntl = None

ALLOW_PATHS_ENV = "PYCL_RENDER_ALLOW_PATHS"
MAX_FILE_BYTES_ENV = "PYCL_RENDER_MAX_FILE_BYTES"
DEFAULT_MAX_FILE_BYTES = 2 << 30
MAX_SCENE_BYTES = 16 << 20  # a scene file of its own (its meshes are separate files)


class ReadError(ValueError):
    """A file a scene names may not or cannot be read; the message says why
    (the caller adds the file and key)."""


def quoted(text: str, limit: int = 40) -> str:
    """`text` as a short, escaped token for a message: at most `limit`
    characters inside the quotes (escaped first, then cut), so no control
    character or escape sequence reaches a terminal."""
    escaped = ascii(str(text))[1:-1]
    return "'" + (escaped if len(escaped) <= limit else escaped[:limit] + "...") + "'"


def printable(text: str) -> str:
    """`text` whole, with every non-printable character escaped: lines
    that quote names from files or folders (a render farm's, not the
    user's) never reach a terminal as a control sequence."""
    return "".join(c if c.isprintable() else ascii(c)[1:-1] for c in str(text))


def display(text: str, limit: int = 40) -> str:
    """`text` as written when it is short and printable, else `quoted`."""
    text = str(text)
    return text if text.isprintable() and len(text) <= limit else quoted(text, limit)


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
            if not text.strip().isdigit():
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


# Outputs are written under a temporary name beside them and renamed
# (image.atomic_file). The name says whose it is, `.<name>.<pid>-<host>-<random>.tmp`,
# and its writer holds a lock on it (flock: it dies with the process, however
# the process dies, and network file systems share it between machines), so
# a later run into the folder can tell a killed writer's leftover from a file
# another run is still writing.
_TEMPORARY = re.compile(r"\.(?P<name>.+)\.(?P<pid>\d{1,10})-(?P<host>[0-9a-f]{8})-[0-9a-f]{8}\.tmp")
TEMPORARY_EXTRA_BYTES = len(".." + "9" * 10 + "-" + "0" * 8 + "-" + "0" * 8 + ".tmp")
# A writer takes its lock just after creating the file, and lets go just
# before the rename: a file this young may be in either gap, so it is left.
STALE_AFTER_S = 2.0


def _host_tag() -> str:
    return hashlib.sha1(socket.gethostname().encode(errors="surrogateescape")).hexdigest()[:8]


def create_temporary(path: Path) -> tuple[int, Path]:
    """A new file to write beside `path`, under a temporary name of this
    process, locked while the file descriptor is open: (fd, its path)."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0) | \
        getattr(os, "O_CLOEXEC", 0)
    # A long name is cut in the temporary's: any name the file system takes can be written.
    name = os.fsdecode(os.fsencode(path.name)[:_name_max(path.parent) - TEMPORARY_EXTRA_BYTES])
    for _ in range(16):
        tmp = path.parent / f".{name}.{os.getpid()}-{_host_tag()}-{secrets.token_hex(4)}.tmp"
        try:
            fd = os.open(tmp, flags, 0o666)
        except FileExistsError:
            continue
        except OSError as exc:
            raise OutputError(f"{path}: cannot write: {exc.strerror or exc}") from None
        if fcntl is not None:
            with contextlib.suppress(OSError):  # no locks there: the PID in the name tells
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return fd, tmp
    raise OutputError(f"{path}: cannot write: no free temporary name in {path.parent}")


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # another user's process, or no such call: alive as far as we know
        return True
    return True


def _temporary_in_use(path: Path, pid: int, host: str) -> bool:
    """Whether a live process may still write the temporary file `path`
    (of process `pid` on the machine tagged `host`)."""
    if host == _host_tag() and pid == os.getpid():
        return True
    try:
        if time.time() - os.lstat(path).st_mtime < STALE_AFTER_S:
            return True
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) |
                     getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    except OSError:  # gone already, or not ours to open
        return True
    try:
        if fcntl is None:
            raise OSError("no flock")
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    except OSError:  # a file system without locks: only this machine's PIDs can be checked
        return host != _host_tag() or _pid_alive(pid)
    finally:
        os.close(fd)
    return False


def remove_stale_temporaries(folder: Path) -> list[Path]:
    """Remove the temporary files in `folder` that their writers left when
    killed (SIGKILL, a crash, a lost machine): those of our naming whose
    writer no longer holds its lock. Returns the paths removed."""
    removed = []
    try:
        entries = list(os.scandir(folder))
    except OSError:  # no such folder yet, or unreadable: nothing of ours in it
        return removed
    for entry in entries:
        match = _TEMPORARY.fullmatch(entry.name)
        if match is None or not entry.is_file(follow_symlinks=False):
            continue
        path = Path(entry.path)
        if not _temporary_in_use(path, int(match["pid"]), match["host"]):
            with contextlib.suppress(OSError):
                path.unlink()
                removed.append(path)
    return removed


def _name_max(folder: Path) -> int:
    """The longest file name, in bytes, that the file system of `folder`
    (or of its nearest existing parent) takes."""
    for existing in (folder, *folder.parents):
        try:
            return os.pathconf(existing, "PC_NAME_MAX")
        except (OSError, ValueError, AttributeError):  # not there (yet), or no pathconf
            continue
    return 255


def name_too_long(path: Path, folder: bool = False) -> str | None:
    """Why an output file at `path` (or with `folder`, a directory to write
    into) cannot be made: its name or a folder's longer than the file
    system allows ('File name too long' only once it renders); else None."""
    limit = _name_max(path if folder else path.parent)
    for part in path.parts if folder else path.parent.parts:
        if len(os.fsencode(part)) > limit:
            return f"the folder name {quoted(part, 40)} is longer than this file system " \
                   f"allows ({len(os.fsencode(part))} bytes, at most {limit})"
    if folder:
        return None
    size = len(os.fsencode(path.name))
    if size > limit:
        return f"the file name is longer than this file system allows ({size} bytes, at " \
               f"most {limit})"
    return None
