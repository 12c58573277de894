"""What each pass costs a frame: every pass alone, and all of them, each
rendered in turn with the same frame without passes, round after round, the
differences paired by round (so a shared machine's drifting load cancels).

    python scripts/ab_passes.py SCENE [--rounds 15] [--device SPEC] [--passes depth,uv]

One renderer per configuration: a renderer keeps one scene's buffers, so
no render re-uploads the mesh. Prints, per configuration, the median kernel
time and render_s (packing, launches, read-back and the host's share of the
passes) and the median paired difference from the frame without passes.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from pycl_render import load_scene  # noqa: E402
from pycl_render.opencl.renderer import Renderer  # noqa: E402
from pycl_render.scene.passes import PASSES  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scene")
    parser.add_argument("--rounds", type=int, default=15)
    parser.add_argument("--device", default=None)
    parser.add_argument("--passes", default=",".join(PASSES),
                        help="the passes timed alone, comma-separated (default: every one)")
    args = parser.parse_args()
    alone = [name for name in PASSES if name in args.passes.split(",")]
    scene = load_scene(args.scene).at_frame(1)
    plain = Renderer(args.device)
    configs = {"none": ((), plain), **{name: ((name,), Renderer(plain.device)) for name in alone},
               "all": (PASSES, Renderer(plain.device))}
    scenes = {key: scene.with_render(passes=list(names)) for key, (names, _) in configs.items()}
    for key, (_, renderer) in configs.items():  # builds and uploads before any timing
        renderer.render(scenes[key])
    kernel = {key: [] for key in configs}
    wall = {key: [] for key in configs}
    for _ in range(args.rounds):
        for key, (_, renderer) in configs.items():
            result = renderer.render(scenes[key])
            kernel[key].append(sum(result.stage_s.values()))
            wall[key].append(result.render_s)
    print(f"{scene.source} on {plain.label}, {args.rounds} rounds (ms; paired difference "
          "from no passes in brackets)")
    for key in configs:
        dk = statistics.median(a - b for a, b in zip(kernel[key], kernel["none"], strict=True))
        dw = statistics.median(a - b for a, b in zip(wall[key], wall["none"], strict=True))
        print(f"  {key:9s} kernels {statistics.median(kernel[key]) * 1e3:7.1f} ({dk * 1e3:+6.1f})"
              f"  render_s {statistics.median(wall[key]) * 1e3:7.1f} ({dw * 1e3:+6.1f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
