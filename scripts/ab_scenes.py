"""What one scene costs against another: each scene rendered in turn,
round after round, the differences from the first scene paired by round
(so a shared machine's drifting load cancels), as ab_passes.py does for
the passes. For variants of one scene that differ in a feature (a normal
map, a bump map): what the feature costs a frame.

    python scripts/ab_scenes.py BASE.json OTHER.json [...] [--rounds 15] [--device SPEC]

One renderer per scene (each keeps its own buffers and build); every scene
is built and rendered once before the timing. Prints, per scene, the
median kernel time of each stage and in all, and the median paired
difference from the first scene.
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


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenes", nargs="+")
    parser.add_argument("--rounds", type=int, default=15)
    parser.add_argument("--device", default=None)
    args = parser.parse_args()
    scenes = [load_scene(path).at_frame(1) for path in args.scenes]
    first = Renderer(args.device)
    renderers = [first] + [Renderer(first.device) for _ in scenes[1:]]
    for scene, renderer in zip(scenes, renderers, strict=True):  # builds and uploads first
        renderer.render(scene)
    stages: list[dict[str, list[float]]] = [{} for _ in scenes]
    for _ in range(args.rounds):
        for k, (scene, renderer) in enumerate(zip(scenes, renderers, strict=True)):
            result = renderer.render(scene)
            for stage, seconds in {**result.stage_s,
                                   "total": sum(result.stage_s.values())}.items():
                stages[k].setdefault(stage, []).append(seconds)
    print(f"on {first.label}, {args.rounds} rounds (ms; paired difference from "
          f"{args.scenes[0]} in brackets)")
    for k, path in enumerate(args.scenes):
        cells = []
        for stage, times in stages[k].items():
            diff = statistics.median(a - b for a, b in zip(times, stages[0][stage], strict=True))
            cells.append(f"{stage} {statistics.median(times) * 1e3:7.1f} ({diff * 1e3:+6.1f})")
        print(f"  {path}: " + "  ".join(cells))
    return 0


if __name__ == "__main__":
    sys.exit(main())
