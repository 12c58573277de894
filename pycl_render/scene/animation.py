"""Animated scenes: the key paths a scene may animate, and the static scene of a frame.

A key path names one value of the scene (`camera.position`,
`lights[2].intensity`, `objects[0].center`); sections.py validates each
keyed value against the scene, this module interpolates them and applies
them.
"""

from __future__ import annotations

import bisect
import dataclasses
import re
from collections.abc import Iterable
from dataclasses import dataclass
from functools import cached_property
from typing import Any

_PATH = re.compile(r"(camera)\.(position|look_at|fov)|(lights|objects)\[(\d+)\]\.(\w+)")
PATHS_HELP = ("camera.position, camera.look_at, camera.fov, "
              "lights[i].position|direction|intensity, objects[i].center")


@dataclass(frozen=True)
class KeyPath:
    group: str         # "camera", "lights" or "objects"
    index: int | None  # of the light or object; None for the camera
    attr: str          # the field it sets


def parse_path(name: str) -> KeyPath | None:
    """The KeyPath of `name`, or None if it is not of an animatable form
    (whether the item has that field is sections.py's check)."""
    m = _PATH.fullmatch(name)
    if not m:
        return None
    if m.group(1):
        return KeyPath("camera", None, m.group(2))
    return KeyPath(m.group(3), int(m.group(4)), m.group(5))


@dataclass(frozen=True)
class Animation:
    frames: int
    # (frame, ((path, value), ...)) sorted by frame; values validated
    keys: tuple[tuple[int, tuple[tuple[str, Any], ...]], ...] = ()

    @cached_property
    def tracks(self) -> dict[str, tuple[list[int], list[Any]]]:
        """Per keyed path, its key frames (ascending) and values."""
        out: dict[str, tuple[list[int], list[Any]]] = {}
        for key_frame, values in self.keys:
            for name, value in values:
                frames, track = out.setdefault(name, ([], []))
                frames.append(key_frame)
                track.append(value)
        return out

    def values_at(self, frame: int, paths: Iterable[str] | None = None) -> dict[str, Any]:
        """Every keyed path's value (or those of `paths`) at `frame`, linear
        between keys, held outside them; a key frame's value comes from the
        segment that ends there."""
        out = {}
        for name in self.tracks if paths is None else paths:
            frames, values = self.tracks[name]
            if frame <= frames[0]:
                out[name] = values[0]
                continue
            if frame >= frames[-1]:
                out[name] = values[-1]
                continue
            j = bisect.bisect_left(frames, frame)  # frames[j - 1] < frame <= frames[j]
            f0, f1, a, b = frames[j - 1], frames[j], values[j - 1], values[j]
            w = (frame - f0) / (f1 - f0)
            if isinstance(a, tuple):
                out[name] = tuple(x + (y - x) * w for x, y in zip(a, b, strict=True))
            else:
                out[name] = a + (b - a) * w
        return out


def apply_values(scene, values: dict[str, Any]):
    """The static scene with `values` (path -> value) set and no animation."""
    camera = scene.camera
    lists = {"lights": list(scene.lights), "objects": list(scene.objects)}
    for name, value in values.items():
        path = parse_path(name)
        if path is None:
            raise ValueError(f"not an animatable path: {name!r}")  # validated at load time
        if path.group == "camera":
            camera = dataclasses.replace(camera, **{path.attr: value})
        else:
            items = lists[path.group]
            items[path.index] = dataclasses.replace(items[path.index], **{path.attr: value})
    return dataclasses.replace(scene, camera=camera, lights=tuple(lists["lights"]),
                               objects=tuple(lists["objects"]), animation=None)
