"""Scenes and rays that are hard for an acceleration structure, shared by
the BVH's tests and the reference grid's."""

from __future__ import annotations

import numpy as np

from pycl_render import scene_from_dict


def grid_obj(path, n: int, rng) -> None:
    """An n x n height field with shared edges, some faces exactly flat (y = 0)."""
    g = np.linspace(-1, 1, n)
    xx, zz = np.meshgrid(g, g, indexing="ij")
    yy = np.where(xx < 0, 0.0,
                  0.2 * np.sin(3 * xx) * np.cos(2 * zz) + 0.01 * rng.standard_normal(xx.shape))
    lines = [f"v {x:.6f} {y:.6f} {z:.6f}"
             for x, y, z in zip(xx.ravel(), yy.ravel(), zz.ravel(), strict=True)]
    for i in range(n - 1):
        for j in range(n - 1):
            a, b, c, d = i * n + j + 1, (i + 1) * n + j + 1, (i + 1) * n + j + 2, i * n + j + 2
            lines += [f"f {a} {b} {c}", f"f {a} {c} {d}"]
    path.write_text("\n".join(lines) + "\n")


def bvh_scene(folder):
    """A mesh with shared edges and flat faces, a triangle soup, spheres and a
    plane: where a tree and the linear loops could disagree."""
    rng = np.random.default_rng(7)
    grid_obj(folder / "grid.obj", 24, rng)
    soup = [{"type": "triangle", "vertices": (rng.uniform(-1.2, 1.2, (3, 3))).round(3).tolist(),
             "material": "m"} for _ in range(40)]
    spheres = [{"type": "sphere", "center": rng.uniform(-1, 1, 3).round(3).tolist(),
                "radius": float(rng.uniform(0.02, 0.2)), "material": "m"} for _ in range(12)]
    data = {"camera": {"position": [0, 2, 4], "look_at": [0, 0, 0]}, "materials": {"m": {}},
            "objects": [{"type": "mesh", "file": "grid.obj", "material": "m"},
                        {"type": "plane", "point": [0, -1.5, 0], "normal": [0, 1, 0],
                         "material": "m"},
                        *soup, *spheres]}
    return scene_from_dict(data, source="bvh.toml", base_dir=folder)


def hard_rays(rng, n: int = 6000):
    origins = rng.uniform(-1.3, 1.3, (n, 3))              # many start inside boxes
    directions = rng.standard_normal((n, 3))
    k = n // 6
    axes = np.eye(3)[rng.integers(0, 3, k)] * rng.choice([-1.0, 1.0], (k, 1))
    directions[:k] = axes                                 # parallel to an axis
    directions[k:2 * k, 1] = 0.0                          # grazing the flat half (y = 0)...
    origins[k:2 * k, 1] = rng.choice([0.0, 1e-7, -1e-7], k)  # ...from on, above and below it
    g = np.linspace(-1, 1, 24)
    origins[2 * k:3 * k] = [0, 3, 0]                      # aimed at grid vertices (shared edges)
    target = np.stack([rng.choice(g, k), np.zeros(k), rng.choice(g, k)], axis=1)
    target[:, 1] = np.where(target[:, 0] < 0, 0.0, target[:, 1])
    directions[2 * k:3 * k] = target - origins[2 * k:3 * k]
    return origins, directions / np.linalg.norm(directions, axis=1, keepdims=True)
