"""`pycl-render tradeoff`: every numerical mode and sample count of a scene,
timed and held against the reference (tools/tradeoff.py), as a table,
JSON, a plot and a recommendation."""

from __future__ import annotations

import argparse
import json
import sys

from ..errors import UserError
from ..output.atomic import atomic_write
from ..scene.load import load_with_overrides
from ..tools.tradeoff import Recommendation, TradeoffRow
from . import options

DEFAULT_REFERENCE_PIXELS = 160 * 120
# 20 renders: the 6th smallest to the 6th largest time holds the median with
# 96 % confidence, so five stray renders on either side (another process
# woke up) move no interval.
DEFAULT_REPEAT = 20
MIN_GAIN_PERCENT = 10


def add_parser(sub) -> None:
    p = sub.add_parser(
        "tradeoff", help="measure speed against accuracy for every mode",
        description="For each scene, render every mode (precision x fast math x triangle test) "
                    "at each sample count: the median kernel time over --repeat renders at full "
                    "size, the modes timed in alternation (round r of every mode before round "
                    "r+1 of any), each time divided by its round's load (the median, over the "
                    "modes, of a mode's time in the round over its median time: a busy "
                    "round slows every mode), and its interval: the k-th smallest to the "
                    "k-th largest time, k the largest for which they hold the true median "
                    "with at least 95 % confidence (distribution-free); and the error against "
                    "the NumPy "
                    "float64 reference at the same sample count, measured at a reduced size "
                    "(--reference-pixels). A mode is faster than another only when their "
                    "intervals do not overlap.")
    p.add_argument("scenes", nargs="+", metavar="SCENE", help=".toml or .json scene files")
    p.add_argument("--modes", default="all", metavar="LIST",
                   help="comma-separated modes: fp32 or fp64, optionally +fast and +moller "
                        "(e.g. fp32,fp32+fast,fp64+moller); default all 8")
    p.add_argument("--samples", default=None, metavar="LIST",
                   help="comma-separated sample counts, perfect squares (e.g. 1,4,16); default "
                        "the scene's. With several, each row also gets aa_psnr_db, the PSNR "
                        "against a 16x16-sample reference")
    p.add_argument("--repeat", type=int, default=DEFAULT_REPEAT, metavar="N",
                   help="timed renders per mode, after one warm-up (default "
                        f"{DEFAULT_REPEAT}: the interval is the 6th smallest to the 6th largest "
                        "time, 96 %% confidence; at least 6 for a 95 %% interval)")
    options.add_size(p)
    p.add_argument("--reference-pixels", type=int, default=DEFAULT_REFERENCE_PIXELS, metavar="N",
                   help="measure errors at the render's aspect with at most N pixels (default "
                        f"{DEFAULT_REFERENCE_PIXELS}, 160x120: the reference is brute force)")
    p.add_argument("--target-psnr", type=float, metavar="DB",
                   help="recommend, per scene, the fastest mode that reaches DB; when others "
                        "that reach it tie with it within noise (their intervals overlap its), "
                        "say so and pick the most accurate of them, then the simplest build. "
                        "With its speed-up over the most accurate mode and the speed-up's "
                        "interval ('recommended' in the JSON)")
    p.add_argument("--min-gain", type=float, default=MIN_GAIN_PERCENT, metavar="PERCENT",
                   help="with --target-psnr: a mode counts as faster only when its interval "
                        "lies more than PERCENT below the other's; closer, they tie (default "
                        f"{MIN_GAIN_PERCENT:g}: run to run, modes on a CPU move by a few percent; "
                        "0: a tie only within noise)")
    p.add_argument("--generic", action="store_true",
                   help="measure each mode twice: specialised for the scene (the default "
                        "build) and with every feature compiled in ('+generic'), to show what "
                        "specialisation gains on this scene")
    p.add_argument("--json", metavar="PATH", help="write the rows as a JSON list")
    p.add_argument("--plot", metavar="PATH.png",
                   help="write a PNG: mean error against time, each time's interval as an "
                        "error bar and every point labelled, log axes, a panel per scene "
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


def format_table(rows: list[TradeoffRow]) -> list[str]:
    several = len({r.samples for r in rows}) > 1
    head = f"{'mode':<26} {'spp':>4} {'time ms':>9} {'interval ms':>15} {'max err':>9} " \
           f"{'mean err':>9} {'PSNR dB':>8} {'changed':>8}" + \
           (f" {'AA PSNR':>8}" if several else "")
    lines = []
    for scene in dict.fromkeys(r.scene for r in rows):
        mine = [r for r in rows if r.scene == scene]
        r0 = mine[0]
        lines += [f"{scene}: {r0.width}x{r0.height}, errors at "
                  f"{r0.reference_width}x{r0.reference_height}; time: the median of "
                  f"{len(r0.times_s)} renders, each over its round's load, interval: "
                  f"{r0.time_confidence * 100:.0f} % confidence", head]
        for r in mine:
            interval = f"{r.time_low_s * 1e3:.2f}-{r.time_high_s * 1e3:.2f}"
            lines.append(f"{r.mode:<26} {r.samples:>4} {r.time_s * 1e3:>9.2f} "
                         f"{interval:>15} {r.max_abs_err:>9.2e} {r.mean_abs_err:>9.2e} "
                         f"{_db(r.psnr_db):>8} {r.frac_pixels_changed * 100:>7.2f}%" +
                         (f" {_db(r.aa_psnr_db):>8}" if several else ""))
    return lines


def run(args: argparse.Namespace) -> int:
    from ..opencl.renderer import Renderer
    from ..tools.tradeoff import MIN_REPEAT, measure, parse_modes

    try:
        modes = parse_modes(args.modes)
    except ValueError as exc:
        raise UserError(f"--modes: {exc}") from None
    samples = _sample_counts(args.samples)
    if args.repeat < 1:
        raise UserError(f"--repeat: must be >= 1, got {args.repeat}")
    if not 0 <= args.min_gain < 100:
        raise UserError(f"--min-gain: a percentage in [0, 100), got {args.min_gain:g}")
    if args.reference_pixels < 1:
        raise UserError(f"--reference-pixels: must be >= 1, got {args.reference_pixels}")
    changes = options.size_overrides(args)
    json_path, plot_path = options.output_file(args.json), options.output_file(args.plot)
    if plot_path is not None:
        if plot_path.suffix.lower() != ".png":
            raise UserError(f"{plot_path}: --plot writes a PNG (name it .png)")
        from ..tools.tradeoff_plot import require_matplotlib

        require_matplotlib()  # before the measuring, not after it
    policy = options.read_policy(args)
    scenes = []
    for name in args.scenes:  # every scene is checked before any is measured
        scenes.append(load_with_overrides(name, changes, policy).at_frame(1))
    renderer = Renderer(args.device)
    warn = lambda message: print(f"warning: {message}", file=sys.stderr)  # noqa: E731
    progress = (lambda message: print(f"  {message}", file=sys.stderr, flush=True)) \
        if sys.stderr.isatty() else (lambda message: None)
    if args.repeat < MIN_REPEAT:
        warn(f"--repeat {args.repeat}: too few renders for a 95 % interval of the median "
             f"(at least {MIN_REPEAT}); the intervals are the ranges of the times, at lower "
             "confidence (the table says which)")
    rows, marks = [], {}
    for scene in scenes:
        mine = measure(renderer, scene, modes, samples or [scene.render.samples], args.repeat,
                       args.reference_pixels, args.generic, warn, progress)
        rows += mine
        print("\n".join(format_table(mine)), flush=True)
        _warn_noise(scene.source, mine, args.repeat, warn)
        if args.target_psnr is not None:
            print("\n".join(_recommendation(scene.source, mine, args.target_psnr,
                                             args.min_gain / 100, marks)), flush=True)
        print(flush=True)
    if json_path:
        text = json.dumps([{**r.to_json(), **marks.get(id(r), {})} for r in rows],
                          indent=2) + "\n"
        atomic_write(json_path, lambda f: f.write(text.encode()))
    if plot_path and not rows:
        warn(f"{plot_path}: not written: no mode could be measured")
    elif plot_path:
        from ..tools.tradeoff_plot import write_plot

        write_plot(rows, plot_path)
    return 0


def _warn_noise(scene: str, rows: list[TradeoffRow], repeat: int, warn) -> None:
    """One warning when some interval is wide: on a busy machine every
    comparison turns into a tie."""
    from ..tools.tradeoff import NOISY, noisy

    loads = rows[0].round_loads if rows else []
    if loads and max(loads) > (1 + NOISY) * min(loads):
        warn(f"{scene}: a busy machine: some rounds of renders ran "
             f"{max(loads) / min(loads):.1f}x slower than others (every time is divided by "
             "its round's load)")
    wide = noisy(rows)
    if wide:
        worst = max(wide, key=lambda r: (r.time_high_s - r.time_low_s) / r.time_s)
        spread = (worst.time_high_s - worst.time_low_s) / worst.time_s
        warn(f"{scene}: noisy times: {len(wide)} of {len(rows)} intervals are wider than "
             f"{NOISY:.0%} of their median (the widest, {worst.mode} {worst.samples} spp: "
             f"{worst.time_low_s * 1e3:.2f}-{worst.time_high_s * 1e3:.2f} ms, "
             f"{spread:.0%}); is the machine busy? A quiet machine or more renders "
             f"(--repeat {2 * repeat}) narrow them")


def _recommendation(scene: str, rows: list[TradeoffRow], target: float, min_gain: float,
                    marks: dict[int, dict]) -> list[str]:
    """The recommendation's lines (tradeoff.recommend), with what the JSON
    adds to each row of `rows` in `marks` (by id)."""
    from ..tools.tradeoff import recommend

    for row in rows:
        marks[id(row)] = {"recommended": False}
    choice = recommend(rows, target, min_gain)
    if choice:
        row = choice.row
        marks[id(row)] = {"recommended": True, "speedup_vs_most_accurate": choice.speedup,
                          "speedup_interval": [choice.speedup_low, choice.speedup_high],
                          "tied_with": [_label(r) for r in choice.tied if r is not row]}
    return _advice(scene, choice, target, min_gain)


def _label(row: TradeoffRow) -> str:
    return f"{row.mode} {row.samples} spp"


def _ms(row: TradeoffRow) -> str:
    """'31.20 ms (30.95-31.62)': the median and its interval."""
    return (f"{row.time_s * 1e3:.2f} ms ({row.time_low_s * 1e3:.2f}-"
            f"{row.time_high_s * 1e3:.2f})")


def _advice(scene: str, choice: Recommendation | None, target: float, min_gain: float) -> list[str]:
    """The recommendation lines of tradeoff.recommend's `choice`."""
    if not choice:
        return [f"{scene}: no mode reaches {target:g} dB"]
    r, best, key, tied = choice.row, choice.most_accurate, choice.key, choice.tied
    what = "PSNR against 16x16 samples" if key == "aa_psnr_db" else "PSNR"
    within = "within noise" + (f" and {min_gain * 100:g} %" if min_gain > 0 else "")
    lines = [f"{scene}: recommended for {target:g} dB ({what}): {_label(r)}, {_ms(r)}, "
             f"{_db(getattr(r, key))} dB"]
    if len(tied) > 1:
        others = ", ".join(_label(t) + (f" (the fastest, {_ms(t)})"
                                        if t is choice.fastest else "")
                           for t in tied if t is not r)
        lines.append(f"  a tie ({within}) with {others}; of the {len(tied)}, the most "
                     "accurate (then the simplest build) is recommended")
    else:
        lines.append(f"  faster than every other mode reaching it, beyond {within}")
    if r is best:
        lines.append("  it is the most accurate mode too")
    elif not choice.apart:
        lines.append(f"  {within} of the most accurate, {_label(best)}, {_ms(best)}")
    else:
        lines.append(f"  {choice.speedup:.2f}x ({choice.speedup_low:.2f}-"
                     f"{choice.speedup_high:.2f}x) faster than the most accurate, "
                     f"{_label(best)}, {_ms(best)}")
    return lines
