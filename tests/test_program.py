"""Programs are built once per options, in a cache with a bound; a failed
build carries its options and log."""

from __future__ import annotations

import pytest
from conftest import base_scene

from pycl_render import scene_from_dict
from pycl_render.errors import BuildError
from pycl_render.features import features_for
from pycl_render.program import ProgramCache


def test_programs_are_built_once_per_options(renderer):
    features = features_for(scene_from_dict(base_scene()))
    first, _ = renderer.program(features)
    again, seconds = renderer.program(features)
    assert again is first and seconds == 0.0


def test_program_cache_is_bounded(renderer, tmp_path, monkeypatch):
    import pycl_render.program as program

    (tmp_path / "k.cl").write_text("__kernel void k(__global int *x) { x[0] = VALUE; }\n")
    monkeypatch.setattr(program, "kernel_dir", lambda: tmp_path)
    monkeypatch.setattr(program, "source_hash", lambda: "0")
    cache = ProgramCache(renderer.context, capacity=2)
    one, built = cache.get("k.cl", ["-DVALUE=1"])
    assert built > 0 and cache.get("k.cl", ["-DVALUE=1"]) == (one, 0.0)
    cache.get("k.cl", ["-DVALUE=2"])
    cache.get("k.cl", ["-DVALUE=1"])  # the most recent again
    cache.get("k.cl", ["-DVALUE=3"])  # drops VALUE=2, the least recently used
    assert len(cache) == 2
    assert cache.get("k.cl", ["-DVALUE=1"])[1] == 0.0
    assert cache.get("k.cl", ["-DVALUE=2"])[1] > 0


def test_build_failure_carries_options_and_log(renderer, tmp_path, monkeypatch):
    import pycl_render.program as program

    (tmp_path / "broken.cl").write_text("__kernel void k(void) { this is not C; }\n")
    monkeypatch.setattr(program, "kernel_dir", lambda: tmp_path)
    monkeypatch.setattr(program, "source_hash", lambda: "0")
    with pytest.raises(BuildError, match="building broken.cl failed with options"):
        program.build_program(renderer.context, "broken.cl", ["-DPR_TEST=1"])
