"""The materials OBJ files bring (`mtllib`, `usemtl`), added to the scene's
one material table: each library read once, each of its materials added
once however many meshes use it, so the device sees one table.

A mesh without a scene `material` takes its faces' materials from its
file; faces before any `usemtl`, and faces whose material cannot be found
(a missing library, an unknown name: warnings naming the file and line),
take the default material (the format's defaults: diffuse 0.8 grey). A
mesh with a scene `material` uses it for every face, and its file's
libraries are not read.
"""

from __future__ import annotations

from pathlib import PurePosixPath
from typing import TYPE_CHECKING

import numpy as np

from .errors import SceneError
from .files import display, quoted
from .mtl import MtlLibrary, parse_mtl
from .textures import MAX_SCENE_TEXELS, Texture, TextureError, decode

if TYPE_CHECKING:
    from .obj import MeshData

DEFAULT_NAME = "(default)"


class FileMaterials:
    """One scene's materials from OBJ files, numbered after its own `first` ones."""

    def __init__(self, reader, first: int, material_type):
        self.reader = reader  # scene._Reader: read_file (through the ReadPolicy), warnings
        self.first = first
        self.material_type = material_type  # scene.Material (scene.py imports this module)
        self._added: list = []
        self._index: dict[tuple[str, str], int] = {}    # (library, name) -> material index
        self._libraries: dict[str, MtlLibrary | None] = {}
        self._textures: list[Texture] = []
        self._texture_index: dict[str, int] = {}  # file -> index, -1 when unusable

    def added(self) -> tuple:
        return tuple(self._added)

    def textures(self) -> tuple[Texture, ...]:
        return tuple(self._textures)

    def _add(self, key: tuple[str, str], material) -> int:
        if key not in self._index:
            self._added.append(material)
            self._index[key] = self.first + len(self._added) - 1
        return self._index[key]

    def default(self) -> int:
        return self._add(("", DEFAULT_NAME), self.material_type(DEFAULT_NAME))

    def faces(self, file: str, path: str, mesh: MeshData) -> np.ndarray:
        """(T,) int32 material indices of the mesh's faces."""
        where = f"{self.reader.source}: {path}.file: {display(file)}"
        folder = PurePosixPath(file.replace("\\", "/")).parent
        libraries = []
        for name, line in mesh.obj.mtllibs:
            library_file = str(folder / name.replace("\\", "/"))
            if library_file not in self._libraries:
                self._libraries[library_file] = self._read(library_file, path)
            library = self._libraries[library_file]
            if library is None:
                self.reader.warnings.append(
                    f"{where}: line {line}: mtllib {quoted(name)}: cannot be read (see above); "
                    "its materials render as the default")
            else:
                libraries.append((library_file, library))
        lookup = np.empty(len(mesh.obj.material_names) + 1, np.int32)
        lookup[-1] = self.default()  # faces before any usemtl (index -1)
        for k, (name, line) in enumerate(zip(mesh.obj.material_names, mesh.obj.material_lines,
                                             strict=True)):
            found = next(((f, lib.materials[name]) for f, lib in libraries
                          if name in lib.materials), None)
            if found is None:
                libs = ", ".join(display(f) for f, _ in libraries) or "no mtllib read"
                self.reader.warnings.append(
                    f"{where}: line {line}: usemtl {quoted(name)}: no such material ({libs}); "
                    "its faces render in the default material")
                lookup[k] = lookup[-1]
                continue
            library_file, m = found
            key = (library_file, name)
            if key not in self._index:
                # illum 0 draws its colour unlit, and no texture (spec): none read
                texture = self._texture(library_file, m.map_kd, m.map_kd_line, path) \
                    if m.map_kd and m.illum != 0 else -1
                self._add(key, self.material_type(f"{library_file}:{name}", **m.phong(),
                                                  texture=texture))
            lookup[k] = self._index[key]
        return lookup[mesh.face_material if mesh.face_material is not None else
                      np.full(len(mesh.corners), -1)]

    def _texture(self, library_file: str, file: str, line: int, path: str) -> int:
        """The index of the texture `file` (relative to the library's folder)
        names, or -1 (with a warning) when it cannot be read or decoded."""
        texture_file = str(PurePosixPath(library_file.replace("\\", "/")).parent /
                           file.replace("\\", "/"))
        if texture_file not in self._texture_index:
            index = -1
            try:
                data = self.reader.read_file(texture_file, f"{path}.file")
                texture = decode(data, texture_file)
                held = sum(t.width * t.height for t in self._textures)
                if held + texture.width * texture.height > MAX_SCENE_TEXELS:
                    raise TextureError(f"the scene's textures would pass {MAX_SCENE_TEXELS:,} "
                                       "texels in all")
                self._textures.append(texture)
                index = len(self._textures) - 1
            except SceneError as exc:
                self.reader.warnings.append(f"{exc}; {display(library_file)}: line {line}: "
                                            "map_Kd is ignored")
            except TextureError as exc:
                self.reader.warnings.append(
                    f"{self.reader.source}: {path}.file: {display(library_file)}: line {line}: "
                    f"map_Kd {quoted(file)}: {exc}; ignored")
            self._texture_index[texture_file] = index
        return self._texture_index[texture_file]

    def _read(self, library_file: str, path: str) -> MtlLibrary | None:
        try:
            data = self.reader.read_file(library_file, f"{path}.file")
        except SceneError as exc:
            self.reader.warnings.append(str(exc))
            return None
        library = parse_mtl(data, display(library_file))
        self.reader.warnings += [f"{self.reader.source}: {w}" for w in library.warnings]
        return library
