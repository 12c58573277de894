"""`pycl-render devices`: list OpenCL platforms and devices."""

from __future__ import annotations

import argparse


def add_parser(sub) -> None:
    sub.add_parser("devices", help="list OpenCL platforms and devices",
                   description="Every platform and device with its P:D index (for --device), "
                               "OpenCL version, compute units, global memory, maximum "
                               "work-group size and fp64 support; the default device (no "
                               "--device) is marked, with why it is the default.")


def run(args: argparse.Namespace) -> int:
    import os
    import sys

    import pyopencl as cl

    from ..calibration import cached_calibration
    from ..device import all_devices, describe_devices, device_spec
    from ..render import default_choice

    devices = [d for _, _, d in all_devices()]
    if not devices:
        print("\n".join(describe_devices()))
        return 0
    if (len(devices) > 1 and not os.environ.get("PYOPENCL_CTX")
            and not any(d.type & cl.device_type.GPU for d in devices)
            and cached_calibration(devices) is None):
        print("finding the fastest CPU device (once per machine: a few seconds)...",
              file=sys.stderr, flush=True)
    default, why = default_choice()
    print("\n".join(describe_devices(default)))
    print(f"* default {device_spec(default)}: {why}")
    return 0
