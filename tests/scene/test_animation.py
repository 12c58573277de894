"""Animation: key paths, interpolation between keys, the static scene of a frame."""

from __future__ import annotations

import pytest
from conftest import SCENES

from pycl_render import load_scene
from pycl_render.scene.animation import Animation, KeyPath, apply_values, parse_path


@pytest.mark.parametrize("name, path", [
    ("camera.position", KeyPath("camera", None, "position")),
    ("camera.fov", KeyPath("camera", None, "fov")),
    ("lights[2].intensity", KeyPath("lights", 2, "intensity")),
    ("objects[10].center", KeyPath("objects", 10, "center")),
    ("camera.zoom", None), ("lights[x].position", None), ("objects[0]", None), ("fov", None),
])
def test_parse_path(name, path):
    assert parse_path(name) == path


def test_values_are_linear_between_keys_and_held_outside():
    animation = Animation(9, ((3, (("camera.fov", 30.0), ("camera.position", (0.0, 0.0, 1.0)))),
                              (7, (("camera.fov", 70.0),))))
    assert animation.values_at(1) == {"camera.fov": 30.0, "camera.position": (0.0, 0.0, 1.0)}
    assert animation.values_at(5)["camera.fov"] == pytest.approx(50.0)
    assert animation.values_at(9)["camera.fov"] == 70.0
    assert animation.values_at(9)["camera.position"] == (0.0, 0.0, 1.0)


def test_frames_of_the_shipped_animation():
    scene = load_scene(SCENES / "animated.toml")
    first, last = scene.at_frame(1), scene.at_frame(scene.frame_count)
    assert first.animation is None and last.animation is None
    assert first.camera.position != last.camera.position
    assert first.fingerprint != last.fingerprint
    same = apply_values(scene, scene.animation.values_at(1))
    assert same.camera == first.camera and same.fingerprint == first.fingerprint
    with pytest.raises(ValueError, match="not an animatable path"):
        apply_values(scene, {"camera.zoom": 2})


def test_a_long_animation_validates_quickly():
    # 100,000 frames and 5,000 keys: the frame checks cost frames x the
    # tracks they read, not frames x keys (85 s before).
    import time

    from conftest import base_scene

    from pycl_render import scene_from_dict

    data = base_scene()
    data["animation"] = {"frames": 100000, "keys": [
        {"frame": 1 + 20 * k, "camera.position": [0.0, 0.001 * k, 5.0], "camera.fov": 40 + k % 10}
        for k in range(5000)]}
    start = time.perf_counter()
    scene = scene_from_dict(data)
    assert time.perf_counter() - start < 20
    assert scene.at_frame(100000).camera.position == (0.0, 4.999, 5.0)
    assert scene.at_frame(11).camera.position[1] == pytest.approx(0.0005)
