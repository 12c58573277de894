"""Kernel time of two builds of the same scene, alternating in one process.

    python scripts/ab_kernels.py --b=-DNAME=VALUE[,-DOTHER=1] SCENE... [--runs 15]
    python scripts/ab_kernels.py --b= --b-lanes 8 SCENE...
    python scripts/ab_kernels.py --b= --b-tile-width 8 SCENE...
    python scripts/ab_kernels.py --b= --a-tile-packets 1 --a-packet-bound off SCENE...
    python scripts/ab_kernels.py --b=-DPR_RAY_STACKED=1 --kernels rays --device 0:0 SCENE...

A is the build the scene needs (with --a-tile-packets and --a-packet-bound,
another walk of the tree); B is the same Features with the given -D
options added (Features.extra_defines, for code an experiment switches in
the kernels) and, with --b-lanes / --b-tile-width, packets of that many rays
or tiles of that width (--b-tile-packets, --b-packet-bound: B's walk).
Renders alternate A, B / B, A so both see the same
machine load; the ratio B/A is the median of the per-pair ratios (with its
quartiles), which is what docs/performance.md's A/B figures are. Options that no
source reads give two equal builds: a check of the noise.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from pycl_render.kernel.features import PACKET_LANES, features_for
from pycl_render.opencl.renderer import Renderer
from pycl_render.scene.load import load_scene


def parse_defines(text: str) -> tuple[tuple[str, str], ...]:
    """'-DNAME=VALUE,-DOTHER' -> (("NAME", "VALUE"), ("OTHER", "1"))."""
    out = []
    for item in filter(None, text.split(",")):
        if not item.startswith("-D"):
            raise SystemExit(f"--b: {item!r} is not a -DNAME[=VALUE] option")
        name, _, value = item[2:].partition("=")
        out.append((name, value or "1"))
    return tuple(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--b", dest="defines", required=True,
                        help="comma-separated -D options of B (write --b=-D...)")
    parser.add_argument("scenes", nargs="+")
    parser.add_argument("--b-lanes", type=int, choices=PACKET_LANES, help="rays per packet in B")
    parser.add_argument("--b-tile-width", type=int, help="primary-ray tile width in B")
    for side in ("a", "b"):
        parser.add_argument(f"--{side}-tile-packets", type=int,
                            help=f"packets a primary-ray work-item traces together in "
                                 f"{side.upper()} (1: the packet walk)")
        parser.add_argument(f"--{side}-packet-bound", choices=("on", "off"),
                            help=f"the packets' bound in {side.upper()} (off: every box "
                                 "tested lane by lane)")
    parser.add_argument("--runs", type=int, default=15)
    parser.add_argument("--device", help="a --device spec (default: as render chooses)")
    parser.add_argument("--kernels", choices=("packets", "rays"),
                        help="the kernel path (default: the device's)")
    parser.add_argument("--local-size", type=int, help="work-group size (default: as render's)")
    args = parser.parse_args()
    options = {"local_size": args.local_size} if args.local_size else {}
    renderer = Renderer(args.device, kernels=args.kernels, **options)

    for path in args.scenes:
        scene = load_scene(path).at_frame(1)
        own = renderer.resolve(features_for(scene))
        a, b = (dataclasses.replace(own, tile_packets=packets or own.tile_packets,
                                    packet_bound=own.packet_bound if bound is None
                                    else bound == "on")
                for packets, bound in ((args.a_tile_packets, args.a_packet_bound),
                                       (args.b_tile_packets, args.b_packet_bound)))
        b = dataclasses.replace(b, extra_defines=parse_defines(args.defines),
                                lanes=args.b_lanes or a.lanes,
                                tile_width=args.b_tile_width or a.tile_width)
        times = {"A": [], "B": []}
        for i in range(args.runs + 1):  # the first pair warms up
            for name in ("A", "B") if i % 2 else ("B", "A"):
                stages = renderer.render(scene, a if name == "A" else b).stage_s
                if i:
                    times[name].append((stages["primary"], stages["shade"]))
        ta, tb = np.array(times["A"]), np.array(times["B"])
        ratio = np.median(tb / ta, axis=0)
        q1, q3 = np.percentile(tb[:, 0] / ta[:, 0], [25, 75])
        print(f"{path}: A primary {np.median(ta[:, 0]):.4f} s shade {np.median(ta[:, 1]):.4f} s | "
              f"B primary {np.median(tb[:, 0]):.4f} s shade {np.median(tb[:, 1]):.4f} s | "
              f"B/A primary {ratio[0]:.3f} (quartiles {q1:.3f}-{q3:.3f}) shade {ratio[1]:.3f}")


if __name__ == "__main__":
    main()
