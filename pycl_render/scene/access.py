"""The files a scene names, read under its read policy (files.ReadPolicy)
and its memory bound: a mesh file, and the files a mesh file names in
turn (a glTF's buffers and images, an MTL's textures), each checked before
the memory its reader takes is spent."""

from __future__ import annotations

from pathlib import Path

from ..files import ReadError, ReadPolicy
from ..resources import available_host_bytes, gib
from ..text import display, quoted
from .reads import KeyReads


class SceneFiles:
    """The files the scene of `reads` may read: inside `base_dir` (its
    file's folder) or where `policy` allows (default:
    ReadPolicy.from_env(), taken on the first read)."""

    def __init__(self, reads: KeyReads, base_dir: Path, policy: ReadPolicy | None):
        self.reads, self.base_dir, self.policy = reads, base_dir, policy

    def read(self, file: str, path: str) -> bytes:
        """The bytes of the file a scene names at key `path`, if it may read it."""
        fail = self.reads.fail
        if self.policy is None:
            try:
                self.policy = ReadPolicy.from_env()
            except ValueError as exc:
                raise fail(path, str(exc)) from None
        try:
            return self.policy.read(Path(file), self.base_dir)
        except FileNotFoundError:
            raise fail(path, f"{display(file)}: no such file") from None
        except ReadError as exc:
            raise fail(path, f"{display(file)}: {exc}") from None
        except OSError as exc:
            raise fail(path, f"{display(file)}: cannot read: {exc.strerror}") from None
        except ValueError:  # a lone surrogate in the name (ReadPolicy refuses NUL bytes)
            raise fail(path, f"{quoted(file)}: not a usable path") from None

    def read_mesh(self, file: str, path: str, peak: int) -> bytes:
        """The mesh file's bytes, refused (before its parse) when reading it
        takes more than the memory available at `peak` bytes per byte."""
        data = self.read(file, path)
        needed, available = len(data) * peak, available_host_bytes()
        if available is not None and needed > available:  # planned before it is spent
            raise self.reads.fail(path, f"{display(file)}: reading it needs about "
                                        f"{gib(needed)}, more than the {gib(available)} of "
                                        "memory available")
        return data

    def sibling_reader(self, file: str, read: int, peak: int):
        """The read_sibling of the mesh file `file` (meshes.formats.parse_mesh):
        the files it names (a glTF's buffers and images), relative to its
        folder, under the scene's read policy, so that `..` and absolute
        paths are checked as the scene's own are. Its parse takes `peak`
        bytes per byte read (the file's own `read` bytes and these): checked
        after each file is read, before that memory is spent."""
        folder = Path(file.replace("\\", "/")).parent
        held = read

        def read_sibling(relative: str) -> bytes:
            nonlocal held
            try:
                data = self.policy.read(folder / relative, self.base_dir)
            except ReadError:
                raise
            except ValueError:  # a lone surrogate in the uri (the policy refuses NUL bytes)
                raise ReadError("not a usable path") from None
            held += len(data)
            needed, available = held * peak, available_host_bytes()
            if available is not None and needed > available:
                raise ReadError(f"reading it with {display(file)} needs about {gib(needed)}, "
                                f"more than the {gib(available)} of memory available")
            return data

        return read_sibling
