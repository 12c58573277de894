"""The default among several CPU devices: the fastest by calibration, remembered."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from pycl_render.opencl import calibration


def fake(version):
    return SimpleNamespace(platform=SimpleNamespace(name="Test CL", version=version), name="cpu",
                           driver_version=version)


@pytest.fixture
def cache_home(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    return tmp_path / "pycl-render" / "fastest-device.json"


def timers(seconds, calls):
    """make_timer for fastest_with_seconds: each device's timer returns its seconds."""
    def make_timer(device):
        calls.append(device)
        return lambda: seconds.get(id(device), 0.3)
    return make_timer


def fastest(devices, make_timer):
    return calibration.fastest_with_seconds(devices, make_timer)[0]


def calibrated_then_edited(cache_home, edit):
    """Two fake devices calibrated (slow 0.2 s, fast 0.1 s), then the saved
    file changed by edit(saved, slow): (slow, fast, make_timer, calls)."""
    slow, fast = fake("1.0"), fake("2.0")
    calls = []
    make_timer = timers({id(slow): 0.2, id(fast): 0.1}, calls)
    fastest([slow, fast], make_timer)
    saved = json.loads(cache_home.read_text())
    edit(saved, slow)
    cache_home.write_text(json.dumps(saved))
    return slow, fast, make_timer, calls


def test_default_device_is_the_fastest_and_remembered(cache_home):
    slow, fast = fake("1.0"), fake("2.0")
    calls = []
    make_timer = timers({id(slow): 0.2, id(fast): 0.1}, calls)
    assert fastest([slow, fast], make_timer) is fast and len(calls) == 2
    assert cache_home.is_file()
    saved = json.loads(cache_home.read_text())
    assert saved["version"] == calibration.CALIBRATION_VERSION and "mesh" in saved["scene"]
    # remembered
    assert fastest([slow, fast], make_timer) is fast and len(calls) == 2
    assert calibration.cached_calibration([slow, fast])["seconds"] == {
        calibration.signature(slow): 0.2, calibration.signature(fast): 0.1}
    assert fastest([fast, slow, fake("3.0")], make_timer) is not None
    assert len(calls) == 5  # a new set of devices is measured anew


def test_an_older_calibration_is_measured_anew(cache_home):
    def older(saved, slow):
        saved["version"] = calibration.CALIBRATION_VERSION - 1
        saved["fastest"] = calibration.signature(slow)

    slow, fast, make_timer, calls = calibrated_then_edited(cache_home, older)
    assert fastest([slow, fast], make_timer) is fast and len(calls) == 4


def test_devices_take_turns_and_the_median_round_counts():
    """A load that comes and goes (one slow round) lands on both devices'
    rounds alike and does not decide; each timer warms up once first."""
    order = []

    def timer(name, base):
        def run():
            order.append(name)
            slow_round = len(order) // 2 // calibration.RENDERS_PER_ROUND == 3
            return base * (5.0 if slow_round else 1.0)
        return run

    seconds = calibration.measure_in_turns([timer("a", 0.1), timer("b", 0.12)])
    assert seconds == pytest.approx([0.1, 0.12])
    per_round = calibration.RENDERS_PER_ROUND
    assert order[:2] == ["a", "b"]  # the warm-ups
    assert order[2:2 + 2 * per_round] == ["a"] * per_round + ["b"] * per_round
    assert len(order) == 2 + 2 * per_round * calibration.ROUNDS


@pytest.mark.parametrize("content", ["[" * 5000, "not json", "[1, 2]", '{"devices": 3}', "\xff"])
def test_a_broken_cache_file_is_measured_anew(cache_home, content):
    cache_home.parent.mkdir(parents=True)
    cache_home.write_text(content, errors="surrogateescape")
    slow, fast = fake("1.0"), fake("2.0")
    assert fastest([slow, fast], timers({id(slow): 0.2, id(fast): 0.1}, [])) \
        is fast
    assert json.loads(cache_home.read_text())["fastest"].endswith("2.0 | cpu | 2.0")


def test_the_calibration_scene_has_a_smooth_mesh_through_the_bvh():
    from pycl_render.kernel.features import features_for
    from pycl_render.scene.model import Mesh

    scene = calibration.calibration_scene()
    meshes = [o for o in scene.objects if isinstance(o, Mesh)]
    assert len(meshes) == 1 and len(meshes[0].corners) == 2 * np.prod(calibration.MESH_QUADS)
    normals = meshes[0].normals
    assert np.allclose(np.linalg.norm(normals, axis=-1), 1)
    features = features_for(scene)
    assert features.bvh and features.smooth and features.spheres and features.planes
    assert features.shadows and features.point and features.directional


def test_calibration_timer_renders_the_calibration_scene():
    seen = []

    class Timer:
        def render(self, scene):
            seen.append(scene.source)
            return SimpleNamespace(stage_s={"primary": 0.01, "shade": 0.02})

    timer = calibration.calibration_timer(Timer())
    assert timer() == pytest.approx(0.03) and seen == ["<calibration>"]


def test_a_cache_file_without_every_devices_seconds_is_measured_anew(cache_home):
    def unnumbered(saved, slow):
        saved["seconds"][calibration.signature(slow)] = "fast"

    slow, fast, make_timer, calls = calibrated_then_edited(cache_home, unnumbered)
    assert calibration.cached_calibration([slow, fast]) is None
    assert fastest([slow, fast], make_timer) is fast and len(calls) == 4
