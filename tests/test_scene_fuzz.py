"""Scene validation under hostile input: hypothesis mutates the shipped
scenes (values replaced by hostile ones, keys removed or added) and every
case must end in a Scene or in a one-line SceneError, nothing else.
CI runs 400 cases (about a second); a long run by hand:
PYCL_RENDER_FUZZ_EXAMPLES=20000 python -m pytest tests/test_scene_fuzz.py"""

from __future__ import annotations

import copy
import math
import os
import tomllib

import pytest
from conftest import SCENES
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
