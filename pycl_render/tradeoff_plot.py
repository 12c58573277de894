"""The tradeoff plot: mean error against kernel time, log axes, one panel
per scene, the Pareto front marked and every point labelled. Needs
matplotlib (the `plot` extra); imported only when a plot is asked for."""

from __future__ import annotations

from pathlib import Path

from .errors import UserError
from .tradeoff import error_key, pareto

# Label placements (points), cycled along each panel's points by time:
# neighbours, often at one error, get different heights and sides.
OFFSETS = ((5, 5), (5, -12), (-60, 14), (5, 22), (-60, -20), (5, -28))


def require_matplotlib() -> None:
    """UserError, saying how to install it, unless matplotlib imports."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise UserError("--plot needs matplotlib: pip install matplotlib (the 'plot' extra; "
                        "in a checkout: pip install '.[plot]')") from None


def write_plot(rows: list[dict], path: Path) -> None:
    require_matplotlib()
    import matplotlib

    matplotlib.use("Agg")  # files only, no display needed
    import matplotlib.pyplot as plt
    from matplotlib import ticker

    from .image import atomic_write

    scenes = list(dict.fromkeys(r["scene"] for r in rows))
    fig, axes = plt.subplots(1, len(scenes), figsize=(6.4 * len(scenes), 4.8), squeeze=False)
    for ax, scene in zip(axes[0], scenes, strict=True):
        mine = sorted((r for r in rows if r["scene"] == scene), key=lambda r: r["time_s"])
        key = error_key(mine)
        front = pareto(mine, key)
        positive = [r[key] for r in mine if r[key] > 0]
        floor = min(positive) / 10 if positive else 1e-18  # an error of 0 is drawn here

        def point(r, floor=floor, key=key):
            return r["time_s"] * 1e3, max(r[key], floor)

        for i, r in enumerate(mine):
            on_front = r in front
            ax.scatter(*point(r), c="tab:red" if on_front else "tab:blue",
                       s=36 if on_front else 20, zorder=3)
            ax.annotate(f"{r['mode']} {r['samples']}spp", point(r), fontsize=7,
                        xytext=OFFSETS[i % len(OFFSETS)], textcoords="offset points")
        ax.step(*zip(*(point(r) for r in front), strict=True), where="post", c="tab:red", lw=1,
                label="Pareto front")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_major_formatter(ticker.FormatStrFormatter("%g"))
        ax.xaxis.set_minor_formatter(ticker.FormatStrFormatter("%g"))
        ax.tick_params(axis="x", which="minor", labelsize=7)
        ax.set_xlabel("kernel time per frame (ms)")
        ax.set_ylabel("mean |error| against the float64 reference" +
                      (" at 16x16 samples" if key == "aa_mean_abs_err" else ""))
        ax.set_title(Path(scene).name, fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=110))
    plt.close(fig)
