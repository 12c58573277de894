"""`pycl-render devices`: list OpenCL platforms and devices."""

from __future__ import annotations

import argparse


def add_parser(sub) -> None:
    command = sub.add_parser("devices", help="list OpenCL platforms and devices",
                   description="Every platform and device with its P:D index (for --device), "
                               "OpenCL version, compute units, global memory, maximum "
                               "work-group size, fp64 support and runtime; a device that "
                               "cannot render says why, and the default device (no "
                               "--device) is marked, with why it is the default.")
    command.add_argument("--probe-again", action="store_true",
                         help="probe every device again instead of using the answers "
                              "remembered in ~/.cache/pycl-render/devices.json")


def run(args: argparse.Namespace) -> int:
    import sys

    from ..opencl.choice import default_choice, describe_devices, health
    from ..opencl.devices import all_devices, device_spec
    from ..opencl.renderer import Renderer  # calibration times renders

    if args.probe_again:
        health(all_devices(), fresh=True)
    if not all_devices():
        print("\n".join(describe_devices()))
        return 0
    try:
        default, why = default_choice(
            Renderer, lambda message: print(message, file=sys.stderr, flush=True))
    except Exception:
        print("\n".join(describe_devices()), flush=True)  # the list still, then the error
        raise
    print("\n".join(describe_devices(default)))
    print(f"* default {device_spec(default)}: {why}")
    return 0
