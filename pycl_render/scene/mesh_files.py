"""A scene's mesh files, each read, parsed and warned about once however
many objects name it, and the memory of placing every object checked
before the first is placed.

A scene of 10,000 objects naming one OBJ parses it once. Its warnings
(the reader's, degenerate faces dropped, ...) are shown once, saying how
many objects use the file. Before any object is placed, the memory that
all of them hold once placed (meshes.load.placed_bytes each), the parsed
files, and the largest placing's transient peak are summed and checked
against the memory available: a scene that cannot fit is refused in one
line with its estimate, within the time one parse of each file takes.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

from ..resources import available_host_bytes, gib

if TYPE_CHECKING:
    from ..meshes.arrays import MeshArrays


def placement_count(table: dict) -> int:
    """How many times a mesh object's table places its mesh: one an entry of
    its `transforms` (instances), else once (a bad `transforms` is the
    object's own reading's to say)."""
    transforms = table.get("transforms")
    return len(transforms) if isinstance(transforms, list) else 1


class MeshFiles:
    """The mesh files of one scene being read by `reader`."""

    def __init__(self, reader):
        self.reader = reader  # sections.SceneReader: its files, base_dir, fail and warnings
        self._parsed: dict[str, MeshArrays] = {}
        self._uses: dict[str, int] = {}     # objects that name each file
        self._warned: set[tuple[str, str]] = set()  # (file, warning) already shown

    @staticmethod
    def key(file: str) -> str:
        """One name per file however the scene spells it ("a.obj", "./a.obj")."""
        return os.path.normpath(file.replace("\\", "/"))

    def plan(self, tables: list[tuple[str, dict]]) -> None:
        """Parse the file of each mesh object of `tables` ((key path, table)),
        each file once, then refuse the scene (SceneError naming `objects`)
        when placing them all would take more memory than is available."""
        from ..meshes.load import PEAK_BYTES_PER_TRIANGLE, placed_bytes

        held, peak, triangles, placements = 0, 0, 0, 0
        for path, table in tables:
            file = table.get("file")
            if not isinstance(file, str) or not file:
                continue  # the object's own reading says why
            parsed = self.parsed(file, path)
            placed = placement_count(table)
            self._uses[self.key(file)] = self._uses.get(self.key(file), 0) + placed
            held += placed_bytes(parsed, table.get("smooth")) * placed
            peak = max(peak, PEAK_BYTES_PER_TRIANGLE * len(parsed.faces))
            triangles += len(parsed.faces) * placed
            placements += placed
        files = sum(_array_bytes(parsed) for parsed in self._parsed.values())
        need, available = held + peak + files, available_host_bytes()
        if available is not None and need > available:
            raise self.reader.fail("objects", f"its {placements:,} meshes place {triangles:,} "
                                              f"triangles, which need about {gib(need)} once "
                                              f"loaded, more than the {gib(available)} of "
                                              "memory available")

    def parsed(self, file: str, path: str) -> MeshArrays:
        """The parsed file the mesh object at `path` names (read once)."""
        from ..meshes.arrays import MeshError
        from ..meshes.formats import peak_bytes_per_file_byte
        from ..meshes.load import read_mesh

        key = self.key(file)
        if key not in self._parsed:
            files = self.reader.files
            peak = peak_bytes_per_file_byte(file)
            data = files.read_mesh(file, f"{path}.file", peak)
            try:
                self._parsed[key] = read_mesh(self.reader.base_dir / file, data,
                                              files.sibling_reader(file, len(data), peak))
            except MeshError as exc:
                raise self.reader.fail(f"{path}.file", str(exc)) from None
        return self._parsed[key]

    def warn(self, file: str, where: str, warning: str) -> None:
        """`where: warning`, once per file, saying how many objects use the
        file (plan counted them)."""
        key = (self.key(file), warning)
        if key in self._warned:
            return
        self._warned.add(key)
        uses = self._uses.get(self.key(file), 1)
        suffix = f" (in each of the {uses:,} objects that use it)" if uses > 1 else ""
        self.reader.warnings.append(f"{where}: {warning}{suffix}")


def _array_bytes(parsed: MeshArrays) -> int:
    return sum(a.nbytes for a in vars(parsed).values() if hasattr(a, "nbytes") and
               getattr(a, "base", None) is None)

