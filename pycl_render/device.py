"""Finding OpenCL devices (`--device`, `PYOPENCL_CTX`) and describing them."""

from __future__ import annotations

import os
import re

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


def device_candidates(spec: str | None = None) -> list[cl.Device]:
    """The device named by `spec`, else by PYOPENCL_CTX, as a list of one;
    without either, the first GPU; else every device (the caller picks the
    fastest of several CPU devices, see calibration.py).

    A spec is `P:D` (platform and device index, as `pycl-render devices`
    lists them), `P` (device 0 of platform P), or a case-insensitive
    substring of "platform name / device name".
    """
    devices = all_devices()
    if not devices:
        raise UserError("no OpenCL device found (install pyopencl[pocl] for the CPU device)")
    origin = "--device"
    if spec is None and os.environ.get("PYOPENCL_CTX"):
        spec, origin = os.environ["PYOPENCL_CTX"], "PYOPENCL_CTX"
    if spec is None:
        gpus = [d for _, _, d in devices if d.type & cl.device_type.GPU]
        return gpus[:1] or [d for _, _, d in devices]
    spec = spec.strip()
    parts = spec.split(":")
    if all(part.isdigit() for part in parts) and len(parts) in (1, 2):
        p = int(parts[0])
        d = int(parts[1]) if len(parts) == 2 and parts[1] else 0
        for pi, di, device in devices:
            if (pi, di) == (p, d):
                return [device]
        raise UserError(f"{origin}: no OpenCL device {p}:{d} (see 'pycl-render devices')")
    for _, _, device in devices:
        if spec.lower() in device_label(device).lower():
            return [device]
    raise UserError(f"{origin}: no OpenCL device matches {spec!r} (see 'pycl-render devices')")


def signature(device: cl.Device) -> str:
    """Platform, its version and the device: what tells two PoCL builds apart."""
    return (f"{device.platform.name.strip()} | {device.platform.version.strip()} | "
            f"{device.name.strip()}")


def has_fp64(device: cl.Device) -> bool:
    return "cl_khr_fp64" in device.extensions.split() and bool(device.double_fp_config)


def device_label(device: cl.Device) -> str:
    return f"{device.platform.name.strip()} / {device.name.strip()}"


def describe_devices(default: cl.Device | None = None) -> list[str]:
    """One block of lines per platform, for `pycl-render devices`; the
    `default` device's line starts with '*'."""
    lines = []
    last_platform = None
    for p, d, device in all_devices():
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
            f"fp64 {'yes' if has_fp64(device) else 'no'}")
    return lines or ["no OpenCL platforms found"]


def versions(device: cl.Device) -> dict[str, str]:
    """pyopencl, OpenCL, driver and, where the platform says them, PoCL and LLVM."""
    platform = device.platform.version.strip()
    out = {"pyopencl": cl.VERSION_TEXT, "opencl": device.version.strip(),
           "driver": device.driver_version.strip(), "platform": platform}
    pocl = re.search(r"PoCL ([\w.+~-]+)", platform)
    llvm = re.search(r"LLVM ([\d.]+)", platform)
    if pocl:
        out["pocl"] = pocl.group(1)
    if llvm:
        out["llvm"] = llvm.group(1)
    return out


def version_line(v: dict[str, str]) -> str:
    """`versions` in one line, for the tables of bench and profile."""
    return (f"pyopencl {v['pyopencl']}, driver {v['driver']}"
            + (f", PoCL {v['pocl']}" if "pocl" in v else "")
            + (f", LLVM {v['llvm']}" if "llvm" in v else ""))


def device_spec(device: cl.Device) -> str:
    """The `P:D` spec of a device, for another process to find it again."""
    for p, d, other in all_devices():
        if other == device:
            return f"{p}:{d}"
    raise LookupError(f"{device.name}: not among the platforms' devices")
