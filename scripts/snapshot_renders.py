"""Render every shipped scene to .npy, and compare two such snapshots bit for bit.

    python scripts/snapshot_renders.py render DIR [--reference]
    python scripts/snapshot_renders.py compare DIR_A DIR_B

`render` writes, for every OpenCL device, every scene in scenes/ (every
frame of an animation) and every kernel path (packets, rays through the
binary tree, rays through the wide8 tree), the linear image in fp32, fp64
and fp32 with fast math (and the NumPy reference's with --reference). It uses only the public
API, so a checkout from before a refactoring can take the same snapshot
(`PYTHONPATH=/path/to/old/checkout python scripts/snapshot_renders.py ...`).
`compare` exits 1 unless both folders hold the same files with equal pixels.
"""

from __future__ import annotations

import argparse
import sys
from itertools import product
from pathlib import Path

import numpy as np

SCENES = Path(__file__).resolve().parent.parent / "scenes"
MODES = {"fp32": {"precision": "fp32"}, "fp64": {"precision": "fp64"},
         "fast": {"precision": "fp32", "fast_math": True}}
PATHS = {"packets": {"kernels": "packets"}, "rays": {"kernels": "rays"},
         "wide8": {"kernels": "rays", "ray_bvh": "wide8"}}


def device_specs() -> list[str]:
    """Every device as the renderer numbers them (pip-installed runtimes
    first): through the package's own list, wherever the checkout keeps it."""
    try:
        from pycl_render.opencl.devices import all_devices
    except ImportError:  # a checkout from before the subpackages
        from pycl_render.device import all_devices
    return [f"{p}:{d}" for p, d, _ in all_devices()]


def render(folder: Path, reference: bool, devices: list[str] | None) -> None:
    from pycl_render import Renderer, load_scene, render_reference

    folder.mkdir(parents=True, exist_ok=True)
    scenes = sorted(p for p in SCENES.iterdir() if p.suffix in (".toml", ".json"))
    for spec in devices or device_specs():
        renderer = Renderer(spec)
        tag = spec.replace(":", "-")
        for path in scenes:
            scene = load_scene(path)
            for frame in range(1, scene.frame_count + 1):
                for (mode, changes), (kind, route) in product(MODES.items(), PATHS.items()):
                    chosen = scene.with_render(**changes, **route).at_frame(frame)
                    image = renderer.render(chosen).image
                    np.save(folder / f"{tag}_{path.stem}_{mode}_{kind}_{frame:02d}.npy", image)
            print(f"{spec} {path.name}: {scene.frame_count} frame(s) x {len(MODES)} modes "
                  f"x {len(PATHS)} paths", flush=True)
    if reference:
        for path in scenes:
            scene = load_scene(path)
            for frame in range(1, scene.frame_count + 1):
                np.save(folder / f"ref_{path.stem}_{frame:02d}.npy",
                        render_reference(scene.at_frame(frame)))
            print(f"reference {path.name}", flush=True)


def compare(a: Path, b: Path) -> int:
    names_a = {p.name for p in a.glob("*.npy")}
    names_b = {p.name for p in b.glob("*.npy")}
    status = 0
    for name in sorted(names_a ^ names_b):
        print(f"only in {'A' if name in names_a else 'B'}: {name}")
        status = 1
    same = 0
    for name in sorted(names_a & names_b):
        x, y = np.load(a / name), np.load(b / name)
        if x.dtype != y.dtype or x.shape != y.shape or not np.array_equal(x, y):
            diff = (np.abs(x.astype(np.float64) - y.astype(np.float64)).max()
                    if x.shape == y.shape else "shape")
            print(f"differs: {name} (max abs {diff})")
            status = 1
        else:
            same += 1
    print(f"{same} of {len(names_a | names_b)} images identical")
    return status


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    r = sub.add_parser("render")
    r.add_argument("folder", type=Path)
    r.add_argument("--reference", action="store_true")
    r.add_argument("--devices", help="comma-separated P:D specs (default: every device)")
    c = sub.add_parser("compare")
    c.add_argument("a", type=Path)
    c.add_argument("b", type=Path)
    args = parser.parse_args()
    if args.command == "render":
        render(args.folder, args.reference, args.devices and args.devices.split(","))
        return 0
    return compare(args.a, args.b)


if __name__ == "__main__":
    sys.exit(main())
