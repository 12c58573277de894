"""`pycl-render tradeoff`: modes, the error measures, the time intervals and
the round robin, the recommendation (ties within noise) and the Pareto
front, the plot's labels, and the command end to end (table, JSON, plot)."""

from __future__ import annotations

import json
import math
import re
import sys
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import SCENES, requires_device

from pycl_render.cli import main
from pycl_render.cli.tradeoff import DEFAULT_REPEAT
from pycl_render.reference.renderer import render_reference
from pycl_render.tools import tradeoff_plot
from pycl_render.tools.tradeoff import (
    ALL_MODES,
    CONFIDENCE,
    MIN_REPEAT,
    Mode,
    TradeoffRow,
    error_key,
    errors,
    median_interval,
    noisy,
    pareto,
    parse_modes,
    recommend,
    reference_size,
    round_loads,
    round_robin,
)

ROW_KEYS = {"scene", "precision", "fast_math", "triangle_test", "samples", "time_s",
            "time_low_s", "time_high_s", "time_confidence", "times_s", "max_abs_err",
            "mean_abs_err", "psnr_db", "frac_pixels_changed", "aa_psnr_db"}


def test_modes():
    assert len(ALL_MODES) == 8 and len({m.name for m in ALL_MODES}) == 8
    assert [m.name for m in parse_modes("all")] == [m.name for m in ALL_MODES]
    modes = parse_modes("fp32, fp64+fast+moller,fp32")
    assert [m.name for m in modes] == ["fp32", "fp64+fast+moller"]
    assert modes[1].fast_math and modes[1].triangle_test == "moller"
    for bad in ("fp16", "fp32+slow", ""):
        with pytest.raises(ValueError):
            parse_modes(bad)


def test_reference_size_keeps_the_aspect_under_the_cap():
    assert reference_size(100, 50, 10_000) == (100, 50)
    w, h = reference_size(1280, 720, 160 * 120)
    assert w * h <= 160 * 120 and abs(w / h - 16 / 9) < 0.02
    assert reference_size(16384, 1, 10) == (10, 1)


def test_error_measures():
    reference = np.full((2, 2, 3), 0.5)
    same = errors(reference.astype(np.float32), reference, 1.0)
    assert same == {"max_abs_err": 0.0, "mean_abs_err": 0.0, "psnr_db": None,
                    "frac_pixels_changed": 0.0}
    image = reference.copy()
    image[0, 0, 0] = 0.6  # one channel of one pixel: 0.1 off
    e = errors(image, reference, 1.0)
    assert math.isclose(e["max_abs_err"], 0.1) and math.isclose(e["mean_abs_err"], 0.1 / 12)
    assert math.isclose(e["psnr_db"], 10 * math.log10(12 / 0.01))
    assert e["frac_pixels_changed"] == 0.25


def row(**fields) -> TradeoffRow:
    """A row as measure makes it, of the fields given (the others plain)."""
    plain = {"scene": "s", "mode": "fp32", "precision": "fp32", "fast_math": False,
             "triangle_test": "watertight", "samples": 1, "generic": False, "width": 64,
             "height": 36, "reference_width": 64, "reference_height": 36, "time_s": 1.0,
             "time_low_s": 1.0, "time_high_s": 1.0, "time_confidence": 0.96, "raw_time_s": 1.0,
             "times_s": [1.0], "round_loads": [1.0], "max_abs_err": 0.0, "mean_abs_err": 0.0,
             "psnr_db": None, "frac_pixels_changed": 0.0}
    return TradeoffRow(**{**plain, **fields})


def rows_of(*specs):
    """Rows as measure makes them: (mode, samples, median, interval, PSNR, error);
    the mode's name says its build."""
    return [row(mode=m, samples=n, time_s=t, time_low_s=lo, time_high_s=hi, psnr_db=p,
                max_abs_err=err, mean_abs_err=err, fast_math="fast" in m,
                generic="generic" in m, triangle_test="moller" if "moller" in m else "watertight")
            for m, n, t, (lo, hi), p, err in specs]


def test_recommendation_and_front():
    rows = rows_of(("fp32+fast", 1, 1.0, (0.9, 1.1), 50.0, 1e-3),
                   ("fp32", 1, 1.5, (1.4, 1.6), 70.0, 1e-5),
                   ("fp64", 1, 3.0, (2.9, 3.1), None, 0.0),
                   ("fp64+moller", 1, 4.0, (3.9, 4.1), 300.0, 1e-15))
    choice = recommend(rows, 60)
    assert choice.row.mode == "fp32" and choice.most_accurate.mode == "fp64"
    assert [r.mode for r in choice.tied] == ["fp32"]  # apart from every other
    assert choice.speedup == 2.0
    assert (choice.speedup_low, choice.speedup_high) == (2.9 / 1.6, 3.1 / 1.4)
    assert recommend(rows, 1e9).row.mode == "fp64"  # identical to the reference: infinite
    assert [r.mode for r in pareto(rows)] == ["fp32+fast", "fp32", "fp64"]
    assert error_key(rows) == "mean_abs_err"
    assert error_key(rows + rows_of(("fp32", 4, 5.0, (5, 5), 70.0, 1e-5))) == "aa_mean_abs_err"


def test_a_tie_within_noise_picks_the_more_accurate_then_the_simpler_build():
    # fp32+fast is faster by its median, but the intervals overlap: a tie.
    rows = rows_of(("fp32+fast", 1, 1.0, (0.9, 1.25), 50.0, 1e-3),
                   ("fp32", 1, 1.1, (1.0, 1.3), 70.0, 1e-5),
                   ("fp64", 1, 2.0, (1.9, 2.1), None, 0.0))
    choice = recommend(rows, 40)
    assert choice.fastest.mode == "fp32+fast" and choice.row.mode == "fp32"
    assert {r.mode for r in choice.tied} == {"fp32+fast", "fp32"}
    assert choice.speedup_low > 1  # fp64 is slower beyond the noise
    # One error (float noise apart) and one time: the simplest build.
    alike = rows_of(("fp32+fast+moller", 1, 1.0, (0.9, 1.2), 70.0, 1e-5),
                    ("fp32+moller", 1, 1.05, (0.9, 1.2), 70.01, 1e-5),
                    ("fp32", 1, 1.1, (1.0, 1.2), 70.02, 1e-5),
                    ("fp32+generic", 1, 1.0, (0.95, 1.2), 70.02, 1e-5))
    assert recommend(alike, 40).row.mode == "fp32"
    # More accurate by more than float rounding (3 dB): the more accurate.
    sharper = rows_of(("fp32+fast", 1, 1.0, (0.9, 1.2), 73.5, 1e-5),
                      ("fp32", 1, 1.1, (1.0, 1.2), 70.0, 1e-5))
    assert recommend(sharper, 40).row.mode == "fp32+fast"
    # Overlapping the fastest is what ties: apart from it, a row is slower;
    # but by less than min_gain apart (default 10 %) is no gain, a tie.
    apart = rows_of(("fp32+fast", 1, 1.0, (0.9, 1.09), 50.0, 1e-3),
                    ("fp32", 1, 1.2, (1.1, 1.3), 70.0, 1e-5))
    assert recommend(apart, 40, min_gain=0).row.mode == "fp32+fast"
    assert recommend(apart, 40).row.mode == "fp32"
    assert recommend(apart, 40, min_gain=0.009).row.mode == "fp32+fast"  # 1.09 * 1.009


def test_median_interval_is_the_order_statistics_that_hold_the_median():
    times = [0.5, 0.1, 1.2, 0.3, 0.9, 0.7, 1.1, 0.2, 0.4, 0.8, 1.0, 0.6]  # 0.1 .. 1.2
    low, high, coverage = median_interval(times)
    # The 3rd smallest and largest of 12: P(3 <= Binomial(12, 1/2) <= 9).
    assert (low, high) == (0.3, 1.0)
    assert math.isclose(coverage, sum(math.comb(12, i) for i in range(3, 10)) / 2 ** 12)
    assert coverage >= CONFIDENCE > _coverage(12, 4)  # the next narrower misses 95 %
    # The default repeat, as --help states it: the 6th smallest to the 6th largest.
    assert median_interval(range(DEFAULT_REPEAT))[:2] == (5, DEFAULT_REPEAT - 6)
    assert median_interval([2.0, 1.0, 3.0]) == (1.0, 3.0, 0.75)  # too few: the range
    assert median_interval([4.0]) == (4.0, 4.0, 0.0)
    assert MIN_REPEAT == 6 and _coverage(6, 1) >= CONFIDENCE > _coverage(5, 1)


def _coverage(n, k):
    return sum(math.comb(n, i) for i in range(k, n - k + 1)) / 2 ** n


def test_modes_are_timed_round_robin():
    calls = []
    times = round_robin(["a", "b", "c"], 3, lambda job: calls.append(job) or len(calls))
    assert calls == list("abc") + list("abc") + list("bca") + list("cab")  # warm-ups first
    assert times == [[4, 9, 11], [5, 7, 12], [6, 8, 10]]


@dataclass(frozen=True)
class Renamed(Mode):
    """One build under another name: equal to its original by construction."""

    label: str = ""

    @property
    def name(self) -> str:
        return self.label


class DriftingMachine:
    """A renderer of known kernel times: fp64 takes twice fp32's; the
    machine slows down 2 % with every render, with a wobble of +-3 %, and
    takes twice as long for rounds 3 to 7 of 3 jobs (another process).
    Its images are the reference's."""

    def __init__(self, device=None):
        self.renders = 0

    def program(self, features):
        return None, 0.0

    def render(self, scene, features, rows=None):
        if rows is None:
            return SimpleNamespace(image=render_reference(scene))
        self.renders += 1
        busy = 2 if 13 <= self.renders <= 27 else 1  # the 3 warm-ups come first
        fp32_s = 0.010 * busy * (1 + 0.02 * self.renders) * \
            (1 + 0.015 * (self.renders * 7 % 5 - 2))
        return SimpleNamespace(stage_s={"primary": fp32_s * (2 if features.precision == "fp64"
                                                            else 1)})


def test_one_build_under_two_names_is_a_tie(tmp_path, monkeypatch, capsys):
    # Timed one after the other, the second name would be slower by the
    # drift; in alternation the two names see the same machine. And the
    # busy rounds, divided out, leave fp64 apart from both.
    twins = [Mode("fp32"), Renamed("fp32", label="fp32-again"), Mode("fp64")]
    monkeypatch.setattr("pycl_render.tools.tradeoff.parse_modes", lambda text: twins)
    monkeypatch.setattr("pycl_render.opencl.renderer.Renderer", DriftingMachine)
    out_json = tmp_path / "t.json"
    assert main(["tradeoff", str(SCENES / "triangles.toml"), "--width", "12", "--height", "9",
                 "--samples", "1", "--repeat", "12", "--target-psnr", "30", "--min-gain", "0",
                 "--json", str(out_json)]) == 0
    printed = capsys.readouterr()
    rows = {r["mode"]: r for r in json.loads(out_json.read_text())}
    assert len(rows["fp32"]["times_s"]) == 12
    assert rows["fp32"]["time_low_s"] <= rows["fp32-again"]["time_high_s"]
    assert rows["fp64"]["time_low_s"] > max(rows["fp32"]["time_high_s"],
                                            rows["fp32-again"]["time_high_s"])  # 2x: no tie
    # One of the twins is recommended (alike in all but noise: the lower
    # median), tied (within noise alone: no slack asked) with the other.
    (chosen,) = [name for name, r in rows.items() if r["recommended"]]
    other = {"fp32": "fp32-again", "fp32-again": "fp32"}[chosen]
    assert rows[chosen]["tied_with"] == [f"{other} 1 spp"]
    assert f"a tie (within noise) with {other} 1 spp" in printed.out
    assert "faster than the most accurate" not in printed.out  # all three are exact
    slower = re.search(r"a busy machine: some rounds of renders ran ([0-9.]+)x slower",
                       printed.err)
    assert slower and float(slower[1]) >= 2  # the busy rounds (with the drift)
    assert "noisy times" not in printed.err  # not once the rounds' loads are divided out


def test_round_loads_are_what_slowed_every_job_in_a_round():
    base, load = [1.0, 2.0, 5.0, 0.5], [1.0, 3.0, 1.0, 1.5, 1.0]
    times = [[b * x for x in load] for b in base]
    times[2][0] *= 4  # one job's own bad luck sets no round's load
    assert round_loads(times) == [1.0, 3.0, 1.0, 1.5, 1.0]
    assert round_loads(times[:2]) == [1.0] * 5  # two jobs: too few to tell
    assert round_loads([]) == []


def test_few_repeats_and_noisy_times_are_warned_of(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr("pycl_render.opencl.renderer.Renderer", DriftingMachine)
    assert main(["tradeoff", str(SCENES / "triangles.toml"), "--width", "12", "--height", "9",
                 "--modes", "fp32", "--samples", "1", "--repeat", "3"]) == 0
    err = capsys.readouterr().err
    assert "--repeat 3: too few renders for a 95 % interval of the median (at least 6)" in err
    rows = rows_of(("fp32", 1, 1.0, (0.95, 1.05), 70.0, 1e-5),
                   ("fp64", 1, 2.0, (1.5, 2.5), 70.0, 1e-5))
    assert [r.mode for r in noisy(rows)] == ["fp64"]


def test_plot_labels_stay_apart_and_inside():
    import matplotlib.pyplot as plt

    # The showcase's shape: the modes at one sample count alias alike (one
    # error) at nearly one time, the slowest at the right edge.
    rows = [row(scene="a/showcase.toml", mode=m.name, samples=n, time_s=t, time_low_s=t * 0.9,
                time_high_s=t * 1.1, times_s=[t] * 12, mean_abs_err=1e-8,
                aa_mean_abs_err=3e-3 / n ** 0.5 * (1 + 1e-4 * i))
            for n in (1, 4) for i, m in enumerate(ALL_MODES)
            for t in [0.01 * n * (1 + 0.05 * i)]]
    fig = tradeoff_plot.figure(rows)
    renderer = fig.canvas.get_renderer()
    (ax,) = fig.axes
    labels = [t for t in ax.texts if t.get_text().endswith("spp")]
    assert len(labels) == len(rows)
    boxes = [t.get_window_extent(renderer) for t in labels]
    inside = ax.get_window_extent(renderer)
    assert all(inside.x0 <= b.x0 and b.x1 <= inside.x1 and inside.y0 <= b.y0 and
               b.y1 <= inside.y1 for b in boxes)
    assert not any(a.overlaps(b) for i, a in enumerate(boxes) for b in boxes[i + 1:])
    title = ax.title.get_window_extent(renderer)
    assert not any(b.overlaps(title) for b in boxes)
    plt.close(fig)


@requires_device
def test_the_command_measures_every_mode(tmp_path, capsys):
    out_json, out_png = tmp_path / "t.json", tmp_path / "t.png"
    status = main(["tradeoff", str(SCENES / "triangles.toml"), "--width", "40", "--height", "30",
                   "--modes", "fp32,fp64+moller", "--samples", "1,4", "--repeat", "1",
                   "--target-psnr", "30", "--json", str(out_json), "--plot", str(out_png)])
    assert status == 0
    printed = capsys.readouterr().out
    assert "recommended for 30 dB" in printed and "AA PSNR" in printed
    rows = json.loads(out_json.read_text())
    assert len(rows) == 4 and all(ROW_KEYS <= set(r) for r in rows)
    by = {(r["mode"], r["samples"]): r for r in rows}
    assert by["fp64+moller", 4]["psnr_db"] is None or by["fp64+moller", 4]["psnr_db"] > 200
    assert by["fp32", 4]["psnr_db"] > 60 and by["fp32", 1]["time_s"] > 0
    assert all(r["aa_psnr_db"] is not None for r in rows)
    assert all(r["time_low_s"] <= r["time_s"] <= r["time_high_s"] for r in rows)
    assert sum(r["recommended"] for r in rows) == 1
    assert out_png.read_bytes().startswith(b"\x89PNG")


@requires_device
def test_generic_builds_are_one_more_axis(tmp_path):
    out_json = tmp_path / "t.json"
    assert main(["tradeoff", str(SCENES / "triangles.toml"), "--width", "16", "--height", "12",
                 "--modes", "fp32", "--repeat", "1", "--generic", "--json", str(out_json)]) == 0
    rows = json.loads(out_json.read_text())
    assert [(r["mode"], r["generic"]) for r in rows] == [("fp32", False), ("fp32+generic", True)]
    assert rows[0]["max_abs_err"] == rows[1]["max_abs_err"]  # the same image, another build


@pytest.mark.parametrize("args, message", [
    (["--modes", "fp16"], "--modes: 'fp16': a mode starts with fp32 or fp64"),
    (["--samples", "1,3"], "--samples: each must be a perfect square"),
    (["--repeat", "0"], "--repeat: must be >= 1"),
    (["--min-gain", "-1"], "--min-gain: a percentage in [0, 100), got -1"),
    (["--plot", "x.svg"], "--plot writes a PNG"),
])
def test_bad_arguments_end_in_one_line(tmp_path, capsys, args, message):
    assert main(["tradeoff", str(SCENES / "triangles.toml"), *args]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_plot_without_matplotlib_says_how_to_install_it(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib raises ImportError
    assert main(["tradeoff", str(SCENES / "triangles.toml"), "--plot",
                 str(tmp_path / "t.png")]) == 2
    err = capsys.readouterr().err
    assert "pip install matplotlib" in err and err.count("\n") == 1
    assert not (tmp_path / "t.png").exists()
