"""The `pycl-render` command: render, validate, devices."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from .errors import SceneError, UserError
from .image import FORMATS, atomic_write, write_image
from .program import BuildError
from .scene import MAX_SAMPLES, MAX_SIZE, MODELS, PRECISIONS, Scene, load_scene


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="pycl-render",
                                     description="Render Phong-shaded scenes with OpenCL.")
    sub = parser.add_subparsers(dest="command", required=True)

    render = sub.add_parser("render", help="render scenes to images")
    render.add_argument("scenes", nargs="+", metavar="SCENE", help=".toml or .json scene files")
    render.add_argument("-o", "--output", required=True, metavar="OUT",
                        help="image file (.png, .npy, .pfm) for one scene; a directory for several")
    render.add_argument("--precision", choices=PRECISIONS, help="override render.precision")
    render.add_argument("--fast-math", action="store_true", default=None,
                        help="build with -cl-fast-relaxed-math")
    render.add_argument("--reference", action="store_true",
                        help="render with the NumPy float64 reference instead of OpenCL")
    render.add_argument("--device", metavar="SPEC",
                        help="P:D indices or a name substring (default: PYOPENCL_CTX, else the first GPU, else the first device)")
    render.add_argument("--width", type=int, help="override render.width")
    render.add_argument("--height", type=int, help="override render.height")
    render.add_argument("--samples", type=int, help="override render.samples (a perfect square)")
    render.add_argument("--model", choices=MODELS, help="override render.model")
    render.add_argument("--no-shadows", action="store_true", help="render without shadow rays")
    render.add_argument("--timings", metavar="PATH", help="write per-scene timings as JSON")

    validate = sub.add_parser("validate", help="check scene files")
    validate.add_argument("scenes", nargs="+", metavar="SCENE")

    sub.add_parser("devices", help="list OpenCL platforms and devices")

    bench = sub.add_parser("bench", help="time each stage and ray throughput")
    bench.add_argument("scenes", nargs="+", metavar="SCENE")
    bench.add_argument("--repeat", type=int, default=5, metavar="N",
                       help="timed renders per scene, after one warm-up (default 5)")
    bench.add_argument("--json", metavar="PATH", help="write the results as JSON")
    bench.add_argument("--device", metavar="SPEC", help="as for render")
    bench.add_argument("--precision", choices=PRECISIONS)
    bench.add_argument("--fast-math", action="store_true", default=None)
    bench.add_argument("--width", type=int)
    bench.add_argument("--height", type=int)
    bench.add_argument("--samples", type=int)
    bench.add_argument("--model", choices=MODELS)
    bench.add_argument("--no-shadows", action="store_true")
    bench.add_argument("--generic", action="store_true",
                       help="compile every feature in, not only what the scene uses")
    bench.add_argument("--compare-embree", action="store_true",
                       help="also trace the same primary rays with Embree (pip install '.[bench]')")
    return parser


def _overrides(args: argparse.Namespace) -> dict:
    changes = {}
    for name in ("width", "height"):
        value = getattr(args, name)
        if value is not None:
            if not 1 <= value <= MAX_SIZE:
                raise UserError(f"--{name}: must be in [1, {MAX_SIZE}], got {value}")
            changes[name] = value
    if args.samples is not None:
        if not 1 <= args.samples <= MAX_SAMPLES or math.isqrt(args.samples) ** 2 != args.samples:
            raise UserError(f"--samples: must be a perfect square in [1, {MAX_SAMPLES}], got {args.samples}")
        changes["samples"] = args.samples
    if args.precision:
        changes["precision"] = args.precision
    if args.fast_math:
        changes["fast_math"] = True
    if args.model:
        changes["model"] = args.model
    if args.no_shadows:
        changes["shadows"] = False
    return changes


def _frame_suffix(frame: int, frames: int) -> str:
    return f"_{frame:0{max(4, len(str(frames)))}d}"


def _targets(scenes: list[Scene], output: Path) -> list[list[tuple[int, Path]]]:
    """Per scene, the (frame, file) pairs to write; checks the output path."""
    as_directory = len(scenes) > 1 or output.is_dir() or output.suffix == ""
    if as_directory:
        if output.exists() and not output.is_dir():
            raise UserError(f"{output}: -o must be a directory when rendering several scenes")
        stems = [s.stem for s in scenes]
        for stem in stems:
            if stems.count(stem) > 1:
                raise UserError(f"{output}: two scenes named {stem!r} would write the same file")
        folder, files = output, [(s.stem, ".png") for s in scenes]
    else:
        if output.suffix.lower() not in FORMATS:
            raise UserError(f"{output}: unsupported output format {output.suffix!r} "
                            f"(use {', '.join(FORMATS)})")
        if not output.parent.is_dir():
            raise UserError(f"{output}: directory {output.parent} does not exist")
        folder, files = output.parent, [(output.stem, output.suffix)]
    targets = []
    for scene, (stem, suffix) in zip(scenes, files):
        if scene.animation is None:
            targets.append([(1, folder / f"{stem}{suffix}")])
        else:
            n = scene.frame_count
            targets.append([(f, folder / f"{stem}{_frame_suffix(f, n)}{suffix}")
                            for f in range(1, n + 1)])
    if as_directory:
        output.mkdir(parents=True, exist_ok=True)
    return targets


def cmd_render(args: argparse.Namespace) -> int:
    changes = _overrides(args)
    timings_path = Path(args.timings) if args.timings else None
    if timings_path and not timings_path.parent.is_dir():
        raise UserError(f"{timings_path}: directory {timings_path.parent} does not exist")
    loaded = []
    for name in args.scenes:
        start = time.perf_counter()
        scene = load_scene(name)
        if changes:
            scene = scene.with_render(**changes)
        loaded.append((scene, time.perf_counter() - start))
        for warning in scene.warnings:
            print(f"warning: {warning}", file=sys.stderr)
    targets = _targets([s for s, _ in loaded], Path(args.output))

    renderer = None
    if not args.reference:
        from .render import Renderer  # importing pyopencl is only needed here
        renderer = Renderer(args.device)
    timings = []
    for (scene, load_s), frames in zip(loaded, targets):
        for frame, path in frames:
            static = scene.at_frame(frame)
            if renderer is None:
                from .reference import render_reference
                start = time.perf_counter()
                image = render_reference(static)
                build_s, render_s = 0.0, time.perf_counter() - start
                device = "numpy float64 reference (CPU)"
            else:
                result = renderer.render(static)
                image, build_s, render_s = result.image, result.build_s, result.render_s
                device = renderer.label
            start = time.perf_counter()
            write_image(path, image, scene.render.gamma)
            write_s = time.perf_counter() - start
            entry = {"scene": scene.source, "renderer": "reference" if renderer is None else "opencl",
                     "device": device, "load_s": load_s, "build_s": build_s,
                     "render_s": render_s, "write_s": write_s}
            if scene.animation is not None:
                entry["frame"] = frame
            timings.append(entry)
            load_s = 0.0  # a scene is loaded once for all its frames
    if timings_path:
        text = json.dumps(timings, indent=2) + "\n"
        atomic_write(timings_path, lambda f: f.write(text.encode()))
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from .bench import bench_scene, format_result
    from .render import Renderer

    if args.repeat < 1:
        raise UserError(f"--repeat: must be >= 1, got {args.repeat}")
    changes = _overrides(args)
    json_path = Path(args.json) if args.json else None
    if json_path and not json_path.parent.is_dir():
        raise UserError(f"{json_path}: directory {json_path.parent} does not exist")
    for name in args.scenes:  # every scene is checked before any is timed
        load_scene(name)
    renderer = Renderer(args.device)
    results = []
    for name in args.scenes:
        result = bench_scene(renderer, name, args.repeat, changes, args.compare_embree, args.generic)
        print("\n".join(format_result(result)), flush=True)
        results.append(result)
    if json_path:
        text = json.dumps(results, indent=2) + "\n"
        atomic_write(json_path, lambda f: f.write(text.encode()))
    return 0


def cmd_validate(args: argparse.Namespace) -> int:
    status = 0
    for name in args.scenes:
        try:
            scene = load_scene(name)
        except SceneError as exc:
            print(exc)
            status = 2
            continue
        for warning in scene.warnings:
            print(f"warning: {warning}")
        print(f"{name}: ok")
    return status


def cmd_devices(args: argparse.Namespace) -> int:
    from .device import describe_devices

    print("\n".join(describe_devices()))
    return 0


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    command = {"render": cmd_render, "validate": cmd_validate, "devices": cmd_devices,
               "bench": cmd_bench}[args.command]
    try:
        return command(args)
    except (SceneError, UserError) as exc:
        print(f"pycl-render: {exc}", file=sys.stderr)
        return 2
    except BuildError as exc:  # not the user's doing: the device's compiler refused the kernels
        print(f"pycl-render: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
