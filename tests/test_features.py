"""Specialised builds: what a scene needs decides what is compiled."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from conftest import SCENES, base_scene
from pycl_render import load_scene, scene_from_dict
from pycl_render.features import Features, features_for


def test_flags_follow_the_scene():
    showcase = features_for(load_scene(SCENES / "showcase.toml"))
    assert (showcase.spheres, showcase.planes, showcase.triangles) == (True, True, True)
    assert (showcase.point, showcase.spot, showcase.directional) == (True, True, True)
    assert showcase.samples_per_axis == 2 and not showcase.smooth
    spheres_only = features_for(scene_from_dict(base_scene()))
    assert spheres_only == Features(planes=False, triangles=False, smooth=False, spot=False,
                                    directional=False, bvh=False)
    options = spheres_only.build_options()
    assert "-DPR_HAS_SPOT=0" in options and "-DPR_HAS_PLANES=0" in options
    assert "-cl-fast-relaxed-math" not in options
    mesh = features_for(load_scene(SCENES / "mesh_smooth.toml"))
    assert mesh.smooth and mesh.bvh and "-DPR_HAS_BVH=1" in mesh.build_options()


def spot_scene():
    data = base_scene(width=17, height=17)
    data["lights"] = [{"type": "spot", "position": [0, 0, 5], "direction": [0, 0, -1], "cutoff": 20}]
    data["ambient"] = {"intensity": [0.1, 0.1, 0.1]}
    return scene_from_dict(data)


def test_build_without_spots_has_no_spot_code(renderer):
    # The spot light is in the buffers either way; only a build with spot
    # code can light anything with it. Without it, the centre pixel keeps the
    # ambient term alone: the spot path is not in that program.
    scene = spot_scene()
    needed = features_for(scene)
    assert needed.spot
    with_spot = renderer.render(scene, needed).image
    without_spot = renderer.render(scene, dataclasses.replace(needed, spot=False)).image
    np.testing.assert_allclose(without_spot[8, 8], 0.1 * 0.8, rtol=1e-6)
    assert with_spot[8, 8, 0] > 0.5


def test_generic_build_renders_the_same_image(renderer):
    scene = load_scene(SCENES / "showcase.toml").with_render(width=64, height=36)
    specialised = renderer.render(scene).image
    generic = renderer.render(scene, Features(samples_per_axis=2)).image
    np.testing.assert_array_equal(specialised, generic)


def test_programs_are_built_once_per_options(renderer):
    features = features_for(spot_scene())
    first, _ = renderer.program(features)
    again, seconds = renderer.program(features)
    assert again is first and seconds < 0.01


def test_fp64_on_a_device_without_it_is_a_user_error(renderer, monkeypatch):
    import pycl_render.render as render_module
    from pycl_render import UserError

    monkeypatch.setattr(render_module, "has_fp64", lambda device: False)
    with pytest.raises(UserError, match="has no fp64 support .*use --precision fp32"):
        renderer.render(spot_scene().with_render(precision="fp64"))


def test_build_failure_carries_options_and_log(renderer, tmp_path, monkeypatch):
    import pycl_render.program as program

    (tmp_path / "broken.cl").write_text("__kernel void k(void) { this is not C; }\n")
    monkeypatch.setattr(program, "kernel_dir", lambda: tmp_path)
    monkeypatch.setattr(program, "source_hash", lambda: "0")
    with pytest.raises(program.BuildError, match="building broken.cl failed with options"):
        program.build_program(renderer.context, "broken.cl", ["-DPR_TEST=1"])


def test_default_device_is_the_fastest_and_remembered(monkeypatch, tmp_path):
    from types import SimpleNamespace

    import pycl_render.device as device

    def fake(version):
        return SimpleNamespace(platform=SimpleNamespace(name="Test CL", version=version), name="cpu")

    slow, fast = fake("1.0"), fake("2.0")
    seconds = {id(slow): 0.2, id(fast): 0.1}
    calls = []
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setattr(device, "calibrate", lambda d: calls.append(d) or seconds.get(id(d), 0.3))
    assert device.fastest_device([slow, fast]) is fast and len(calls) == 2
    assert (tmp_path / "pycl-render" / "fastest-device.json").is_file()
    assert device.fastest_device([slow, fast]) is fast and len(calls) == 2  # remembered
    assert device.fastest_device([fast, slow, fake("3.0")]) is not None and len(calls) == 5  # new set
