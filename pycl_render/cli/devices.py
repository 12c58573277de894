"""`pycl-render devices`: list OpenCL platforms and devices."""

from __future__ import annotations

import argparse


def add_parser(sub) -> None:
    sub.add_parser("devices", help="list OpenCL platforms and devices",
                   description="Every platform and device with its P:D index (for --device), "
                               "OpenCL version, compute units, global memory, maximum "
                               "work-group size and fp64 support.")


def run(args: argparse.Namespace) -> int:
    from ..device import describe_devices

    print("\n".join(describe_devices()))
    return 0
