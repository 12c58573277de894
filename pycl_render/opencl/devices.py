"""The OpenCL devices present and what they are: every platform's devices
(pip-installed runtimes registered first), their names, versions and
native widths. Which of them can render is choice.py's."""

from __future__ import annotations

import os
import re

import pyopencl as cl

from . import runtimes


def all_devices() -> list[tuple[int, int, cl.Device]]:
    """(platform index, device index, device) for every device of every
    platform, usable or not; pip-installed runtimes registered first."""
    runtimes.register()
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


def signature(device: cl.Device) -> str:
    """Platform, its version, the device and its driver: what tells two
    builds of one runtime apart."""
    return (f"{device.platform.name.strip()} | {device.platform.version.strip()} | "
            f"{device.name.strip()} | {device.driver_version.strip()}")


def has_fp64(device: cl.Device) -> bool:
    return "cl_khr_fp64" in device.extensions.split() and bool(device.double_fp_config)


def device_label(device: cl.Device) -> str:
    return f"{device.platform.name.strip()} / {device.name.strip()}"


# Intel's CPU compiler reads its settings from the environment; the one
# that changes our kernels' speed is its cross-work-item vectoriser.
INTEL_SETTINGS = ("CL_CONFIG_CPU_VECTORIZER_MODE",)


def versions(device: cl.Device) -> dict[str, str]:
    """pyopencl, OpenCL, driver and, where the platform says them, PoCL and
    LLVM; for Intel's runtime its pip version and the compiler settings
    set in the environment."""
    platform = device.platform.version.strip()
    out = {"pyopencl": cl.VERSION_TEXT, "opencl": device.version.strip(),
           "driver": device.driver_version.strip(), "platform": platform}
    pocl = re.search(r"PoCL ([\w.+~-]+)", platform)
    llvm = re.search(r"LLVM ([\d.]+)", platform)
    if pocl:
        out["pocl"] = pocl.group(1)
    if llvm:
        out["llvm"] = llvm.group(1)
    if "intel" in device.platform.name.lower() and device.type & cl.device_type.CPU:
        out["intel"] = runtimes.runtime_version() or "not from pip"
        settings = [f"{name}={os.environ[name]}" for name in INTEL_SETTINGS if name in os.environ]
        out["intel_settings"] = " ".join(settings) or "defaults"
    return out


def runtime_line(device: cl.Device) -> str:
    """The runtime and its compiler in a few words, for `devices`."""
    return version_line(versions(device), pyopencl=False)


def version_line(v: dict[str, str], pyopencl: bool = True) -> str:
    """`versions` in one line, for the tables of bench and profile (and,
    without pyopencl's version, `devices`)."""
    return ((f"pyopencl {v['pyopencl']}, " if pyopencl else "") + f"driver {v['driver']}"
            + (f", PoCL {v['pocl']}" if "pocl" in v else "")
            + (f", LLVM {v['llvm']}" if "llvm" in v else "")
            + (f", Intel OpenCL runtime {v['intel']} ({v['intel_settings']})"
               if "intel" in v else ""))


def device_spec(device: cl.Device) -> str:
    """The `P:D` spec of a device, for another process to find it again."""
    for p, d, other in all_devices():
        if other == device:
            return f"{p}:{d}"
    raise LookupError(f"{device.name}: not among the platforms' devices")


def packet_lanes(device: cl.Device, precision: str) -> int:
    """Rays per packet: 16 where the device's native vectors hold 16 of the
    precision's numbers (AVX-512 in fp32), else 8: 16 lanes measured faster
    on AVX-512 (docs/performance.md, "Constants and their figures")."""
    width = (device.native_vector_width_double if precision == "fp64"
             else device.native_vector_width_float)
    return 16 if width >= 16 else 8


# OpenCL simulators: usable when named (Oclgrind checks every access), far
# too slow to be anyone's default device.
SIMULATORS = ("Oclgrind",)


def is_simulator(device: cl.Device) -> bool:
    return any(name.lower() in device.platform.name.lower() for name in SIMULATORS)


def build_options(device: cl.Device) -> list[str]:
    """The build options a device needs beyond a scene's features: Oclgrind
    (LLVM of 2021) cannot run the LLVM intrinsics that clang's
    __builtin_sqrtf and __builtin_reduce_or become, so it gets OpenCL's
    sqrt() and plain mask reductions (kernels/common.h)."""
    return ["-DPR_NO_LLVM_BUILTINS=1"] if is_simulator(device) else []


def default_kernels(device: cl.Device) -> str:
    """The kernel path a device renders with unless told otherwise: one ray
    per work-item on a GPU (packets would use it badly: pr_shade at 8 lanes
    spills on gfx90a, docs/design/kernel-paths.md, "GPU resources"), packets
    elsewhere."""
    return "rays" if device.type & cl.device_type.GPU else "packets"
