"""The tradeoff plot: mean error against kernel time, log axes, one panel
per scene. Each point is a median time with its interval as an error bar
and a label at the bar's end; points of (nearly) one error are drawn a
little apart, a row each, so no label or bar covers another's. The Pareto
front is drawn through its points. Needs matplotlib (the `plot` extra);
imported only when a plot is asked for."""

from __future__ import annotations

import math
from pathlib import Path

from ..errors import UserError
from .tradeoff import TradeoffRow, error_key, pareto

MARKERS = "osD^vP*X"  # one per sample count, in the order first measured
ROW_PT = 12  # points drawn closer are moved apart to this (a 7-point label and a gap)
MARGIN = 0.05  # of a panel's height, above and below its points
LABEL_PAD = 6  # points between a bar's end and its label: clear of a front's ring
DPI = 110


def require_matplotlib() -> None:
    """UserError, saying how to install it, unless matplotlib imports."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise UserError("--plot needs matplotlib: pip install matplotlib (the 'plot' extra; "
                        "in a checkout: pip install '.[plot]')") from None


def write_plot(rows: list[TradeoffRow], path: Path) -> None:
    """The plot of `rows` (tradeoff.measure's) as a PNG at `path`."""
    import matplotlib.pyplot as plt

    from ..output.atomic import atomic_write

    fig = figure(rows)
    atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=DPI))
    plt.close(fig)


def figure(rows: list[TradeoffRow]):
    """The plot of `rows` as a matplotlib figure, its labels in place."""
    require_matplotlib()
    import matplotlib

    matplotlib.use("Agg")  # files only, no display needed
    import matplotlib.pyplot as plt

    scenes = list(dict.fromkeys(r.scene for r in rows))
    modes = list(dict.fromkeys(r.mode for r in rows))
    counts = list(dict.fromkeys(r.samples for r in rows))
    colours = {m: plt.get_cmap("tab10" if len(modes) <= 10 else "tab20")(i)
               for i, m in enumerate(modes)}
    markers = {n: MARKERS[i % len(MARKERS)] for i, n in enumerate(counts)}
    most = max(sum(r.scene == s for r in rows) for s in scenes)
    # Tall enough for a row per point: the spread-out points never need
    # more than their rows (with a quarter to spare).
    height = max(5.0, 1.3 + 1.25 * (1 + 2 * MARGIN) * (most - 1) * ROW_PT / 72)
    fig, axes = plt.subplots(1, len(scenes), figsize=(6.8 * len(scenes) + 1.6, height),
                             squeeze=False, layout="constrained", dpi=DPI)
    panels = [[r for r in rows if r.scene == scene] for scene in scenes]
    for ax, mine in zip(axes[0], panels, strict=True):
        _decorate(ax, mine)
    fig.legend(handles=_legend(plt, rows, counts, markers), loc="outside right upper",
               fontsize=8, frameon=False)
    fig.canvas.draw()  # the layout settles: each panel's height in pixels is known
    labels = []
    for ax, mine in zip(axes[0], panels, strict=True):
        labels += _points(ax, mine, colours, markers, list(colours))
    fig.canvas.draw()
    for label, row, ax in labels:
        _keep_inside(label, row, ax)
    return fig


def _legend(plt, rows: list[TradeoffRow], counts: list[int], markers: dict) -> list:
    confidence = min(r.time_confidence for r in rows)
    handles = [plt.Line2D([], [], ls="", marker=markers[n], c="0.4", label=f"{n} spp")
               for n in counts]
    return handles + [
        plt.Line2D([], [], c="black", lw=0.8, marker="o", mfc="none", mec="black",
                   label="Pareto front\n(bold labels)"),
        plt.Line2D([], [], c="0.4", lw=1, marker="|", ms=6,
                   label=f"time: the median\nand its {confidence:.0%}\ninterval"),
        plt.Line2D([], [], ls="", label="points closer\nthan a label are\ndrawn a "
                                        "label apart")]


def _decorate(ax, rows: list[TradeoffRow]) -> None:
    """A panel's scales, axis labels and title."""
    from matplotlib import ticker

    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.xaxis.set_major_formatter(ticker.FormatStrFormatter("%g"))
    ax.xaxis.set_minor_formatter(ticker.FormatStrFormatter("%g"))
    ax.tick_params(axis="x", which="minor", labelsize=7)
    ax.set_xlabel("kernel time per frame (ms): the median and its interval")
    ax.set_ylabel("mean |error| against the float64 reference" +
                  (" at 16x16 samples" if error_key(rows) == "aa_mean_abs_err" else ""))
    r0 = rows[0]
    ax.set_title(f"{Path(r0.scene).name}: {r0.width}x{r0.height}, "
                 f"{len(r0.times_s)} renders per mode; errors at "
                 f"{r0.reference_width}x{r0.reference_height}", fontsize=10, pad=8)
    ax.grid(True, which="both", alpha=0.3)


def _points(ax, rows: list[TradeoffRow], colours: dict, markers: dict, modes: list[str]) -> list:
    """A panel's points, bars, front and labels; the labels, each with its
    row and `ax`."""
    from matplotlib import ticker

    key = error_key(rows)
    front = pareto(rows, key)
    shown, limits = _drawn_errors(rows, key, modes, ROW_PT * DPI / 72 / ax.bbox.height)
    labels = []
    for r in rows:
        ms, y = r.time_s * 1e3, shown[id(r)]
        on_front = any(r is f for f in front)
        ax.errorbar(ms, y, xerr=[[ms - r.time_low_s * 1e3], [r.time_high_s * 1e3 - ms]],
                    fmt=markers[r.samples], c=colours[r.mode], ms=7 if on_front else 5,
                    mec="black" if on_front else "none", mew=1.2, capsize=2, elinewidth=1,
                    zorder=3)
        label = ax.annotate(f"{r.mode} {r.samples} spp", (r.time_high_s * 1e3, y),
                            xytext=(LABEL_PAD, 0), textcoords="offset points", ha="left",
                            va="center", fontsize=7, weight="bold" if on_front else "normal",
                            annotation_clip=False, zorder=4,  # over the front's line
                            bbox={"boxstyle": "square,pad=0.1", "fc": "white", "ec": "none",
                                  "alpha": 0.8})
        label.set_in_layout(False)  # a label is placed inside its axes, after the layout
        labels.append((label, r, ax))
    ax.step([r.time_s * 1e3 for r in front], [shown[id(r)] for r in front], where="post",
            c="black", lw=0.8, zorder=2)
    ax.set_ylim(*limits)
    ax.margins(x=0.3)  # room for the labels at the bars' ends
    low, high = ax.get_xlim()
    decades = math.log10(high / low)
    # As many labelled minor ticks as fit: the width of a panel holds about 15.
    subs = (2, 3, 4, 5, 6, 7, 8, 9) if decades < 1.5 else (2, 3, 5) if decades < 2.5 else (2, 5)
    ax.xaxis.set_minor_locator(ticker.LogLocator(subs=subs))
    return labels


def _keep_inside(label, row: TradeoffRow, ax) -> None:
    """Move a label that spills past its axes' right edge to the left end
    of its bar, and one that fits on neither side above its point."""
    inside = ax.get_window_extent()
    if label.get_window_extent().x1 <= inside.x1:
        return
    y = label.xy[1]
    label.xy, label.xyann = (row.time_low_s * 1e3, y), (-LABEL_PAD, 0)
    label.set_ha("right")
    if label.get_window_extent().x0 < inside.x0:
        label.xy, label.xyann = (row.time_s * 1e3, y), (0, LABEL_PAD)
        label.set_ha("center")
        label.set_va("bottom")


def _drawn_errors(rows: list[TradeoffRow], key: str, modes: list[str], row_share: float
                  ) -> tuple[dict[int, float], tuple[float, float]]:
    """Where each row is drawn (by id), and the panel's y limits: each at
    its error (an error of 0 a decade below the least other), moved as
    little as can be (least squares, in log) for every two to be a row
    apart, a row being `row_share` of the panel's height; in the order of
    their errors, then of the modes."""
    positive = [getattr(r, key) for r in rows if getattr(r, key) > 0]
    floor = min(positive) / 10 if positive else 1e-18
    ordered = sorted(rows, key=lambda r: (max(getattr(r, key), floor), -modes.index(r.mode)))
    levels = [math.log10(max(getattr(r, key), floor)) for r in ordered]
    span = max(levels[-1] - levels[0], 1.0)  # decades a panel shows, at least one
    for _ in range(100):  # the row (in decades) and the span it spreads them over settle
        step = row_share * span * (1 + 2 * MARGIN)
        drawn = spread(levels, step)
        wider = max(drawn[-1] - drawn[0], 1.0)
        if wider <= span * (1 + 1e-6):
            break
        span = wider
    middle, half = (drawn[0] + drawn[-1]) / 2, span * (1 + 2 * MARGIN) / 2
    return ({id(r): 10 ** y for r, y in zip(ordered, drawn, strict=True)},
            (10 ** (middle - half), 10 ** (middle + half)))


def spread(levels: list[float], step: float) -> list[float]:
    """The positions nearest (least squares) to the ascending `levels` with
    neighbours at least `step` apart, in order: the isotonic regression of
    levels[i] - i * step (pooling adjacent violators), plus i * step."""
    blocks: list[list[float]] = []  # [mean, count] of pooled neighbours
    for i, level in enumerate(levels):
        blocks.append([level - i * step, 1])
        while len(blocks) > 1 and blocks[-2][0] > blocks[-1][0]:
            mean, count = blocks.pop()
            blocks[-1] = [(blocks[-1][0] * blocks[-1][1] + mean * count) / (blocks[-1][1] + count),
                          blocks[-1][1] + count]
    pooled = [mean for mean, count in blocks for _ in range(int(count))]
    return [q + i * step for i, q in enumerate(pooled)]
