"""OBJ loading: the vectorised fast path agrees with the exact line parser
on every corner form, and irregular files fall back to the exact parser,
whose errors name the line."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pycl_render import obj
from pycl_render.scene import Transform

QUAD = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvn 0 0 1\nvn 0 0.6 0.8\n"

FILES = {
    "plain": QUAD + "f 1 2 3\nf 1 3 4\n",
    "polygon": QUAD + "v 0.5 1.5 0\nf 1 2 3 5 4\n",
    "texture": QUAD + "vt 0 0\nf 1/1 2/1 3/1\n",
    "normal": QUAD + "f 1//1 2//2 3//1 4//2\n",
    "full": QUAD + "vt 0 0\nf 1/1/1 2/1/2 3/1/1\n",
    "negative": QUAD + "f -4 -3 -2 -1\n",
    "negative-normal": QUAD + "f -4//-2 -3//-1 -2//-2\n",
    "interleaved": "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\nv 2 0 0\nf -4 -1 -2\n",
    "ignored": "# c\no x\ng y\ns 1\nusemtl m\nmtllib m.mtl\n" + QUAD + "l 1 2\np 1\nf 1 2 3\n",
    "crlf": (QUAD + "f 1 2 3\n").replace("\n", "\r\n"),
    "spaces": QUAD.replace(" ", "  ") + "f  1  2   3\n",
    "no-final-newline": QUAD + "f 1 2 3",
}


@pytest.mark.parametrize("name", sorted(FILES))
def test_fast_path_matches_exact_parser(tmp_path, name):
    path = tmp_path / f"{name}.obj"
    path.write_bytes(FILES[name].encode())
    exact = obj._parse_exact(path.read_bytes().decode(), path.name)
    parsed = obj._parse(path)
    for got, want in zip(parsed, exact, strict=True):
        np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("name", ["plain", "polygon", "normal", "negative", "interleaved",
                                  "ignored", "crlf", "full", "texture"])
def test_regular_files_take_the_fast_path(name):
    assert obj._parse_fast(FILES[name].encode()) is not None


@pytest.mark.parametrize("text,error", [
    (QUAD + "f 1 2\n", "line 7: a face needs at least 3 vertices"),
    (QUAD + "f 1 2 9\n", "line 7: vertex index 9 out of range (1..4)"),
    (QUAD + "f 1 2 0\n", "line 7: vertex index 0 out of range"),
    (QUAD + "f -5 1 2\n", "line 7: vertex index -5 out of range"),
    (QUAD + "f 1//3 2//1 3//1\n", "line 7: normal index 3 out of range (1..2)"),
    ("v 0 0\n" + "f 1 1 1\n", "line 1: 'v' needs 3 finite numbers"),
    ("v 0 0 nan\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "line 1: 'v' needs 3 finite numbers"),
    ("v 0 0 x\n", "line 1: bad number in 'v'"),
    (QUAD + "curv 1 2\nf 1 2 3\n", "line 7: unknown statement 'curv'"),
    (QUAD + "f 1 2 3 # ok\nfoo\n", "line 8: unknown statement 'foo'"),
    (QUAD + "f 1/2/3/4 2 3\n", "line 7: bad face corner '1/2/3/4'"),
    (QUAD, "no faces"),
])
def test_malformed_files_name_the_line(tmp_path, text, error):
    path = tmp_path / "bad.obj"
    path.write_text(text)
    with pytest.raises(obj.ObjError, match=error.replace("(", r"\(").replace(")", r"\)")):
        obj.load_mesh(path, Transform(), smooth=False)


def test_smooth_normals_transform_and_partial_vn(tmp_path):
    # Two faces: one with vn on every corner, one on some: the missing
    # corners take area-weighted normals computed after the transform.
    path = tmp_path / "m.obj"
    path.write_text(QUAD + "f 1//1 2//1 3//1\nf 1 3//2 4\n")
    transform = Transform(scale=(2.0, 1.0, 1.0), rotate=(0.0, 0.0, 90.0), translate=(1.0, 2.0, 3.0))
    corners, normals, dropped = obj.load_mesh(path, transform, smooth=True)
    assert dropped == 0
    # Scale x by 2, then rotate 90 degrees about z: (x, y, z) -> (-y, 2x, z), then translate.
    np.testing.assert_allclose(corners[0], [[1, 2, 3], [1, 4, 3], [0, 4, 3]], atol=1e-12)
    np.testing.assert_allclose(normals[0], [[0, 0, 1]] * 3, atol=1e-12)
    # vn (0, 0.6, 0.8) under the inverse transpose: y scales by 1/2... then rotates.
    n = np.array([0, 0.6, 0.8]) @ np.diag([0.5, 1, 1])
    n = np.array([-n[1], n[0], n[2]])
    np.testing.assert_allclose(normals[1, 1], n / np.linalg.norm(n), atol=1e-12)
    np.testing.assert_allclose(normals[1, 0], [0, 0, 1], atol=1e-12)  # computed: flat quad


def test_area_weighted_normals_without_vn(tmp_path):
    # A tent of two faces of unequal area: the shared vertices' normal leans
    # toward the larger face.
    path = tmp_path / "tent.obj"
    path.write_text("v 0 0 0\nv 0 0 1\nv 1 1 0\nv -2 2 0\nf 1 2 3\nf 2 1 4\n")
    _, normals, _ = obj.load_mesh(path, Transform(), smooth=True)
    a = np.cross([0, 0, 1], [1, 1, 0])
    b = np.cross([0, 0, -1], [-2, 2, 0])
    want = (a + b) / np.linalg.norm(a + b)
    np.testing.assert_allclose(normals[0, 0], want, atol=1e-12)


# OBJ text from a grammar, then randomly corrupted: the fast path either
# agrees with the exact parser or gives way to it; every file ends in
# arrays or in an ObjError naming its problem, never in another exception.
_number = st.one_of(st.integers(-5, 5).map(str),
                    st.floats(-10, 10, allow_nan=False).map(lambda x: f"{x:.4g}"))


@st.composite
def obj_text(draw):
    n_v = draw(st.integers(3, 8))
    n_vn = draw(st.integers(0, 3))
    lines = [f"v {draw(_number)} {draw(_number)} {draw(_number)}" for _ in range(n_v)]
    lines += [f"vn {draw(_number)} {draw(_number)} {draw(_number)}" for _ in range(n_vn)]
    forms = ["{v}", "{v}/1", "{v}//{n}", "{v}/1/{n}"] if n_vn else ["{v}", "{v}/1"]
    form = draw(st.sampled_from(forms))
    for _ in range(draw(st.integers(1, 5))):
        corners = [form.format(v=draw(st.integers(1, n_v)), n=draw(st.integers(1, n_vn or 1)))
                   for _ in range(draw(st.integers(3, 5)))]
        lines.append("f " + " ".join(corners))
    extras = st.sampled_from(["# comment", "o name", "g group", "s 1", "usemtl m", "", "   ",
                              "vt 0 0"])
    for _ in range(draw(st.integers(0, 3))):
        lines.insert(draw(st.integers(0, len(lines))), draw(extras))
    return "\n".join(lines) + draw(st.sampled_from(["\n", "", "\r\n"]))


@st.composite
def corrupted(draw):
    text = draw(obj_text())
    junk = st.sampled_from([",", "x", "\t", "\x00", "٣", "/", "-", " ", "\n", "#", "1e999", "nan",
                            "0", "//", "\ufeff", "\r"])
    for _ in range(draw(st.integers(0, 3))):
        at = draw(st.integers(0, len(text)))
        action = draw(st.sampled_from(["insert", "delete", "replace"]))
        piece = draw(junk)
        if action == "insert":
            text = text[:at] + piece + text[at:]
        elif action == "delete":
            text = text[:at] + text[at + draw(st.integers(1, 4)):]
        else:
            text = text[:at] + piece + text[at + 1:]
    return text


@settings(max_examples=300, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(text=corrupted())
def test_any_obj_text_parses_or_names_its_error(tmp_path, text):
    path = tmp_path / "fuzz.obj"
    path.write_bytes(text.encode("utf-8", "surrogatepass"))
    try:
        parsed = obj._parse(path)
    except obj.ObjError as exc:
        assert "\n" not in str(exc)
        return
    exact = obj._parse_exact(path.read_bytes().decode("utf-8"), path.name)
    for got, want in zip(parsed, exact, strict=True):
        np.testing.assert_array_equal(got, want)
