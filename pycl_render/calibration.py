"""The default among several CPU devices (two PoCL builds, say): the one
that renders a small calibration scene fastest, measured once per set of
devices and remembered in ~/.cache/pycl-render/fastest-device.json.

Rendering is passed in (`measure`), so this module needs no renderer:
render.Renderer calls `fastest_device` when no device is given.
"""

from __future__ import annotations

import json
import os
import statistics
from collections.abc import Callable
from pathlib import Path

import pyopencl as cl

from .device import signature
from .image import atomic_write
from .scene import Scene, scene_from_dict

CALIBRATION_SCENE = {
    # Small, and using what renders spend time on: a BVH of spheres, a
    # plane, shadows from two lights.
    "render": {"width": 640, "height": 360},
    "camera": {"position": [0, 2, 6], "look_at": [0, 0.5, 0]},
    "materials": {"m": {"specular": [0.5, 0.5, 0.5], "shininess": 20}},
    "lights": [{"type": "point", "position": [3, 5, 4]},
               {"type": "directional", "direction": [-1, -2, -1]}],
    "objects": [{"type": "plane", "point": [0, 0, 0], "normal": [0, 1, 0], "material": "m"},
                *({"type": "sphere",
                   "center": [(i % 5) - 2.0, 0.3 + (i // 5) * 0.6, -(i % 3) * 1.0],
                   "radius": 0.3, "material": "m"} for i in range(20))],
}


def calibration_scene() -> Scene:
    return scene_from_dict(CALIBRATION_SCENE, source="<calibration>")


def calibration_seconds(renderer) -> float:
    """Median kernel seconds of three renders of the calibration scene by
    `renderer` (anything with render(scene).stage_s), after a warm-up."""
    scene = calibration_scene()
    renderer.render(scene)
    return statistics.median(sum(renderer.render(scene).stage_s.values()) for _ in range(3))


def cache_file() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "pycl-render" / "fastest-device.json"


def fastest_device(devices: list[cl.Device], measure: Callable[[cl.Device], float]) -> cl.Device:
    """Of `devices`, the one with the least `measure(device)` seconds. The
    answer is kept in the cache file, keyed by the set of devices, so it is
    measured once per machine and installation, not at every start; a cache
    file that cannot be read or makes no sense is measured anew."""
    if len(devices) == 1:
        return devices[0]
    key = " || ".join(sorted(signature(d) for d in devices))
    path = cache_file()
    try:
        cached = json.loads(path.read_text())
        if isinstance(cached, dict) and cached.get("devices") == key:
            for device in devices:
                if signature(device) == cached.get("fastest"):
                    return device
    except (OSError, ValueError, RecursionError):
        pass
    seconds = [measure(device) for device in devices]
    best = devices[seconds.index(min(seconds))]
    text = json.dumps({"devices": key, "fastest": signature(best),
                       "seconds": dict(zip(map(signature, devices), seconds, strict=True))},
                      indent=2)
    try:  # atomically: a process starting meanwhile reads the old file or the new one
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(path, lambda f: f.write(text.encode()))
    except OSError:
        pass  # a read-only home only costs a calibration per start
    return best
