"""Programs are built once per options, in a cache with a bound; a failed
build carries its options and log."""

from __future__ import annotations

import pytest
from conftest import base_scene

from pycl_render import scene_from_dict
from pycl_render.errors import BuildError
from pycl_render.kernel.features import features_for
from pycl_render.opencl.program import ProgramCache


def test_programs_are_built_once_per_options(renderer):
    features = features_for(scene_from_dict(base_scene()))
    first, _ = renderer.program(features)
    again, seconds = renderer.program(features)
    assert again is first and seconds == 0.0


def test_program_cache_is_bounded(renderer, tmp_path, monkeypatch):
    import pycl_render.opencl.program as program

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
    import pycl_render.opencl.program as program

    (tmp_path / "broken.cl").write_text("__kernel void k(void) { this is not C; }\n")
    monkeypatch.setattr(program, "kernel_dir", lambda: tmp_path)
    monkeypatch.setattr(program, "source_hash", lambda: "0")
    with pytest.raises(BuildError, match="building broken.cl failed: its compiler fails: ") as e:
        program.build_program(renderer.context, "broken.cl", ["-DPR_TEST=1"])
    message = str(e.value)
    assert "\n" not in message and renderer.label in message  # one line, naming the device
    assert "-DPR_TEST=1" in e.value.detail and "broken.cl" not in message.split("failed:")[1]
    assert "this is not C" in e.value.detail or "error" in e.value.detail  # the log


def _unique_features(scene, tag: str):
    """The scene's features with a define no source reads: a program no
    cache (ours, pyopencl's, PoCL's on disk) has seen, so PoCL compiles its
    kernels at their first launch again."""
    import dataclasses
    import uuid

    return dataclasses.replace(features_for(scene),
                               extra_defines=((f"PR_UNUSED_{tag}_{uuid.uuid4().hex}", "1"),))


def test_a_new_program_compiles_its_kernels_in_the_build(renderer, monkeypatch):
    """After a build, both render kernels are launched once over no pixels
    in one work-group of the renders' size, before the render launches
    anything; so the first render's launches find them compiled and
    render_s holds no compile (build_s does)."""
    import threading

    import pyopencl as cl

    scene = scene_from_dict(base_scene())
    features = _unique_features(scene, "warm")
    launches, real = [], cl.enqueue_nd_range_kernel

    def spy(queue, kernel, global_size, local_size, *args, **kwargs):
        launches.append((kernel.function_name, tuple(global_size),
                         tuple(local_size or ()), threading.current_thread().name))
        return real(queue, kernel, global_size, local_size, *args, **kwargs)

    monkeypatch.setattr(cl, "enqueue_nd_range_kernel", spy)
    result = renderer.render(scene, features)
    size = (renderer.local_size,)
    build_thread = launches[0][3]
    assert build_thread.startswith("pycl-render-build")
    assert launches[:2] == [("pr_trace_primary", size, size, build_thread),
                            ("pr_shade", size, size, build_thread)]
    assert {name for name, _, _, _ in launches[2:]} == {"pr_trace_primary", "pr_shade"}
    assert all(thread != build_thread for *_, thread in launches[2:])
    assert result.build_s > 0
    # built once: the next render builds nothing and launches no warm-up
    launches.clear()
    assert renderer.render(scene, features).build_s == 0.0
    assert launches and all(thread != build_thread for *_, thread in launches)


def test_a_failed_build_on_the_build_thread_reaches_the_caller(renderer):
    import dataclasses

    scene = scene_from_dict(base_scene())
    broken = dataclasses.replace(_unique_features(scene, "broken"),
                                 extra_defines=(("restrict", "1"),))  # a syntax error
    with pytest.raises(BuildError, match="building render.cl failed"):
        renderer.render(scene, broken)
