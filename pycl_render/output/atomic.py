"""Files that appear whole or not at all: written under a temporary name
beside their place and renamed, with the signals that would stop a batch
held back while the rename and the clean-up happen. Outputs, device caches
and reports are all written this way.

Temporary files are named `.<name>.<pid>-<host>-<random>.tmp` and locked by
their writer (flock: it dies with the process, however the process dies,
and network file systems share it between machines), so a later run into
the folder can tell a killed writer's leftover from a file another run is
still writing (`remove_stale_temporaries`).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import re
import secrets
import signal
import socket
import threading
import time
from pathlib import Path

from ..errors import OutputError
from ..text import quoted

# The signals that stop a batch (cli.main) and that writing a file holds back
# (atomic_file). SIGHUP: the terminal closed, or `kill -HUP`; `nohup`
# sets it ignored, and stays so.
STOP_SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP")
                     if hasattr(signal, name))

try:
    import fcntl
except ImportError:  # not on Windows: the PID in a temporary's name is all there is
    fcntl = None

_TEMPORARY = re.compile(r"\.(?P<name>.+)\.(?P<pid>\d{1,10})-(?P<host>[0-9a-f]{8})-[0-9a-f]{8}\.tmp")
TEMPORARY_EXTRA_BYTES = len(".." + "9" * 10 + "-" + "0" * 8 + "-" + "0" * 8 + ".tmp")
# A writer takes its lock just after creating the file, and lets go just
# before the rename: a file this young may be in either gap, so it is left.
STALE_AFTER_S = 2.0


@contextlib.contextmanager
def interrupts_held():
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
def atomic_file(path: str | Path):
    """A binary file to write, under a temporary name beside `path`; renamed
    over `path` when the block ends without an error, removed otherwise:
    readers see the old file or the complete new one, and no interrupt
    (Ctrl-C, SIGTERM) leaves the temporary file behind.

    The file gets the usual mode, 0666 less the umask, applied by the OS as it
    creates the file (reading the umask means setting it, which races
    between threads).
    """
    path = Path(path)
    fd = tmp = None
    try:
        with interrupts_held():
            fd, tmp = create_temporary(path)  # as remove_stale_temporaries expects
        with os.fdopen(fd, "wb") as f:
            fd = None  # the file object closes it now
            f.temporary = tmp  # for a writer that opens the file by name (OpenEXR's)
            yield f
        os.replace(tmp, path)
    except BaseException as exc:
        with interrupts_held():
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
