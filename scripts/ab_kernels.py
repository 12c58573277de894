"""Kernel time of two builds of the same scene, alternating in one process.

    python scripts/ab_kernels.py --b=-DNAME=VALUE[,-DOTHER=1] SCENE... [--runs 15]
    python scripts/ab_kernels.py --b= --b-lanes 8 SCENE...

Build B adds the given -D options to what the scene needs (and, with
--b-lanes, traces packets of that many rays); A is the plain build. Renders alternate A, B / B, A so both see the same machine load;
the ratio B/A is the median of the per-pair ratios (with its quartiles),
which is what the README's "A/B" figures are. Options that no source reads
give two equal builds: a check of the noise.
"""

from __future__ import annotations

import argparse

import numpy as np

import pycl_render.render as render_module
from pycl_render.features import features_for
from pycl_render.program import build_program
from pycl_render.render import Renderer
from pycl_render.scene import load_scene


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--b", dest="defines", required=True,
                        help="comma-separated build options of B (write --b=-D...)")
    parser.add_argument("scenes", nargs="+")
    parser.add_argument("--b-lanes", type=int, choices=[8, 16], help="rays per packet in B")
    parser.add_argument("--runs", type=int, default=15)
    args = parser.parse_args()
    extra = [d for d in args.defines.split(",") if d]
    renderer = Renderer()
    default_lanes = render_module.packet_lanes

    def programs(options):
        def program(features):
            lanes = render_module.packet_lanes(renderer.device, features.precision)
            return build_program(renderer.context, "render.cl",
                                 [*features.build_options(), f"-DPR_LANES={lanes}", *options]), 0.0
        return program

    for path in args.scenes:
        scene = load_scene(path).at_frame(1)
        features = features_for(scene)
        times = {"A": [], "B": []}
        for i in range(args.runs + 1):  # the first pair warms up
            order = (("A", []), ("B", extra)) if i % 2 else (("B", extra), ("A", []))
            for name, options in order:
                renderer.program = programs(options)
                lanes = args.b_lanes if name == "B" and args.b_lanes else None
                render_module.packet_lanes = (lambda device, precision, n=lanes: n) if lanes else default_lanes
                stages = renderer.render(scene, features).stage_s
                if i:
                    times[name].append((stages["primary"], stages["shade"]))
        a, b = np.array(times["A"]), np.array(times["B"])
        ratio = np.median(b / a, axis=0)
        q1, q3 = np.percentile(b[:, 0] / a[:, 0], [25, 75])
        print(f"{path}: A primary {np.median(a[:, 0]):.4f} s shade {np.median(a[:, 1]):.4f} s | "
              f"B primary {np.median(b[:, 0]):.4f} s shade {np.median(b[:, 1]):.4f} s | "
              f"B/A primary {ratio[0]:.3f} (quartiles {q1:.3f}-{q3:.3f}) shade {ratio[1]:.3f}")


if __name__ == "__main__":
    main()
