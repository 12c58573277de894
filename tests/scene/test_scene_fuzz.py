"""Scene validation under hostile input: hypothesis mutates the shipped
scenes (values replaced by hostile ones, keys removed or added) and every
case must end in a Scene or in a one-line SceneError, nothing else.
CI runs 400 cases (about a second); a long run by hand:
PYCL_RENDER_FUZZ_EXAMPLES=20000 python -m pytest tests/scene/test_scene_fuzz.py"""

from __future__ import annotations

import copy
import dataclasses
import math
import os
import tomllib

import numpy as np
import pytest
from conftest import SCENES, generic_features
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pycl_render import SceneError, scene_from_dict

BASES = {p.name: tomllib.loads(p.read_text()) for p in sorted(SCENES.glob("*.toml"))}
HOSTILE = st.one_of(
    st.sampled_from([None, True, 0, -1, 1, 2 ** 64, -(2 ** 1000), 10 ** 400, 1e308, -1e308, 5e-324,
                     math.nan, math.inf, -math.inf, "", "x" * 10000, "\n\x1b[2J", [], [[]],
                     [1, 2], [0, 0, 0], [1e308, 1e308, 1e308], [math.nan] * 3, {}, {"a": 1},
                     [[0, 0, 0]] * 3, [[0, 0, 0], [1, 1, 1], [2, 2, 2]], "point", "mesh",
                     "../../../../etc/passwd", "/dev/zero"]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(),
    st.text(max_size=20),
    st.lists(st.floats(allow_nan=False, allow_infinity=False, width=64), max_size=4),
)


def paths(node, prefix=()):
    """Every (path) to a value in the nested dict/list `node`."""
    yield prefix
    if isinstance(node, dict):
        for key, value in node.items():
            yield from paths(value, (*prefix, key))
    elif isinstance(node, list):
        for index, value in enumerate(node):
            yield from paths(value, (*prefix, index))


@st.composite
def mutated_scene(draw):
    data = copy.deepcopy(BASES[draw(st.sampled_from(sorted(BASES)))])
    for _ in range(draw(st.integers(1, 3))):
        targets = [p for p in paths(data) if p]
        if not targets:
            break
        path = draw(st.sampled_from(targets))
        parent = data
        for key in path[:-1]:
            parent = parent[key]
        action = draw(st.sampled_from(["replace", "replace", "delete", "add"]))
        value = copy.deepcopy(draw(HOSTILE))  # never share a constant list between cases
        if action == "replace":
            parent[path[-1]] = value
        elif action == "delete":
            del parent[path[-1]]
        elif isinstance(parent, dict):
            parent[draw(st.sampled_from(["extra", "\n", "type", "x" * 300]))] = value
        else:
            parent.append(value)
    return data


@settings(max_examples=int(os.environ.get("PYCL_RENDER_FUZZ_EXAMPLES", "400")), deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(data=mutated_scene())
def test_mutated_scenes_validate_or_fail_in_one_line(data):
    try:
        scene_from_dict(data, source="fuzz.toml", base_dir=SCENES)
    except SceneError as exc:
        message = str(exc)
        assert message.startswith("fuzz.toml: ") and "\n" not in message and "\x1b" not in message
        assert len(message) < 400, message[:200]


@pytest.mark.parametrize("name", sorted(BASES))
def test_the_shipped_scenes_are_valid(name):
    scene_from_dict(copy.deepcopy(BASES[name]), source=name, base_dir=SCENES)


RENDER_EXAMPLES = int(os.environ.get("PYCL_RENDER_FUZZ_RENDERS", "60"))


@st.composite
def rescaled_scene(draw):
    """A shipped scene whose numbers are scaled: all of them by one power of
    ten (the whole scene, lights and colours included), then a few by their
    own, from 1e-40 to 1e40: values valid alone, extreme together."""
    data = copy.deepcopy(BASES[draw(st.sampled_from(sorted(BASES)))])
    numbers = [p for p in paths(data) if p and isinstance(_at(data, p), float | int)
               and not isinstance(_at(data, p), bool) and p[-1] not in ("frames", "frame")
               and p[:2] != ("render", "width") and p[:2] != ("render", "height")
               and p[:2] != ("render", "samples")]
    everything = 10.0 ** draw(st.integers(-40, 40))
    chosen = set(draw(st.lists(st.sampled_from(numbers), max_size=4))) if numbers else set()
    for path in numbers:
        factor = everything * (10.0 ** draw(st.integers(-40, 40)) if path in chosen else 1.0)
        parent = _at(data, path[:-1])
        parent[path[-1]] = parent[path[-1]] * factor
    return data


def _at(node, path):
    for key in path:
        node = node[key]
    return node


@settings(max_examples=RENDER_EXAMPLES, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(data=st.one_of(mutated_scene(), rescaled_scene()), fast_math=st.booleans())
def test_mutated_scenes_that_validate_render_finite_images(renderer, data, fast_math):
    # Whatever passes validation renders without NaN or inf: values past a
    # precision's range (1e39 intensities, scales of 1e-15) are refused
    # before, in one line. Tiny images, and generic kernels so that every
    # case shares a build per precision and math mode.
    from pycl_render.scene.extent import check_extent

    try:
        scene = scene_from_dict(data, source="fuzz.toml", base_dir=SCENES)
        scene = scene.with_render(width=8, height=6, samples=1, fast_math=fast_math)
        check_extent(scene)
    except SceneError:
        return
    features = dataclasses.replace(
        generic_features(scene.render.precision, fast_math, scene.render.triangle_test),
        model=scene.render.model)
    image = renderer.render(scene.at_frame(scene.frame_count), features).image
    assert np.isfinite(image).all() and (image >= 0).all()
