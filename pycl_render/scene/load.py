"""Scene files -> validated, immutable `Scene` objects.

A scene file is the plain dict of the format (docs/scene-format.md) written
as TOML or JSON; the scene file formats are listed once (SCENE_FORMATS).
Everything is checked before any rendering, and every problem is a
SceneError whose message names the file and the key path. The file's shape
is bounded before anything reads it (nesting, values, key lengths), so a
hostile file costs neither time nor memory.
"""

from __future__ import annotations

import json
import os
import re
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import SceneError
from ..files import MAX_SCENE_BYTES, ReadError, ReadPolicy, read_regular
from ..text import quoted
from .model import Scene
from .sections import SceneReader

MAX_NESTING = 32  # tables and arrays in a scene file nest at most this deep (the format needs 6)
MAX_VALUES = 1_000_000  # numbers, strings, tables and lists in one scene file (meshes: OBJ)
MAX_KEY_LENGTH = 256    # characters in one key (the format's longest is under 40)


@dataclass(frozen=True)
class SceneFormat:
    suffix: str   # with its dot, lower case
    name: str     # as messages name it
    parse: Callable[[str, str], Any]  # (text, the file's name) -> the plain dict; may raise


def _toml(text: str, name: str) -> Any:
    _check_toml_keys(text, name)  # before tomllib, which is quadratic in a key's parts
    return tomllib.loads(text)


def _json(text: str, name: str) -> Any:
    return json.loads(text)


SCENE_FORMATS: dict[str, SceneFormat] = {f.suffix: f for f in (
    SceneFormat(".toml", "TOML", _toml),
    SceneFormat(".json", "JSON", _json),
)}
SCENE_SUFFIXES = tuple(SCENE_FORMATS)


def load_scene(path: str | Path, policy: ReadPolicy | None = None) -> Scene:
    """Read and validate a `.toml` or `.json` scene file; `policy` says
    which other files it may read (default: ReadPolicy.from_env(), see files.py)."""
    if not isinstance(path, (str, os.PathLike)):
        raise SceneError(f"load_scene: needs a file path, got {type(path).__name__}")
    path = Path(path)
    name = str(path)
    fmt = SCENE_FORMATS.get(path.suffix.lower())
    if fmt is None:
        listed = " or ".join(SCENE_SUFFIXES)
        raise SceneError(f"{name}: unsupported scene file type (use {listed})")
    try:
        raw = read_regular(path, MAX_SCENE_BYTES, "the limit for scene files")
    except FileNotFoundError:
        raise SceneError(f"{name}: no such file") from None
    except ReadError as exc:
        raise SceneError(f"{name}: {exc}") from None
    except OSError as exc:
        raise SceneError(f"{name}: cannot read: {exc.strerror}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise SceneError(f"{name}: not UTF-8 text") from None
    try:
        data = fmt.parse(text, name)
    except SceneError:  # the format's own bound on the text, already one line
        raise
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{name}: invalid TOML: {exc}") from None
    except json.JSONDecodeError as exc:
        raise SceneError(f"{name}: invalid JSON: {exc.msg} (line {exc.lineno})") from None
    except RecursionError:
        raise SceneError(f"{name}: nested deeper than {MAX_NESTING} levels") from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        raise SceneError(f"{name}: invalid {fmt.name}: {quoted(str(exc), 80)}") from None
    return scene_from_dict(data, source=name, base_dir=path.parent, policy=policy)


def load_with_overrides(path: str | Path, changes: dict | None = None,
                        policy: ReadPolicy | None = None) -> Scene:
    """The scene of the file `path` with the render overrides `changes` (the
    command line's, as RenderSettings keys) applied and checked: what every
    command renders. Its scale is checked against its precision where that
    precision is final (check_extent: the job loop, Renderer.render)."""
    scene = load_scene(path, policy)
    return scene.with_render(**changes) if changes else scene


def scene_from_dict(data: dict, source: str = "<dict>", base_dir: str | Path = ".",
                    policy: ReadPolicy | None = None) -> Scene:
    """Validate a scene given as a plain dict (the parsed form of a scene
    file); its mesh paths are relative to `base_dir`, and may not leave its
    tree unless `policy` allows (default: ReadPolicy.from_env())."""
    if not isinstance(source, str):
        raise SceneError(f"scene_from_dict: source must be a string, got {type(source).__name__}")
    if not isinstance(base_dir, (str, os.PathLike)):
        raise SceneError(f"{source}: base_dir must be a folder path, got {type(base_dir).__name__}")
    _check_shape(data, source)
    return SceneReader(source, Path(base_dir), policy).scene(data)


def _check_shape(data: Any, source: str) -> None:
    """SceneError when `data` nests deeper than MAX_NESTING, holds more than
    MAX_VALUES values, or has a key longer than MAX_KEY_LENGTH (checked
    without recursion, before anything else reads it)."""
    count, stack = 0, [(data, 1)]
    while stack:
        value, depth = stack.pop()
        count += 1
        if count > MAX_VALUES:
            raise SceneError(f"{source}: more than {MAX_VALUES:,} values (meshes belong in OBJ "
                             "files)")
        if isinstance(value, dict):
            for key in value:
                if isinstance(key, str) and len(key) > MAX_KEY_LENGTH:
                    raise SceneError(f"{source}: key {quoted(key)} is {len(key):,} characters "
                                     f"long, more than {MAX_KEY_LENGTH}")
            value = list(value.values())
        if isinstance(value, list):
            if depth > MAX_NESTING:
                raise SceneError(f"{source}: nested deeper than {MAX_NESTING} levels")
            stack.extend((item, depth + 1) for item in value)


# Strings and comments of TOML text, blanked out before dots are counted.
_TOML_STRINGS = re.compile(r'"""[\s\S]*?"""|\'\'\'[\s\S]*?\'\'\'|"(?:[^"\\\n]|\\.)*"|'
                           r"'[^'\n]*'|#[^\n]*")
_TOML_KEY_RUN = re.compile(r'[A-Za-z0-9_\-". \t]+')


def _check_toml_keys(text: str, source: str) -> None:
    """SceneError for a dotted key of more than MAX_NESTING parts, before
    tomllib sees it: it takes time and memory quadratic in the parts
    (docs/performance.md, "Constants and their figures")."""
    bare = _TOML_STRINGS.sub('""', text)
    for run in _TOML_KEY_RUN.finditer(bare):
        if run.group().count(".") >= MAX_NESTING:
            raise SceneError(f"{source}: nested deeper than {MAX_NESTING} levels (a dotted key "
                             f"of {run.group().count('.') + 1:,} parts)")
