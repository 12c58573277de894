"""The default among several CPU devices: the fastest by calibration, remembered."""

from __future__ import annotations

import json
from types import SimpleNamespace

import pytest

from pycl_render import calibration


def fake(version):
    return SimpleNamespace(platform=SimpleNamespace(name="Test CL", version=version), name="cpu")


@pytest.fixture
def cache_home(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    return tmp_path / "pycl-render" / "fastest-device.json"


def test_default_device_is_the_fastest_and_remembered(cache_home):
    slow, fast = fake("1.0"), fake("2.0")
    seconds = {id(slow): 0.2, id(fast): 0.1}
    calls = []

    def measure(device):
        calls.append(device)
        return seconds.get(id(device), 0.3)

    assert calibration.fastest_device([slow, fast], measure) is fast and len(calls) == 2
    assert cache_home.is_file()
    # remembered
    assert calibration.fastest_device([slow, fast], measure) is fast and len(calls) == 2
    assert calibration.fastest_device([fast, slow, fake("3.0")], measure) is not None
    assert len(calls) == 5  # a new set of devices is measured anew


@pytest.mark.parametrize("content", ["[" * 5000, "not json", "[1, 2]", '{"devices": 3}', "\xff"])
def test_a_broken_cache_file_is_measured_anew(cache_home, content):
    cache_home.parent.mkdir(parents=True)
    cache_home.write_text(content, errors="surrogateescape")
    slow, fast = fake("1.0"), fake("2.0")
    assert calibration.fastest_device([slow, fast], lambda d: 0.1 if d is fast else 0.2) is fast
    assert json.loads(cache_home.read_text())["fastest"].endswith("2.0 | cpu")


def test_calibration_seconds_renders_the_calibration_scene():
    seen = []

    class Timer:
        def render(self, scene):
            seen.append(scene.source)
            return SimpleNamespace(stage_s={"primary": 0.01, "shade": 0.02})

    assert calibration.calibration_seconds(Timer()) == pytest.approx(0.03)
    assert seen == ["<calibration>"] * 4  # a warm-up and three timed renders
