"""Animation: key paths, interpolation between keys, the static scene of a frame."""

from __future__ import annotations

import pytest
from conftest import SCENES

from pycl_render import load_scene
from pycl_render.animation import Animation, KeyPath, apply_values, parse_path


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
