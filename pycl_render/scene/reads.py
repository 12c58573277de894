"""Checked reads of a scene's values, each naming its key path: every
problem is a SceneError of one line, ``scene.toml: lights[2].cutoff: must be
in (0, 90], got 120``. Shared by the scene's sections and the render
settings (command-line overrides are read as the file's keys are)."""

from __future__ import annotations

import difflib
import math
import re
from typing import Any

from ..errors import SceneError
from ..limits import MAX_COLOUR
from ..text import display, quoted

Vec3 = tuple[float, float, float]


class KeyReads:
    """Reads of one scene's values: `source` names the file in messages,
    and warnings collect what is read but not rendered as written."""

    def __init__(self, source: str):
        self.source = source
        self.warnings: list[str] = []

    def fail(self, path: str, message: str) -> SceneError:
        prefix = f"{self.source}: {path}: " if path else f"{self.source}: "
        return SceneError(prefix + message)

    def table(self, value: Any, path: str, allowed: tuple[str, ...]) -> dict:
        if not isinstance(value, dict):
            raise self.fail(path, f"must be a table, got {type(value).__name__}")
        for key in value:
            if key not in allowed:
                where = f"{path}.{display(key)}" if path else display(key)
                guess = suggest(key, allowed)
                raise self.fail(where, "unknown key" + (f" (did you mean {guess}?)" if guess
                                                        else ""))
        return value

    def typed_tables(self, value: Any, section: str, keys: dict[str, tuple[str, ...]]):
        """(key path, type, table) of each entry of the array of tables
        `section` (`lights`, `objects`), whose `type` is one of `keys`' and
        whose keys are those its type allows."""
        if not isinstance(value, list):
            raise self.fail(section, f"must be an array of tables, got {type_name(value)}")
        for i, body in enumerate(value):
            path = f"{section}[{i}]"
            if not isinstance(body, dict):
                raise self.fail(path, f"must be a table, got {type_name(body)}")
            kind = self.choice(self.require(body, "type", path), f"{path}.type", tuple(keys))
            yield path, kind, self.table(body, path, keys[kind])

    def require(self, table: dict, key: str, path: str) -> Any:
        if key not in table:
            raise self.fail(join(path, key), "missing required key")
        return table[key]

    def number(self, value: Any, path: str, lo: float | None = None, hi: float | None = None,
               lo_open: bool = False, hi_open: bool = False) -> float:
        if not is_number(value):
            raise self.fail(path, f"must be a number, got {type_name(value)}")
        try:
            value = float(value)
        except OverflowError:  # an integer beyond the double range
            raise self.fail(path, "must be finite, got an integer beyond the double range") \
                from None
        if not math.isfinite(value):
            raise self.fail(path, f"must be finite, got {shown(value)}")
        bad_lo = lo is not None and (value <= lo if lo_open else value < lo)
        bad_hi = hi is not None and (value >= hi if hi_open else value > hi)
        if bad_lo or bad_hi:
            if lo is not None and hi is not None:
                interval = (f"{'(' if lo_open else '['}{shown(lo)}, "
                            f"{shown(hi)}{')' if hi_open else ']'}")
                raise self.fail(path, f"must be in {interval}, got {shown(value)}")
            if lo is not None:
                raise self.fail(path, f"must be {'>' if lo_open else '>='} {shown(lo)}, "
                                      f"got {shown(value)}")
            raise self.fail(path, f"must be {'<' if hi_open else '<='} {shown(hi)}, "
                                  f"got {shown(value)}")
        return value

    def integer(self, value: Any, path: str, lo: int, hi: int) -> int:
        if not is_number(value) or (isinstance(value, float) and not value.is_integer()):
            raise self.fail(path, "must be an integer, got "
                                  f"{shown(value) if is_number(value) else type_name(value)}")
        if not lo <= value <= hi:
            raise self.fail(path, f"must be in [{lo}, {hi}], got {shown(value)}")
        return int(value)

    def boolean(self, value: Any, path: str) -> bool:
        if not isinstance(value, bool):
            raise self.fail(path, f"must be true or false, got {type_name(value)}")
        return value

    def choice(self, value: Any, path: str, options: tuple[str, ...]) -> str:
        if not isinstance(value, str) or value not in options:
            listed = " | ".join(f'"{o}"' for o in options)
            guess = suggest(value, options)
            raise self.fail(path, f"must be one of {listed}, got {shown(value)}" +
                            (f' (did you mean "{guess}"?)' if guess else ""))
        return value

    def vec3(self, value: Any, path: str, nonneg: bool = False, nonzero: bool = False,
             hi: float | None = None) -> Vec3:
        if not isinstance(value, (list, tuple)) or len(value) != 3:
            raise self.fail(path, "must be a list of 3 numbers, got "
                                  f"{shown(value) if not isinstance(value, dict) else 'a table'}")
        out = []
        for i, item in enumerate(value):
            out.append(self.number(item, f"{path}[{i}]", lo=0.0 if nonneg else None, hi=hi))
        if nonzero and not any(out):
            raise self.fail(path, "must not be the zero vector")
        return tuple(out)  # type: ignore[return-value]

    def color(self, value: Any, path: str) -> Vec3:
        return self.vec3(value, path, nonneg=True, hi=MAX_COLOUR)


def shown(value: Any) -> str:
    if isinstance(value, int) and not isinstance(value, bool) and abs(value).bit_length() > 200:
        return f"an integer of about {int(abs(value).bit_length() * 0.30103) + 1} digits"
    if isinstance(value, float) and value.is_integer() and abs(value) < 1e9:
        return str(int(value))
    if isinstance(value, float) and float(f"{value:g}") == value:
        return f"{value:g}"  # 1e+12, not 1000000000000
    if isinstance(value, str):
        return quoted(value)  # escaped and short: a scene's strings reach a terminal
    text = str(value)
    return text if len(text) <= 60 else text[:60] + "..."


def is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def suggest(key: Any, allowed: tuple[str, ...]) -> str | None:
    """The valid key a mistyped `key` most likely meant, or None: a close
    spelling (difflib), else the key whose initials the words of `key` give
    (`field_of_view` -> fov), else one that is a word of `key` or has `key`
    as a word (`margin` -> fit_margin)."""
    if not isinstance(key, str) or len(key) > 64:
        return None
    lower = key.lower()
    close = difflib.get_close_matches(lower, allowed, n=1, cutoff=0.8)
    if close:  # 0.8: "widht" -> width, but not "fp16" -> fp64
        return close[0]
    words = [w for w in re.split(r"[_\W]+", lower) if w]
    initials = "".join(w[0] for w in words)
    for name in allowed:
        if len(name) > 1 and (initials == name or name in words or lower in name.split("_")):
            return name
    return None


def join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def type_name(value: Any) -> str:
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, str):
        return f"the string {quoted(value)}"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list):
        return "a list"
    if is_number(value):
        return shown(value)
    return type(value).__name__
