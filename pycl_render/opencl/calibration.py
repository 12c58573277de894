"""The default among several CPU devices (two PoCL builds, say): the one
that renders a calibration scene fastest, measured once per set of devices
and remembered in ~/.cache/pycl-render/fastest-device.json.

The scene has what renders spend their time on: a mesh traced through the
BVH with smooth shading, spheres and a plane, and shadow rays from two
lights, so that a render lasts long enough to measure the devices, not
noise (a scene of spheres and a plane alone is too short:
docs/performance.md, "Device calibration"). The devices take turns, round
after round, so a load that comes and goes on the machine lands on both.

Rendering is passed in (`make_timer`), so this module needs no renderer:
choice.default_device calls `fastest_with_seconds` when no device is given.
"""

from __future__ import annotations

import dataclasses
import json
import os
import statistics
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyopencl as cl

from ..errors import BuildError, DeviceError
from ..output.atomic import atomic_write
from ..scene.load import scene_from_dict
from ..scene.model import Mesh, Scene
from .devices import signature

# Bumped when the scene or the measurement changes: an older answer is measured anew.
CALIBRATION_VERSION = 2
ROUNDS = 5              # each device renders RENDERS_PER_ROUND times per round, in turn
RENDERS_PER_ROUND = 3
MESH_QUADS = (240, 200)  # around and across the torus: 96,000 triangles

CALIBRATION_SCENE = {
    "render": {"width": 640, "height": 360},
    "camera": {"position": [0, 2.4, 4.2], "look_at": [0, 0.3, 0]},
    "materials": {"m": {"specular": [0.5, 0.5, 0.5], "shininess": 20},
                  "torus": {"diffuse": [0.7, 0.5, 0.3]}},
    "lights": [{"type": "point", "position": [3, 5, 4]},
               {"type": "directional", "direction": [-1, -2, -1]}],
    "objects": [{"type": "plane", "point": [0, 0, 0], "normal": [0, 1, 0], "material": "m"},
                *({"type": "sphere",
                   "center": [(i % 5) - 2.0, 0.3, -1.6 - (i // 5) * 0.7],
                   "radius": 0.3, "material": "m"} for i in range(10))],
}

DESCRIPTION = (f"a {2 * MESH_QUADS[0] * MESH_QUADS[1]:,}-triangle smooth mesh through the BVH, "
               "spheres and a plane, two lights with shadows, 640x360")


def calibration_mesh(material: int) -> Mesh:
    """A bumpy torus lying on the plane, built here (no file): corners and
    vertex normals as the OBJ loader would fill them in."""
    nu, nv = MESH_QUADS
    u = np.linspace(0, 2 * np.pi, nu + 1)[:, None]
    v = np.linspace(0, 2 * np.pi, nv + 1)[None, :]
    big, small = 1.1, 0.4 * (1 + 0.05 * np.sin(7 * u) * np.sin(5 * v))
    ring = big + small * np.cos(v)
    points = np.stack([ring * np.cos(u), 0.45 + small * np.sin(v), ring * np.sin(u)], axis=-1)
    normals = np.stack(np.broadcast_arrays(np.cos(v) * np.cos(u), np.sin(v),
                                           np.cos(v) * np.sin(u)), axis=-1)
    a, b = (slice(None, -1), slice(None, -1)), (slice(1, None), slice(None, -1))
    c, d = (slice(1, None), slice(1, None)), (slice(None, -1), slice(1, None))

    def faces(grid, first, second, third):
        return np.stack([grid[first], grid[second], grid[third]], axis=2).reshape(-1, 3, 3)

    corners = np.concatenate([faces(points, a, b, c), faces(points, a, c, d)])
    corner_normals = np.concatenate([faces(normals, a, b, c), faces(normals, a, c, d)])
    return Mesh(file=Path("<calibration torus>"), material=material, smooth=True,
                corners=corners, normals=corner_normals, vertices=(nu + 1) * (nv + 1))


def calibration_scene() -> Scene:
    scene = scene_from_dict(CALIBRATION_SCENE, source="<calibration>")
    torus = [m.name for m in scene.materials].index("torus")
    return dataclasses.replace(scene, objects=(*scene.objects, calibration_mesh(torus)))


def calibration_timer(renderer, scene: Scene | None = None) -> Callable[[], float]:
    """A function that renders the calibration scene (or `scene`, the same
    one built once for every device) once with `renderer` (anything with
    render(scene).stage_s) and returns its kernel seconds."""
    scene = scene or calibration_scene()
    return lambda: sum(renderer.render(scene).stage_s.values())


def measure_in_turns(timers: list[Callable[[], float]], rounds: int = ROUNDS,
                     per_round: int = RENDERS_PER_ROUND) -> list[float]:
    """Each timer's median seconds: after one warm-up call each, `rounds`
    rounds in which every timer runs `per_round` times in turn; the median
    over rounds of each round's median."""
    for timer in timers:
        timer()
    medians: list[list[float]] = [[] for _ in timers]
    for _ in range(rounds):
        for timer, out in zip(timers, medians, strict=True):
            out.append(statistics.median(timer() for _ in range(per_round)))
    return [statistics.median(m) for m in medians]


def cache_file() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "pycl-render" / "fastest-device.json"


def _cache_key(devices: list[cl.Device]) -> str:
    return " || ".join(sorted(signature(d) for d in devices))


def cached_calibration(devices: list[cl.Device]) -> dict | None:
    """The remembered calibration of this set of devices (its "fastest"
    signature and "seconds" per signature), or None."""
    try:
        cached = json.loads(cache_file().read_text())
    except (OSError, ValueError, RecursionError):
        return None
    if not (isinstance(cached, dict) and cached.get("devices") == _cache_key(devices)
            and cached.get("version") == CALIBRATION_VERSION
            and any(signature(d) == cached.get("fastest") for d in devices)):
        return None
    seconds = cached.get("seconds")
    if not (isinstance(seconds, dict) and all(
            seconds.get(signature(d)) is None or isinstance(seconds[signature(d)], (int, float))
            for d in devices) and isinstance(seconds.get(cached["fastest"]), (int, float))):
        return None
    return cached


def fastest_with_seconds(devices: list[cl.Device],
                         make_timer: Callable[[cl.Device], Callable[[], float]]
                         ) -> tuple[cl.Device, dict[str, float]]:
    """Of `devices`, the one whose timer (`make_timer(device)`, called then
    timed by measure_in_turns) takes the least seconds, and every device's
    seconds by signature (empty for a single device; None for a device
    whose timer failed, a device that passed its probe but cannot render
    the calibration scene: it is left out, never the cause of a failure,
    unless every device fails). The answer is kept in
    the cache file, keyed by the set of devices, so it is measured once per
    machine and installation, not at every start; a cache file that cannot be
    read or makes no sense is measured anew."""
    if len(devices) == 1:
        return devices[0], {}
    cached = cached_calibration(devices)
    if cached is not None:
        return next(d for d in devices if signature(d) == cached["fastest"]), cached["seconds"]
    timers, working, failure = [], [], None
    for device in devices:
        try:
            timer = make_timer(device)
            timer()  # the first render builds: a device that cannot, fails here
        except (BuildError, DeviceError, cl.Error) as exc:
            failure = failure or exc
            continue
        timers.append(timer)
        working.append(device)
    if not working:
        raise failure
    seconds = measure_in_turns(timers)
    best = working[seconds.index(min(seconds))]
    measured = dict(zip(map(signature, working), seconds, strict=True))
    by_device = {signature(d): measured.get(signature(d)) for d in devices}
    text = json.dumps({"version": CALIBRATION_VERSION, "devices": _cache_key(devices),
                       "scene": DESCRIPTION, "fastest": signature(best), "seconds": by_device},
                      indent=2)
    try:  # atomically: a process starting meanwhile reads the old file or the new one
        path = cache_file()
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(path, lambda f: f.write(text.encode()))
    except OSError:
        pass  # a read-only home only costs a calibration per start
    return best, by_device
