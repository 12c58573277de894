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
    import sys

    from ..device import all_devices, describe_devices, device_spec
    from ..render import default_choice

    if not all_devices():
        print("\n".join(describe_devices()))
        return 0
    try:
        default, why = default_choice(lambda message: print(message, file=sys.stderr,
                                                            flush=True))
    except Exception:
        print("\n".join(describe_devices()), flush=True)  # the list still, then the error
        raise
    print("\n".join(describe_devices(default)))
    print(f"* default {device_spec(default)}: {why}")
    return 0
