"""Choosing an OpenCL device (`--device`, `PYOPENCL_CTX`) and describing devices."""

from __future__ import annotations

import json
import os
import statistics
from pathlib import Path

import pyopencl as cl

from .errors import UserError


def all_devices() -> list[tuple[int, int, cl.Device]]:
    """(platform index, device index, device) for every device of every platform."""
    out = []
    try:
        platforms = cl.get_platforms()
    except cl.Error:
        return out
    for p, platform in enumerate(platforms):
        try:
            devices = platform.get_devices()
        except cl.Error:
            continue
        out.extend((p, d, device) for d, device in enumerate(devices))
    return out


def choose_device(spec: str | None = None) -> cl.Device:
    """The device named by `spec`, else by PYOPENCL_CTX, else the default.

    A spec is `P:D` (platform and device index, as `pycl-render devices`
    lists them), `P` (device 0 of platform P), or a case-insensitive
    substring of "platform name / device name". The default is the first
    GPU; else, of several CPU devices (two PoCL builds, say), the fastest
    by `calibrate`, remembered per set of devices; else the only one.
    """
    devices = all_devices()
    if not devices:
        raise UserError("no OpenCL device found (install pyopencl[pocl] for the CPU device)")
    origin = "--device"
    if spec is None and os.environ.get("PYOPENCL_CTX"):
        spec, origin = os.environ["PYOPENCL_CTX"], "PYOPENCL_CTX"
    if spec is None:
        gpus = [d for _, _, d in devices if d.type & cl.device_type.GPU]
        if gpus:
            return gpus[0]
        return fastest_device([d for _, _, d in devices])
    spec = spec.strip()
    parts = spec.split(":")
    if all(part.isdigit() for part in parts) and len(parts) in (1, 2):
        p = int(parts[0])
        d = int(parts[1]) if len(parts) == 2 and parts[1] else 0
        for pi, di, device in devices:
            if (pi, di) == (p, d):
                return device
        raise UserError(f"{origin}: no OpenCL device {p}:{d} (see 'pycl-render devices')")
    for _, _, device in devices:
        if spec.lower() in f"{device.platform.name} / {device.name}".lower():
            return device
    raise UserError(f"{origin}: no OpenCL device matches {spec!r} (see 'pycl-render devices')")


def _signature(device: cl.Device) -> str:
    return f"{device.platform.name.strip()} | {device.platform.version.strip()} | {device.name.strip()}"


def _cache_file() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "pycl-render" / "fastest-device.json"


def fastest_device(devices: list[cl.Device]) -> cl.Device:
    """The device that renders the calibration scene fastest. The answer is
    kept in ~/.cache/pycl-render, keyed by the set of devices, so it is
    measured once per machine and installation, not at every start."""
    if len(devices) == 1:
        return devices[0]
    key = " || ".join(sorted(_signature(d) for d in devices))
    path = _cache_file()
    try:
        cached = json.loads(path.read_text())
        if cached.get("devices") == key:
            for device in devices:
                if _signature(device) == cached.get("fastest"):
                    return device
    except (OSError, ValueError, AttributeError):
        pass
    seconds = [calibrate(device) for device in devices]
    best = devices[seconds.index(min(seconds))]
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps({"devices": key, "fastest": _signature(best),
                                    "seconds": dict(zip(map(_signature, devices), seconds))}, indent=2))
    except OSError:
        pass  # a read-only home only costs a calibration per start
    return best


CALIBRATION_SCENE = {
    # Small, and using what renders spend time on: a BVH of spheres, a
    # plane, shadows from two lights.
    "render": {"width": 640, "height": 360},
    "camera": {"position": [0, 2, 6], "look_at": [0, 0.5, 0]},
    "materials": {"m": {"specular": [0.5, 0.5, 0.5], "shininess": 20}},
    "lights": [{"type": "point", "position": [3, 5, 4]}, {"type": "directional", "direction": [-1, -2, -1]}],
    "objects": [{"type": "plane", "point": [0, 0, 0], "normal": [0, 1, 0], "material": "m"},
                *({"type": "sphere", "center": [(i % 5) - 2.0, 0.3 + (i // 5) * 0.6, -(i % 3) * 1.0],
                   "radius": 0.3, "material": "m"} for i in range(20))],
}


def calibrate(device: cl.Device) -> float:
    """Median kernel seconds of three renders of CALIBRATION_SCENE (after a warm-up)."""
    from .render import Renderer
    from .scene import scene_from_dict

    scene = scene_from_dict(CALIBRATION_SCENE, source="<calibration>")
    renderer = Renderer(device)
    renderer.render(scene)
    return statistics.median(sum(renderer.render(scene).stage_s.values()) for _ in range(3))


def has_fp64(device: cl.Device) -> bool:
    return "cl_khr_fp64" in device.extensions.split() and bool(device.double_fp_config)


def device_label(device: cl.Device) -> str:
    return f"{device.platform.name.strip()} / {device.name.strip()}"


def describe_devices() -> list[str]:
    """One block of lines per platform, for `pycl-render devices`."""
    lines = []
    last_platform = None
    for p, d, device in all_devices():
        if p != last_platform:
            lines.append(f"platform {p}: {device.platform.name.strip()} ({device.platform.version.strip()})")
            last_platform = p
        kind = cl.device_type.to_string(device.type)
        lines.append(
            f"  {p}:{d}  {device.name.strip()} [{kind}]  {device.version.strip()}  "
            f"compute units {device.max_compute_units}  "
            f"global memory {device.global_mem_size / 2**30:.1f} GiB  "
            f"max work-group {device.max_work_group_size}  "
            f"fp64 {'yes' if has_fp64(device) else 'no'}")
    return lines or ["no OpenCL platforms found"]
