"""The devices that can render: what `--device`, PYOPENCL_CTX and the
default choice pick from, and the devices list with why a device cannot.

Every device is probed before it is used (probe.py): a device that
cannot render is left out of the default choice (and so of calibration,
bench, profile, tradeoff, batches and Dask workers, which all choose through
here), refused in one line when named, and listed with its reason.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable

import pyopencl as cl

from ..errors import UserError
from ..scene.model import Scene
from ..text import is_count
from .calibration import (
    DESCRIPTION,
    cache_file,
    cached_calibration,
    calibration_scene,
    calibration_timer,
    fastest_with_seconds,
)
from .devices import (
    all_devices,
    default_kernels,
    device_label,
    device_spec,
    has_fp64,
    is_simulator,
    runtime_line,
    signature,
)
from .probe import INSTALL_HINT, Health, health_of

Entry = tuple[int, int, cl.Device]   # (platform index, device index, device)


def health(devices: list[Entry], fresh: bool = False) -> list[Health]:
    """The Health of each (platform, index, device), probed if not yet known
    (`fresh`: probed again)."""
    return health_of([(f"{p}:{d}", device) for p, d, device in devices], fresh)


def _refused(entry: Entry, why: Health, origin: str) -> UserError:
    p, d, device = entry
    return UserError(f"{origin} {p}:{d}: {device_label(device)} cannot render: {why.reason} "
                     "(see 'pycl-render devices'; --verbose shows the compiler's log)",
                     detail=why.log)


def _none_usable(devices: list[Entry], healths: list[Health]) -> UserError:
    found = "; ".join(f"{p}:{d} {device_label(device)}: {h.reason}"
                      for (p, d, device), h in zip(devices, healths, strict=True))
    return UserError(f"no OpenCL device here can render ({found}); {INSTALL_HINT}",
                     detail="\n\n".join(h.log for h in healths if h.log))


def device_candidates(spec: str | None = None) -> list[cl.Device]:
    """The device named by `spec`, else by PYOPENCL_CTX, as a list of one;
    without either, the first usable GPU; else every usable device (the
    caller picks the fastest of several CPU devices, see calibration.py),
    simulators (Oclgrind) only when nothing else can render.
    A named device that cannot render, or no usable device at all, is a
    UserError of one line (its detail: the compiler's log).

    A spec is `P:D` (platform and device index, as `pycl-render devices`
    lists them), `P` (device 0 of platform P), or a case-insensitive
    substring of "platform name / device name".
    """
    devices = all_devices()
    if not devices:
        raise UserError(f"no OpenCL device found; {INSTALL_HINT}")
    origin = "--device"
    if spec is None and os.environ.get("PYOPENCL_CTX"):
        spec, origin = os.environ["PYOPENCL_CTX"], "PYOPENCL_CTX"
    if spec is None:
        healths = health(devices)
        usable = [d for (_, _, d), h in zip(devices, healths, strict=True) if h.usable]
        if not usable:
            raise _none_usable(devices, healths)
        usable = [d for d in usable if not is_simulator(d)] or usable
        gpus = [d for d in usable if d.type & cl.device_type.GPU]
        return gpus[:1] or usable
    entry = _named(devices, spec.strip(), origin)
    why = health([entry])[0]
    if not why.usable:
        raise _refused(entry, why, origin)
    return [entry[2]]


def probe_ahead(spec: str | None) -> threading.Thread:
    """Probe the devices device_candidates(spec) will ask for, on a thread
    of its own, so that a first run's probe (a child process, about a
    second) overlaps what the caller does before it needs a device (the
    scenes' loading). Its answers are remembered as device_candidates'
    would be, which then finds them (or waits for the probe under way);
    its errors are left for device_candidates to raise."""

    def probe() -> None:
        try:
            device_candidates(spec)
        except Exception:  # said again, with its context, by the caller's own call
            pass

    thread = threading.Thread(target=probe, name="pycl-render-probe", daemon=True)
    thread.start()
    return thread


def _named(devices: list[Entry], spec: str, origin: str) -> Entry:
    parts = spec.split(":")
    if all(is_count(part) for part in parts) and len(parts) in (1, 2):
        p = int(parts[0])
        d = int(parts[1]) if len(parts) == 2 and parts[1] else 0
        for entry in devices:
            if entry[:2] == (p, d):
                return entry
        raise UserError(f"{origin}: no OpenCL device {p}:{d} (see 'pycl-render devices')")
    for entry in devices:
        if spec.lower() in device_label(entry[2]).lower():
            return entry
    raise UserError(f"{origin}: no OpenCL device matches {spec!r} (see 'pycl-render devices')")


def usable_specs() -> dict[str, Health]:
    """Every device's `P:D` spec and Health."""
    devices = all_devices()
    return {f"{p}:{d}": h for (p, d, _), h in zip(devices, health(devices), strict=True)}


def describe_devices(default: cl.Device | None = None) -> list[str]:
    """One block of lines per platform, for `pycl-render devices`; the
    `default` device's line starts with '*'; a device that cannot render
    has a second line saying why and what fixes it."""
    lines = []
    last_platform = None
    devices = all_devices()
    for (p, d, device), why in zip(devices, health(devices), strict=True):
        if p != last_platform:
            lines.append(f"platform {p}: {device.platform.name.strip()} "
                         f"({device.platform.version.strip()})")
            last_platform = p
        kind = cl.device_type.to_string(device.type)
        lines.append(
            f"{'*' if device == default else ' '} {p}:{d}  {device.name.strip()} [{kind}]  "
            f"{device.version.strip()}  "
            f"compute units {device.max_compute_units}  "
            f"global memory {device.global_mem_size / 2**30:.1f} GiB  "
            f"max work-group {device.max_work_group_size}  "
            f"fp64 {'yes' if has_fp64(device) else 'no'}  kernels {default_kernels(device)}  "
            f"{runtime_line(device)}")
        if not why.usable:
            lines.append(f"      unusable: {why.reason}; fix: {INSTALL_HINT}")
    return lines or ["no OpenCL platforms found"]


def default_choice(make_renderer: Callable[[cl.Device], object],
                   progress: Callable[[str], None] = lambda message: None
                   ) -> tuple[cl.Device, str]:
    """The device a render uses when no --device is given, and why (for
    `pycl-render devices`); calibrates several CPU devices if not yet done,
    with renderers `make_renderer(device)` makes (Renderer), saying so to
    `progress` first."""
    devices = device_candidates(None)
    if len(devices) == 1:
        device = devices[0]
        if os.environ.get("PYOPENCL_CTX"):
            return device, f"named by PYOPENCL_CTX={os.environ['PYOPENCL_CTX']}"
        if device.type & cl.device_type.GPU:
            return device, "the first GPU that can render"
        alone = len(all_devices()) == 1
        return device, "the only device" if alone else "the only device that can render"
    if cached_calibration(devices) is None:
        progress("finding the fastest CPU device (once per machine: a few seconds)...")
    device, seconds = _fastest(devices, make_renderer)

    def took(d: cl.Device) -> str:
        s = seconds.get(signature(d))
        return "failed" if s is None else f"{1e3 * s:.1f} ms"

    others = ", ".join(f"{took(d)} on {device_spec(d)}" for d in devices if d != device)
    return device, (f"of {len(devices)} CPU devices, the fastest on the calibration scene "
                    f"({DESCRIPTION}): {took(device)} a render, "
                    f"against {others}; measured once, remembered in {cache_file()}")


def default_device(spec: str | None, make_renderer: Callable[[cl.Device], object]
                   ) -> cl.Device:
    """The device of a `--device` spec or PYOPENCL_CTX, else the first GPU,
    else of several CPU devices the fastest by calibration (calibration.py),
    timed on renderers `make_renderer(device)` makes (Renderer: the renderer
    is the caller's, so choosing needs none of its own)."""
    devices = device_candidates(spec)
    return devices[0] if len(devices) == 1 else _fastest(devices, make_renderer)[0]


def _fastest(devices: list[cl.Device], make_renderer: Callable[[cl.Device], object]
             ) -> tuple[cl.Device, dict[str, float]]:
    """calibration.fastest_with_seconds, the calibration scene built (only
    when it is measured) once for all devices."""
    scene: list[Scene] = []

    def make_timer(device: cl.Device) -> Callable[[], float]:
        if not scene:
            scene.append(calibration_scene())
        return calibration_timer(make_renderer(device), scene[0])

    return fastest_with_seconds(devices, make_timer)
