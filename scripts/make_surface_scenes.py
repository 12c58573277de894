"""Write the scenes that measure what a normal or bump map costs
(docs/performance.md, "What a normal or bump map costs"): one textured UV
sphere of about 9,000 triangles over a floor, in four folders that differ
only in its material's maps: plain (a diffuse map), normal (and a normal
map), bump (and a bump map), both.

    python scripts/make_surface_scenes.py OUT_DIR [--columns 96] [--rows 48] [--size 640x480]
    python scripts/ab_scenes.py OUT_DIR/{plain,normal,bump,both}/scene.json --rounds 21
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import imageio.v3 as iio
import numpy as np

MAPS = {"plain": "", "normal": "norm -bm 0.6 normals.png\n",
        "bump": "bump -bm 0.002 height.png\n",
        "both": "norm -bm 0.6 normals.png\nbump -bm 0.002 height.png\n"}


def uv_sphere(columns: int, rows: int) -> str:
    """A unit sphere as OBJ text: (columns + 1) x (rows + 1) vertices (the
    seam and the poles repeated, as texture coordinates need), with vn
    and vt (u around +y, v from the south pole)."""
    phi = np.linspace(0, 2 * np.pi, columns + 1)
    theta = np.linspace(0, np.pi, rows + 1)
    pp, tt = np.meshgrid(phi, theta, indexing="ij")
    points = np.stack([np.sin(tt) * np.cos(pp), -np.cos(tt), -np.sin(tt) * np.sin(pp)], -1)
    uv = np.stack([pp / (2 * np.pi), tt / np.pi], -1)
    index = np.arange((columns + 1) * (rows + 1)).reshape(columns + 1, rows + 1) + 1
    lines = ["mtllib sphere.mtl", "usemtl m"]
    lines += [f"v {x:.7f} {y:.7f} {z:.7f}" for x, y, z in points.reshape(-1, 3)]
    lines += [f"vn {x:.7f} {y:.7f} {z:.7f}" for x, y, z in points.reshape(-1, 3)]
    lines += [f"vt {u:.7f} {v:.7f}" for u, v in uv.reshape(-1, 2)]
    for i in range(columns):
        for j in range(rows):
            a, b, c, d = index[i, j], index[i + 1, j], index[i + 1, j + 1], index[i, j + 1]
            for tri in ((a, b, c), (a, c, d)) if 0 < j < rows - 1 else \
                    (((a, c, d),) if j == 0 else ((a, b, c),)):  # the poles' triangles
                lines.append("f " + " ".join(f"{k}/{k}/{k}" for k in tri))
    return "\n".join(lines) + "\n"


def normal_texture(size: int, seed: int = 29) -> np.ndarray:
    """A normal map of random tilts up to about 45 degrees, as bakers write them."""
    xy = np.random.default_rng(seed).uniform(-0.7, 0.7, (size, size, 2))
    z = np.sqrt(np.maximum(1 - (xy ** 2).sum(axis=-1), 0.05))[..., None]
    return np.round((np.concatenate([xy, z], axis=-1) + 1) / 2 * 255).astype(np.uint8)


def write_scenes(out: Path, columns: int = 96, rows: int = 48, size=(640, 480)) -> None:
    """The four scene folders under `out` (see the module's docstring)."""
    mesh = uv_sphere(columns, rows)
    normals = normal_texture(256)
    for name, maps in MAPS.items():
        folder = out / name
        folder.mkdir(parents=True, exist_ok=True)
        iio.imwrite(folder / "base.png", normals)
        iio.imwrite(folder / "normals.png", normals)
        iio.imwrite(folder / "height.png", normals[..., 0])
        (folder / "sphere.obj").write_text(mesh)
        (folder / "sphere.mtl").write_text("newmtl m\nKd 0.8 0.7 0.6\nKs 0.5 0.5 0.5\nNs 30\n"
                                           "map_Kd base.png\n" + maps)
        scene = {"render": {"width": size[0], "height": size[1]},
                 "camera": {"position": [0.1, -0.2, 2.8], "look_at": [0, 0, 0]},
                 "ambient": {"intensity": [0.1, 0.1, 0.1]},
                 "materials": {"floor": {"diffuse": [0.5, 0.5, 0.5]}},
                 "lights": [{"type": "point", "position": [0.4, 0.9, 2.5]},
                            {"type": "directional", "direction": [-1, -1, -1]}],
                 "objects": [{"type": "mesh", "file": "sphere.obj"},
                             {"type": "plane", "point": [0, -1, 0], "normal": [0, 1, 0],
                              "material": "floor"}]}
        (folder / "scene.json").write_text(json.dumps(scene, indent=1))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out")
    parser.add_argument("--columns", type=int, default=96)
    parser.add_argument("--rows", type=int, default=48)
    parser.add_argument("--size", default="640x480")
    args = parser.parse_args()
    width, height = (int(x) for x in args.size.split("x"))
    write_scenes(Path(args.out), args.columns, args.rows, (width, height))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
