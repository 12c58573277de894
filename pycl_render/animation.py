"""Animated scenes: the key paths a scene may animate, and the static scene of a frame.

A key path names one value of the scene (`camera.position`,
`lights[2].intensity`, `objects[0].center`); scene.py validates each keyed
value against the scene, this module interpolates them and applies them.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass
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
    (whether the item has that field is scene.py's check)."""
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

    def values_at(self, frame: int) -> dict[str, Any]:
        """Every keyed path's value at `frame`, linear between keys, held outside them."""
        paths: dict[str, list[tuple[int, Any]]] = {}
        for key_frame, values in self.keys:
            for name, value in values:
                paths.setdefault(name, []).append((key_frame, value))
        out = {}
        for name, points in paths.items():
            if frame <= points[0][0]:
                out[name] = points[0][1]
                continue
            if frame >= points[-1][0]:
                out[name] = points[-1][1]
                continue
            for (f0, a), (f1, b) in zip(points, points[1:], strict=False):
                if f0 <= frame <= f1:
                    w = (frame - f0) / (f1 - f0)
                    if isinstance(a, tuple):
                        out[name] = tuple(x + (y - x) * w for x, y in zip(a, b, strict=True))
                    else:
                        out[name] = a + (b - a) * w
                    break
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
