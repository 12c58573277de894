"""`pycl-render tradeoff`: modes, the error measures, the recommendation and
the Pareto front, and the command end to end (table, JSON, plot)."""

from __future__ import annotations

import json
import math
import sys

import numpy as np
import pytest
from conftest import SCENES, requires_device

from pycl_render.cli import main
from pycl_render.tradeoff import (
    ALL_MODES,
    error_key,
    errors,
    pareto,
    parse_modes,
    recommend,
    reference_size,
)

ROW_KEYS = {"scene", "precision", "fast_math", "triangle_test", "samples", "time_s",
            "max_abs_err", "mean_abs_err", "psnr_db", "frac_pixels_changed", "aa_psnr_db"}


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


def rows_of(*specs):
    return [{"scene": "s", "mode": m, "samples": n, "time_s": t, "psnr_db": p, "aa_psnr_db": None,
             "max_abs_err": err, "mean_abs_err": err} for m, n, t, p, err in specs]


def test_recommendation_and_front():
    rows = rows_of(("fp32+fast", 1, 1.0, 50.0, 1e-3), ("fp32", 1, 1.5, 70.0, 1e-5),
                   ("fp64", 1, 3.0, None, 0.0), ("fp64+moller", 1, 4.0, 300.0, 1e-15))
    choice = recommend(rows, 60)
    assert choice["row"]["mode"] == "fp32" and choice["most_accurate"]["mode"] == "fp64"
    assert choice["speedup"] == 2.0
    assert recommend(rows, 1e9)["row"]["mode"] == "fp64"  # identical to the reference: infinite
    assert [r["mode"] for r in pareto(rows)] == ["fp32+fast", "fp32", "fp64"]
    assert error_key(rows) == "mean_abs_err"
    assert error_key(rows + rows_of(("fp32", 4, 5.0, 70.0, 1e-5))) == "aa_mean_abs_err"


@requires_device
def test_the_command_measures_every_mode(tmp_path, capsys):
    out_json, out_png = tmp_path / "t.json", tmp_path / "t.png"
    status = main(["tradeoff", str(SCENES / "triangles.toml"), "--width", "40", "--height", "30",
                   "--modes", "fp32,fp64+moller", "--samples", "1,4", "--repeat", "1",
                   "--target-psnr", "30", "--json", str(out_json), "--plot", str(out_png)])
    assert status == 0
    printed = capsys.readouterr().out
    assert "fastest mode reaching 30 dB" in printed and "AA PSNR" in printed
    rows = json.loads(out_json.read_text())
    assert len(rows) == 4 and all(ROW_KEYS <= set(r) for r in rows)
    by = {(r["mode"], r["samples"]): r for r in rows}
    assert by["fp64+moller", 4]["psnr_db"] is None or by["fp64+moller", 4]["psnr_db"] > 200
    assert by["fp32", 4]["psnr_db"] > 60 and by["fp32", 1]["time_s"] > 0
    assert all(r["aa_psnr_db"] is not None for r in rows)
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
