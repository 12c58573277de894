"""Wavefront MTL material libraries -> the spec's Phong materials.

MTL is the Phong model: Ka, Kd, Ks and Ke are ka, kd, ks and Ke, and Ns the
shininess n (docs/scene-format.md, "Materials from OBJ files"). `illum` 0
is an unlit colour (Kd as emission), 1 diffuse only (no specular), 2 and up
Phong; the reflection and refraction of illum 3 to 10 are not rendered.
Transparency is not rendered either, only cutouts: `map_d` (times `d`)
below 0.5 cuts the surface out; `d` < 1 without it is a warning (the faces
stay opaque). `map_Kd`, `map_Ka`, `map_Ks`, `map_Ns`, `map_Ke` and
`map_d` name the textures of kd, ka, ks, n, Ke and the alpha, `norm` a
tangent-space normal map and `bump` (or `map_bump`) a height map (with
their `-o` and `-s` options, `-imfchan` for the scalar `map_Ns`, `map_d`
and bump maps, and `-bm` for the normal and bump maps' strength); other
maps are ignored. Each of
those cases is a warning, once per file and kind. A library never fails a
scene: a statement it cannot use is a warning naming its line (the first
few of each kind; the rest are counted in one line). Numbers are read as
C's strtod reads them.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field

from ..limits import MAX_COLOUR, MAX_MAP_SCALE
from ..text import quoted
from .obj import decode, logical_lines, parse_number, short

MAX_SHININESS = 1e6
SILENT = {"Ni", "Tf", "sharpness"}  # change nothing the model renders
# Texture options of map_* statements, with how many values follow each.
MAP_OPTIONS = {"-blendu": 1, "-blendv": 1, "-bm": 1, "-boost": 1, "-cc": 1, "-clamp": 1,
               "-imfchan": 1, "-mm": 2, "-o": 3, "-s": 3, "-t": 3, "-texres": 1}
# The maps read, and the material parameter (model.MAP_SLOTS) each gives.
MAP_STATEMENTS = {"map_Kd": "diffuse", "map_Ka": "ambient", "map_Ks": "specular",
                  "map_Ns": "shininess", "map_Ke": "emission", "map_d": "alpha",
                  "norm": "normal", "bump": "bump", "map_bump": "bump"}
# The maps whose -bm is their strength (a normal map's x and y factor, a
# bump map's height; past limits.MAX_MAP_SCALE the map is ignored).
SCALED_MAPS = ("normal", "bump")
ALPHA_CUTOFF = 0.5  # MTL has none: glTF's default, the middle of the range
# -imfchan's letters: r, g, b; m (matte) is the alpha channel; l luminance.
IMFCHAN = {"r": "r", "g": "g", "b": "b", "m": "a", "l": "l"}
MAX_TRANSFORM = 1e12  # of -o and -s values: beyond, a texture lookup's arithmetic overflows


class CappedWarnings:
    """Warnings added to `owner.warnings`: the first `shown` of each kind in
    full, then one line (kept up to date in place) that counts the rest."""

    SHOWN = 3

    def __init__(self, owner):
        self.owner = owner
        self._counts: dict[str, int] = {}
        self._summary_at: dict[str, int] = {}

    def add(self, kind: str, message: str, more: Callable[[int], str],
            shown: int | None = None) -> None:
        shown = self.SHOWN if shown is None else shown
        count = self._counts[kind] = self._counts.get(kind, 0) + 1
        warnings = self.owner.warnings
        if count <= shown:
            warnings.append(message)
        elif kind in self._summary_at:
            warnings[self._summary_at[kind]] = more(count - shown)
        else:
            self._summary_at[kind] = len(warnings)
            warnings.append(more(count - shown))


@dataclass(frozen=True)
class MtlMap:
    """One map statement: its file (relative to the library's folder), line,
    the -s and -o options as the affine map u' = su u + ou, v' = sv v + ov
    (model.TextureMap's six numbers), and the channel a scalar map reads."""

    file: str
    line: int
    transform: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0)
    channel: str = "l"
    statement: str = "map_Kd"
    scale: float = 1.0  # -bm of a normal or bump map


@dataclass
class MtlMaterial:
    name: str
    line: int
    ka: tuple[float, float, float] | None = None  # None: the scene default (= kd)
    kd: tuple[float, float, float] = (0.8, 0.8, 0.8)
    ks: tuple[float, float, float] = (0.0, 0.0, 0.0)
    ke: tuple[float, float, float] = (0.0, 0.0, 0.0)
    ns: float = 1.0
    illum: int = 2
    maps: dict[str, MtlMap] = field(default_factory=dict)  # slot -> its map
    dissolve: float = 1.0  # d (1 - Tr): with map_d, the factor its value multiplies
    dissolve_line: int = 0

    def unlit_emission(self) -> tuple[float, float, float]:
        """illum 0's emission, Ke + Kd, clamped to the colour limit."""
        return tuple(min(a + b, MAX_COLOUR) for a, b in zip(self.ke, self.kd, strict=True))

    def phong(self) -> dict:
        """The spec's material values: diffuse, ambient, specular, shininess, emission."""
        kd, ka = self.kd, self.ka if self.ka is not None else self.kd
        ks, ke = self.ks, self.ke
        if self.illum == 0:  # colour on, lighting off: the colour is all there is
            return {"diffuse": (0.0,) * 3, "ambient": (0.0,) * 3, "specular": (0.0,) * 3,
                    "shininess": self.ns, "emission": self.unlit_emission()}
        if self.illum == 1:
            ks = (0.0, 0.0, 0.0)
        return {"diffuse": kd, "ambient": ka, "specular": ks, "shininess": self.ns,
                "emission": ke}


@dataclass
class MtlLibrary:
    materials: dict[str, MtlMaterial] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)


def parse_mtl(data: bytes, name: str) -> MtlLibrary:
    """The materials of the library `name` (for messages) of bytes `data`."""
    library = MtlLibrary()
    log = CappedWarnings(library)
    warned: set[str] = set()

    def warn(lineno: int, message: str, kind: str, once: str | None = None) -> None:
        if once is not None:
            if once in warned:
                return
            warned.add(once)
        log.add(kind, f"{name}: line {lineno}: {message}",
                lambda n: f"{name}: and {n:,} more warnings of the kind above ({kind})")

    current: MtlMaterial | None = None
    for lineno, line in logical_lines(decode(data)):
        parts = line.split()
        if not parts:
            continue
        tag, args = parts[0], parts[1:]
        if tag == "newmtl":
            material = line.split(None, 1)[1].strip() if len(args) else ""
            if not material:
                warn(lineno, "newmtl without a name: its statements are ignored", "newmtl")
                current = None
                continue
            if material in library.materials:
                warn(lineno, f"material {quoted(material)} defined again: the first one is used",
                     "newmtl")
                current = None
                continue
            current = library.materials[material] = MtlMaterial(material, lineno)
            continue
        if current is None:
            warn(lineno, f"{short(tag)} outside a material (no newmtl before it): ignored",
                 "outside", once="outside")
            continue
        if tag in ("Ka", "Kd", "Ks", "Ke"):
            colour = _colour(args)
            if colour is None:
                warn(lineno, f"{tag} needs 1 or 3 numbers (spectral and xyz colours are not "
                             "read): ignored", "colour")
                continue
            if any(c < 0 or c > MAX_COLOUR for c in colour):
                warn(lineno, f"{tag} outside [0, {MAX_COLOUR:g}]: clamped", "colour")
                colour = tuple(min(max(c, 0.0), MAX_COLOUR) for c in colour)
            setattr(current, tag.lower(), colour)
            _check_unlit(current, lineno, warn)
        elif tag == "Ns":
            value = _number(args)
            if value is None:
                warn(lineno, "Ns needs a number: ignored", "Ns")
                continue
            if not 0 <= value <= MAX_SHININESS:
                warn(lineno, f"Ns outside [0, {MAX_SHININESS:g}]: clamped", "Ns")
            current.ns = min(max(value, 0.0), MAX_SHININESS)
        elif tag == "illum":
            value = _number(args)
            if value is None or value != int(value) or not 0 <= value <= 10:
                warn(lineno, "illum needs an integer 0 to 10: ignored", "illum")
                continue
            current.illum = int(value)
            if current.illum > 2:
                warn(lineno, f"illum {current.illum}: reflection and refraction are not "
                             "rendered (lit as illum 2)", "illum", once="illum")
            _check_unlit(current, lineno, warn)
        elif tag == "d":
            value = _number(args[-1:])
            if value is None or not 0 <= value <= 1:
                warn(lineno, "d needs a number in [0, 1]: ignored", "transparency")
                continue
            current.dissolve, current.dissolve_line = value, lineno
        elif tag == "Tr":  # 1 - d to the specification, d itself to some exporters
            warn(lineno, "Tr is ignored (exporters disagree on its meaning; d is read)",
                 "transparency", once="Tr")
        elif tag in MAP_STATEMENTS:
            slot = MAP_STATEMENTS[tag]
            texture, options, ignored = _map_file(args, scaled=slot in SCALED_MAPS)
            if texture is None:
                warn(lineno, f"{tag} needs a file name: ignored", "map")
                continue
            if ignored:
                warn(lineno, f"{tag} options {' '.join(ignored)} are ignored", "map",
                     once="options")
            # map_d reads the image's alpha where it has one (as exporters
            # write it: the diffuse image's alpha), else its luminance
            channel = options.get("-imfchan", "auto" if slot == "alpha" else "l")
            if channel not in IMFCHAN and channel != "auto":
                warn(lineno, f"{tag} -imfchan {short(channel)}: not a channel this renderer "
                             "reads (r, g, b, m, l): its luminance is used", "map",
                     once="imfchan")
                channel = "l"
            scale, offset = options.get("-s", (1.0, 1.0)), options.get("-o", (0.0, 0.0))
            if not all(abs(x) <= MAX_TRANSFORM for x in (*scale, *offset)):
                warn(lineno, f"{tag}: -s or -o past {MAX_TRANSFORM:g}: the map is ignored",
                     "map")
                continue
            strength = options.get("-bm", 1.0)
            if not abs(strength) <= MAX_MAP_SCALE:
                warn(lineno, f"{tag}: -bm past {MAX_MAP_SCALE:g} in size: the map is ignored",
                     "map")
                continue
            current.maps[slot] = MtlMap(texture, lineno,
                                        (scale[0], 0.0, offset[0], 0.0, scale[1], offset[1]),
                                        IMFCHAN.get(channel, channel), tag, strength)
        elif tag.startswith("map_") or tag in ("disp", "decal", "refl"):
            warn(lineno, f"{_plain(tag)}: not a map this renderer reads "
                         f"({', '.join(MAP_STATEMENTS)}); ignored", "map", once=tag)
        elif tag not in SILENT:
            warn(lineno, f"unknown statement {short(tag)}: ignored", "unknown",
                 once=f"unknown {tag}")
    for material in library.materials.values():
        if material.dissolve < 1 and "alpha" not in material.maps:
            warn(material.dissolve_line, f"d {material.dissolve:g} without map_d: "
                 "transparency is not rendered, only cutouts (the faces are opaque)",
                 "transparency", once="transparency")
    return library


def _plain(tag: str) -> str:
    """A statement's name as written when it is a short ASCII word, else quoted."""
    return tag if re.fullmatch(r"\w{1,16}", tag, re.ASCII) else short(tag)


def _check_unlit(material: MtlMaterial, lineno: int, warn) -> None:
    """illum 0 emits Ke + Kd: past the colour limit, a warning (it is clamped)."""
    if material.illum == 0 and any(a + b > MAX_COLOUR for a, b in zip(material.ke, material.kd,
                                                                        strict=True)):
        warn(lineno, f"illum 0 emits Ke + Kd, past {MAX_COLOUR:g}: clamped", "colour",
             once=f"unlit {material.name}")


def _number(args: list[str]) -> float | None:
    if len(args) != 1:
        return None
    value = parse_number(args[0])
    return value if value is not None and math.isfinite(value) else None


def _colour(args: list[str]) -> tuple[float, float, float] | None:
    if len(args) not in (1, 3):
        return None
    values = [parse_number(a) for a in args]
    if not all(v is not None and math.isfinite(v) for v in values):
        return None
    return (values[0],) * 3 if len(values) == 1 else (values[0], values[1], values[2])


def _map_file(args: list[str], scaled: bool = False) -> tuple[str | None, dict, list[str]]:
    """The file of a map statement, after its options; the options read
    (-o and -s as (u, v), their w ignored; -imfchan's letter; -bm's number
    where the map is `scaled`), and those ignored."""
    options, ignored, i = {}, [], 0
    while i < len(args) and args[i] in MAP_OPTIONS:
        option = args[i]
        i += 1
        if option == "-imfchan":  # a channel letter
            if i < len(args):
                options[option] = args[i]
            i += 1
            continue
        values = []
        for _ in range(MAP_OPTIONS[option]):  # -o, -s and -t take 1 to 3 numbers
            if i < len(args) and (args[i] in ("on", "off") or _number([args[i]]) is not None):
                values.append(args[i])
                i += 1
            else:
                break
        if option == "-bm" and scaled and len(values) == 1 and _number(values) is not None:
            options[option] = _number(values)
        elif option in ("-o", "-s") and values and all(_number([v]) is not None for v in values):
            default = 0.0 if option == "-o" else 1.0
            numbers = [_number([v]) for v in values[:2]] + [default] * (2 - len(values[:2]))
            options[option] = tuple(numbers)
        else:
            ignored.append(option)
    rest = " ".join(args[i:])
    return (rest or None), options, ignored
