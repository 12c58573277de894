"""`pycl-render tradeoff`: every numerical mode and sample count of a scene,
timed and held against the reference (tradeoff.py), as a table, JSON, a
plot and a recommendation."""

from __future__ import annotations

import argparse
import json
import sys

from ..errors import UserError
from ..image import atomic_write
from ..scene import load_scene
from . import options

DEFAULT_REFERENCE_PIXELS = 160 * 120


def add_parser(sub) -> None:
    p = sub.add_parser(
        "tradeoff", help="measure speed against accuracy for every mode",
        description="For each scene, render every mode (precision x fast math x triangle test) "
                    "at each sample count: the median kernel time over --repeat renders at full "
                    "size, and the error against the NumPy float64 reference at the same sample "
                    "count, measured at a reduced size (--reference-pixels).")
    p.add_argument("scenes", nargs="+", metavar="SCENE", help=".toml or .json scene files")
    p.add_argument("--modes", default="all", metavar="LIST",
                   help="comma-separated modes: fp32 or fp64, optionally +fast and +moller "
                        "(e.g. fp32,fp32+fast,fp64+moller); default all 8")
    p.add_argument("--samples", default=None, metavar="LIST",
                   help="comma-separated sample counts, perfect squares (e.g. 1,4,16); default "
                        "the scene's. With several, each row also gets aa_psnr_db, the PSNR "
                        "against a 16x16-sample reference")
    p.add_argument("--repeat", type=int, default=3, metavar="N",
                   help="timed renders per mode, after one warm-up (default 3)")
    options.add_size(p)
    p.add_argument("--reference-pixels", type=int, default=DEFAULT_REFERENCE_PIXELS, metavar="N",
                   help="measure errors at the render's aspect with at most N pixels (default "
                        f"{DEFAULT_REFERENCE_PIXELS}, 160x120: the reference is brute force)")
    p.add_argument("--target-psnr", type=float, metavar="DB",
                   help="print the fastest mode that reaches DB on each scene, and its speed-up "
                        "over the most accurate one (marked 'recommended' in the JSON)")
    p.add_argument("--generic", action="store_true",
                   help="measure each mode twice: specialised for the scene (the default "
                        "build) and with every feature compiled in ('+generic'), to show what "
                        "specialisation gains on this scene")
    p.add_argument("--json", metavar="PATH", help="write the rows as a JSON list")
    p.add_argument("--plot", metavar="PATH.png",
                   help="write a PNG: mean error against time, log axes, a panel per scene "
                        "(needs matplotlib: pip install matplotlib, the 'plot' extra)")
    options.add_device(p)
    options.add_allow_path(p)


def _sample_counts(text: str | None) -> list[int] | None:
    if text is None:
        return None
    try:
        counts = [int(x) for x in text.split(",")]
    except ValueError:
        raise UserError(f"--samples: a comma-separated list of integers, got {text!r}") from None
    return list(dict.fromkeys(options.sample_count(n, of_list=True) for n in counts))


def _db(value: float | None) -> str:
    return "inf" if value is None else f"{value:.1f}"


def format_table(rows: list[dict]) -> list[str]:
    several = len({r["samples"] for r in rows}) > 1
    head = f"{'mode':<26} {'spp':>4} {'time ms':>9} {'max err':>9} {'mean err':>9} " \
           f"{'PSNR dB':>8} {'changed':>8}" + (f" {'AA PSNR':>8}" if several else "")
    lines = []
    for scene in dict.fromkeys(r["scene"] for r in rows):
        mine = [r for r in rows if r["scene"] == scene]
        r0 = mine[0]
        lines += [f"{scene}: {r0['width']}x{r0['height']}, errors at "
                  f"{r0['reference_width']}x{r0['reference_height']}", head]
        for r in mine:
            lines.append(f"{r['mode']:<26} {r['samples']:>4} {r['time_s'] * 1e3:>9.2f} "
                         f"{r['max_abs_err']:>9.2e} {r['mean_abs_err']:>9.2e} "
                         f"{_db(r['psnr_db']):>8} {r['frac_pixels_changed'] * 100:>7.2f}%" +
                         (f" {_db(r['aa_psnr_db']):>8}" if several else ""))
    return lines


def run(args: argparse.Namespace) -> int:
    from ..render import Renderer
    from ..tradeoff import measure, parse_modes, recommend

    try:
        modes = parse_modes(args.modes)
    except ValueError as exc:
        raise UserError(f"--modes: {exc}") from None
    samples = _sample_counts(args.samples)
    if args.repeat < 1:
        raise UserError(f"--repeat: must be >= 1, got {args.repeat}")
    if args.reference_pixels < 1:
        raise UserError(f"--reference-pixels: must be >= 1, got {args.reference_pixels}")
    changes = options.size_overrides(args)
    json_path, plot_path = options.output_file(args.json), options.output_file(args.plot)
    if plot_path is not None:
        if plot_path.suffix.lower() != ".png":
            raise UserError(f"{plot_path}: --plot writes a PNG (name it .png)")
        from ..tradeoff_plot import require_matplotlib

        require_matplotlib()  # before the measuring, not after it
    policy = options.read_policy(args)
    scenes = []
    for name in args.scenes:  # every scene is checked before any is measured
        scene = load_scene(name, policy)
        scenes.append(scene.with_render(**changes).at_frame(1) if changes else scene.at_frame(1))
    renderer = Renderer(args.device)
    warn = lambda message: print(f"warning: {message}", file=sys.stderr)  # noqa: E731
    progress = (lambda message: print(f"  {message}", file=sys.stderr, flush=True)) \
        if sys.stderr.isatty() else (lambda message: None)
    rows = []
    for scene in scenes:
        mine = measure(renderer, scene, modes, samples or [scene.render.samples], args.repeat,
                       args.reference_pixels, args.generic, warn, progress)
        choice = None
        if args.target_psnr is not None:
            for row in mine:
                row["recommended"] = False
            choice = recommend(mine, args.target_psnr)
            if choice:
                choice["row"]["recommended"] = True
                choice["row"]["speedup_vs_most_accurate"] = choice["speedup"]
        rows += mine
        print("\n".join(format_table(mine)), flush=True)
        if args.target_psnr is not None:
            print(_advice(scene.source, choice, args.target_psnr), flush=True)
        print(flush=True)
    if json_path:
        text = json.dumps(rows, indent=2) + "\n"
        atomic_write(json_path, lambda f: f.write(text.encode()))
    if plot_path:
        from ..tradeoff_plot import write_plot

        write_plot(rows, plot_path)
    return 0


def _advice(scene: str, choice: dict | None, target: float) -> str:
    """The recommendation line of tradeoff.recommend's `choice`."""
    if not choice:
        return f"{scene}: no mode reaches {target:g} dB"
    r, best, key = choice["row"], choice["most_accurate"], choice["key"]
    what = "PSNR against 16x16 samples" if key == "aa_psnr_db" else "PSNR"
    return (f"{scene}: fastest mode reaching {target:g} dB ({what}): {r['mode']}, "
            f"{r['samples']} spp, {r['time_s'] * 1e3:.2f} ms, {_db(r[key])} dB; "
            f"{choice['speedup']:.2f}x faster than the most accurate, {best['mode']} "
            f"{best['samples']} spp ({best['time_s'] * 1e3:.2f} ms)")


