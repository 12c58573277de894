"""Kernel time and build figures of BVH build settings, in one process.

    python scripts/ab_bvh.py '[{}, {"leaf_max": 4}]' SCENE...

Each entry of the JSON list sets fields of pycl_render.kernel.bvh.BvhParams (the
empty one: the defaults; names are case-insensitive, so the older
'{"LEAF_MAX": 4}' still works). Every setting builds its tree twice and
renders 4 times per build, alternating with the others; medians of stage
times and of build times.
"""

from __future__ import annotations

import json
import sys

import numpy as np

from pycl_render.kernel.bvh import BvhParams, build
from pycl_render.kernel.features import features_for
from pycl_render.opencl.renderer import Renderer
from pycl_render.scene.arrays import primitive_boxes, scene_triangles
from pycl_render.scene.load import load_scene
from pycl_render.scene.model import Sphere


def main() -> None:
    variants = [BvhParams(**{name.lower(): value for name, value in v.items()})
                for v in json.loads(sys.argv[1])]
    renderer = Renderer()
    for path in sys.argv[2:]:
        scene = load_scene(path).at_frame(1)
        features = features_for(scene)
        boxes = primitive_boxes([o for o in scene.objects if isinstance(o, Sphere)],
                                scene_triangles(scene)[0])
        times = {i: [] for i in range(len(variants))}
        builds = {i: [] for i in range(len(variants))}
        trees = {}
        for _ in range(2):
            for i, params in enumerate(variants):
                trees[i] = build(*boxes, params=params)
                builds[i].append(trees[i].build_s)
                renderer.render(scene, features, params)  # packs with this tree's parameters
                for _ in range(4):
                    stages = renderer.render(scene, features, params).stage_s
                    times[i].append((stages["primary"], stages["shade"]))
        for i, params in enumerate(variants):
            primary, shade = np.median(times[i], axis=0)
            t = trees[i]
            changed = {k: v for k, v in vars(params).items() if getattr(BvhParams(), k) != v}
            print(f"{path} {changed}: primary {primary:.4f} s shade {shade:.4f} s "
                  f"build {np.median(builds[i]):.2f} s nodes {t.node_count} SAH {t.sah_cost:.1f}")


if __name__ == "__main__":
    main()
