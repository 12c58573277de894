"""Kernel time and build figures of BVH build settings, in one process.

    python scripts/ab_bvh.py '[{}, {"LEAF_MAX": 4}]' SCENE...

Each entry of the JSON list sets constants of pycl_render.bvh (the empty
one: the defaults). Every setting builds its tree twice and renders 4
times per build, alternating with the others; medians of stage times.
"""

from __future__ import annotations

import json
import sys

import numpy as np

from pycl_render import bvh, layout
from pycl_render.features import features_for
from pycl_render.render import Renderer
from pycl_render.scene import load_scene


def main() -> None:
    variants = json.loads(sys.argv[1])
    renderer = Renderer()
    defaults = {name: getattr(bvh, name) for v in variants for name in v}
    for path in sys.argv[2:]:
        scene = load_scene(path).at_frame(1)
        features = features_for(scene)
        times = {i: [] for i in range(len(variants))}
        trees = {}
        for _ in range(2):
            for i, variant in enumerate(variants):
                for name, value in {**defaults, **variant}.items():
                    setattr(bvh, name, value)
                layout._bvh_cache.clear()
                scene = scene.with_render()  # a new Scene object: packed and built again
                renderer.render(scene, features)
                trees[i] = next(iter(layout._bvh_cache.values()))
                for _ in range(4):
                    stages = renderer.render(scene, features).stage_s
                    times[i].append((stages["primary"], stages["shade"]))
        for name, value in defaults.items():
            setattr(bvh, name, value)
        for i, variant in enumerate(variants):
            primary, shade = np.median(times[i], axis=0)
            t = trees[i]
            print(f"{path} {variant}: primary {primary:.4f} s shade {shade:.4f} s build {t.build_s:.2f} s "
                  f"nodes {t.node_count} SAH {t.sah_cost:.1f}")


if __name__ == "__main__":
    main()
