"""The materials mesh files bring, added to the scene's one material table:
OBJ's from its MTL libraries (`mtllib`, `usemtl`), glTF's from the file
itself (meshes/gltf.py maps them to Phong). Each library read once, each
material (and each texture) added once however many meshes use it, so the
device sees one table.

A mesh without a scene `material` takes its faces' materials from its
file; faces before any `usemtl`, and faces whose material cannot be found
(a missing library, an unknown name: warnings naming the file and line),
take the default material (the format's defaults: diffuse 0.8 grey). A
mesh with a scene `material` uses it for every face, and its file's
libraries are not read. Warnings of one kind are shown CappedWarnings.SHOWN
times, then counted in one line: a file of 10k unknown names warns in a
few lines, not 10k.
"""

from __future__ import annotations

from pathlib import PurePosixPath
from typing import TYPE_CHECKING

import numpy as np

from ..errors import SceneError
from ..limits import MAX_COLOUR
from ..meshes.arrays import without_map
from ..meshes.mtl import ALPHA_CUTOFF, MAP_STATEMENTS, CappedWarnings, MtlLibrary, parse_mtl
from ..meshes.textures import MAX_SCENE_TEXELS, Texture, TextureError, decode
from ..text import display, quoted
from .model import IDENTITY_UV, MAP_SLOTS, TextureMap

if TYPE_CHECKING:
    from ..meshes.load import PlacedMesh

DEFAULT_NAME = "(default)"
WHITE_NAME = "(vertex colours)"
MTL_WARNINGS_SHOWN = 20  # of all the scene's libraries together


class FileMaterials:
    """One scene's materials from mesh files, numbered after its own `first` ones."""

    def __init__(self, reader, first: int, material_type):
        self.reader = reader  # sections.SceneReader: read_file (through the ReadPolicy), warnings
        self.first = first
        self.material_type = material_type  # model.Material (sections.py imports this module)
        self._added: list = []
        self._index: dict[tuple[str, str], int] = {}    # (library, name) -> material index
        self._libraries: dict[str, MtlLibrary | None] = {}
        self._textures: list[Texture] = []
        self._texture_index: dict[str, int] = {}  # file -> index, -1 when unusable
        self._texels_held = 0  # of self._textures, kept as they are added
        self._warnings = CappedWarnings(reader)

    def added(self) -> tuple:
        return tuple(self._added)

    def textures(self) -> tuple[Texture, ...]:
        return tuple(self._textures)

    def unmoved_faces(self, face_material: np.ndarray) -> np.ndarray:
        """(T,) bool: the faces whose material maps texture coordinates by a
        matrix that is not whole numbers (a rotation, a scale of 0.5), where
        moving the coordinates by whole numbers (meshes/load.py) would move
        the lookup: they keep the file's coordinates."""
        table = np.zeros(self.first + len(self._added) + 1, bool)  # [-1]: none
        for k, material in enumerate(self._added):
            table[self.first + k] = any(not m.moves_whole for _, m in material.maps)
        return table[face_material]

    def shading_maps(self, face_material: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(T,) the texture coordinates (0, 1) each face's normal map reads,
        -1 for a face without one; (T, 6) that map's transform (the
        identity without); and (T,) bool whether the face has a bump map."""
        sets = np.full(self.first + len(self._added) + 1, -1)  # [-1]: none
        transforms = np.tile(np.array(IDENTITY_UV), (len(sets), 1))
        bumps = np.zeros(len(sets), bool)
        for k, material in enumerate(self._added):
            normal = material.map("normal")
            if normal is not None:
                sets[self.first + k] = normal.uv_set
                transforms[self.first + k] = normal.transform
            bumps[self.first + k] = material.map("bump") is not None
        return sets[face_material], transforms[face_material], bumps[face_material]

    def _add(self, key: tuple[str, str], material) -> int:
        if key not in self._index:
            self._added.append(material)
            self._index[key] = self.first + len(self._added) - 1
        return self._index[key]

    def default(self) -> int:
        return self._add(("", DEFAULT_NAME), self.material_type(DEFAULT_NAME))

    def white(self) -> int:
        """The material of a mesh whose file brings vertex colours and no
        materials: white, so that the colours are its colours."""
        return self._add(("", WHITE_NAME), self.material_type(WHITE_NAME, (1.0,) * 3, (1.0,) * 3))

    def faces(self, file: str, path: str, mesh: PlacedMesh) -> np.ndarray:
        """(T,) int32 material indices of the mesh's faces."""
        if mesh.file.materials:
            return self._brought(file, path, mesh)
        where = f"{self.reader.source}: {path}.file: {display(file)}"
        folder = PurePosixPath(file.replace("\\", "/")).parent
        libraries: dict[str, MtlLibrary] = {}  # each once, however many lines name it
        for name, line in mesh.file.mtllibs:
            library_file = str(folder / name.replace("\\", "/"))
            if library_file not in self._libraries:
                self._libraries[library_file] = self._read(library_file, path)
            library = self._libraries[library_file]
            if library is None:
                self._warnings.add(
                    "mtllib", f"{where}: line {line}: mtllib {quoted(name)}: cannot be read (see "
                              "above); its materials render as the default",
                    lambda n, where=where: f"{where}: and {n:,} more mtllib lines that cannot be "
                                           "read (their materials render as the default)")
            else:
                libraries.setdefault(library_file, library)
        defined: dict[str, tuple[str, object]] = {}  # the first library that defines a name wins
        for library_file, library in libraries.items():
            for name, m in library.materials.items():
                defined.setdefault(name, (library_file, m))
        lookup = np.empty(len(mesh.file.material_names) + 1, np.int32)
        lookup[-1] = -1  # faces before any usemtl: the default, if any face has none
        for k, (name, line) in enumerate(zip(mesh.file.material_names, mesh.file.material_lines,
                                             strict=True)):
            found = defined.get(name)
            if found is None:
                self._warnings.add(
                    "usemtl", f"{where}: line {line}: usemtl {quoted(name)}: no such material "
                              f"({_listed(libraries)}); its faces render in the default material",
                    lambda n, where=where: f"{where}: and {n:,} more usemtl names with no such "
                                           "material (their faces render in the default material)")
                lookup[k] = -1  # the default material
                continue
            library_file, m = found
            key = (library_file, name)
            if key not in self._index:
                phong, maps = self._mtl_maps(library_file, m, path)
                self._add(key, self.material_type(f"{library_file}:{name}", **phong, maps=maps))
            lookup[k] = self._index[key]
        return self._per_face(lookup, mesh)

    def _mtl_maps(self, library_file: str, m, path: str) -> tuple[dict, tuple]:
        """The Phong keys and texture maps of an MTL material; a map whose
        texture cannot be used is left out (a warning), and an emission map
        so left out takes the emission with it: the map says where the
        surface glows, and Ke alone would light all of it."""
        phong = m.phong()
        if m.illum == 0:  # illum 0 draws its colour unlit, and no map (spec)
            return phong, ()
        maps = []
        for slot, ref in m.maps.items():
            index = self._texture(library_file, ref, path)
            if index >= 0:
                channel = ref.channel
                if channel == "auto":  # map_d: the image's alpha, else its luminance
                    channel = "a" if self._textures[index].has_alpha else "l"
                maps.append((slot, TextureMap(index, ref.transform, channel, scale=ref.scale)))
            elif slot == "emission":
                phong["emission"] = (0.0, 0.0, 0.0)
        if any(slot == "alpha" for slot, _ in maps):  # a cutout: d times the map's value
            phong.update(alpha=m.dissolve, alpha_cutoff=ALPHA_CUTOFF)
        return phong, _in_slot_order(maps)

    def _brought(self, file: str, path: str, mesh: PlacedMesh) -> np.ndarray:
        """(T,) int32 material indices of a mesh whose file brings its
        materials (glTF): each added once per file, its textures too."""
        lookup = np.empty(len(mesh.file.materials) + 1, np.int32)
        lookup[-1] = -1  # primitives without a material: the default, if there are any
        for k, m in enumerate(mesh.file.materials):
            key = (file, m.name)
            if key not in self._index:
                phong = self._in_range(m, file, path)
                maps = []
                for slot, texture in m.maps:
                    index = self._brought_texture(file, texture, f"{display(m.name)} "
                                                  f"{without_map(slot)}", path)
                    if index >= 0:
                        maps.append((slot, TextureMap(index, texture.transform,
                                                      texture.channel, texture.uv_set,
                                                      texture.scale)))
                    elif slot == "emission":  # as for MTL: the map masks the factor
                        phong["emission"] = (0.0, 0.0, 0.0)
                cutout = {}  # a constant alpha at or over its cutoff cuts nothing: no test
                if m.alpha_cutoff > 0 and (m.alpha < m.alpha_cutoff or "alpha" in dict(maps) or
                                           mesh.file.colours is not None):
                    cutout = {"alpha": m.alpha, "alpha_cutoff": m.alpha_cutoff}
                self._add(key, self.material_type(f"{file}:{m.name}", **phong,
                                                  maps=_in_slot_order(maps),
                                                  roughness=m.roughness, **cutout))
            lookup[k] = self._index[key]
        return self._per_face(lookup, mesh)

    def _in_range(self, material, file: str, path: str) -> dict:
        """Its Phong keys, the emission clamped to [0, MAX_COLOUR] (glTF's
        emissiveFactor times its emissiveStrength may be negative or past
        it) with a warning, as MTL colours are: the spec's colours stay
        finite and >= 0 in every renderer."""
        phong = material.phong()
        emission = tuple(min(max(c, 0.0), MAX_COLOUR) for c in phong["emission"])
        if emission != tuple(phong["emission"]):
            self._warnings.add("colour", f"{self.reader.source}: {path}.file: {display(file)}: "
                                         f"{display(material.name)}: emission outside "
                                         f"[0, {MAX_COLOUR:g}]: clamped", self._more_colours)
        return {**phong, "emission": emission}

    def _more_colours(self, n: int) -> str:
        return f"{self.reader.source}: and {n:,} more materials whose emission was clamped"

    def _brought_texture(self, file: str, texture, consequence: str, path: str) -> int:
        """The index of a texture a mesh file's material names (its image's
        bytes, read by the file's reader under the scene's read policy), or
        -1 with a warning, as for an MTL map."""
        key = f"{file}#{texture.key}"  # an image several materials share: once
        if key not in self._texture_index:
            index = -1
            where = f"{self.reader.source}: {path}.file: {display(file)}: {texture.name}"
            try:
                index = self._register(decode(texture.image, key, where))
            except TextureError as exc:
                self._warnings.add("texture", f"{where}: {exc}; {consequence}",
                                   self._more_textures)
            self._texture_index[key] = index
        return self._texture_index[key]

    def _register(self, texture: Texture) -> int:
        """Its index among the scene's textures; TextureError past the scene's texel cap."""
        if self._texels_held + texture.width * texture.height > MAX_SCENE_TEXELS:
            raise TextureError(f"the scene's textures would pass {MAX_SCENE_TEXELS:,} texels in "
                               "all")
        self._texels_held += texture.width * texture.height
        self._textures.append(texture)
        return len(self._textures) - 1

    def _texture(self, library_file: str, ref, path: str) -> int:
        """The index of the texture an MTL map names (its file relative to
        the library's folder), or -1 (with a warning) when it cannot be read
        or its header is unusable. Its pixels are decoded when a render
        needs them."""
        texture_file = str(PurePosixPath(library_file.replace("\\", "/")).parent /
                           ref.file.replace("\\", "/"))
        if texture_file not in self._texture_index:
            index = -1
            where = (f"{self.reader.source}: {path}.file: {display(library_file)}: line "
                     f"{ref.line}: {ref.statement} {quoted(ref.file)}")
            consequence = without_map(MAP_STATEMENTS[ref.statement])
            except_note = f"{ref.statement} is ignored (its material {consequence})"
            try:
                data = self.reader.read_file(texture_file, f"{path}.file")
                index = self._register(decode(data, texture_file, where))
            except SceneError as exc:
                self._warnings.add("texture", f"{exc}; {display(library_file)}: line "
                                              f"{ref.line}: {except_note}", self._more_textures)
            except TextureError as exc:
                self._warnings.add("texture", f"{where}: {exc}; {except_note}",
                                   self._more_textures)
            self._texture_index[texture_file] = index
        return self._texture_index[texture_file]

    def _more_textures(self, n: int) -> str:
        return (f"{self.reader.source}: and {n:,} more textures that cannot be used (their "
                "materials render untextured)")

    def _more_mtl(self, n: int) -> str:
        return f"{self.reader.source}: and {n:,} more warnings from material libraries"

    def _more_libraries(self, n: int) -> str:
        return f"{self.reader.source}: and {n:,} more material libraries that cannot be read"

    def _read(self, library_file: str, path: str) -> MtlLibrary | None:
        try:
            data = self.reader.read_file(library_file, f"{path}.file")
        except SceneError as exc:
            self._warnings.add("library", str(exc), self._more_libraries)
            return None
        library = parse_mtl(data, display(library_file))
        for warning in library.warnings:  # many libraries: a few lines in all, too
            self._warnings.add("mtl", f"{self.reader.source}: {warning}", self._more_mtl,
                               shown=MTL_WARNINGS_SHOWN)
        return library


    def _per_face(self, lookup: np.ndarray, mesh: PlacedMesh) -> np.ndarray:
        """(T,) the material index of each face: `lookup` of its file's
        material index, whose last entry serves the faces without one (-1);
        -1 in `lookup` is the default material, added to the table only
        when some face takes it (so the `material` pass's ids are the
        table's, with no entry no face uses)."""
        faces = lookup[mesh.face_material if mesh.face_material is not None else
                       np.full(len(mesh.corners), -1)]
        bare = faces < 0
        if bare.any():
            faces[bare] = self.default()
        return faces


def _in_slot_order(maps: list) -> tuple:
    return tuple(sorted(maps, key=lambda item: MAP_SLOTS.index(item[0])))


def _listed(libraries: dict, shown: int = 3) -> str:
    names = [display(f) for f in list(libraries)[:shown]]
    if len(libraries) > shown:
        names.append(f"and {len(libraries) - shown:,} more")
    return ", ".join(names) or "no mtllib read"

