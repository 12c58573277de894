"""Every kind of bad input the spec lists: a one-line message naming the file
and the key path, exit status 2 from the CLI, and no output file."""

from __future__ import annotations

import copy
import json
import re
import subprocess
import sys

import pytest
from conftest import base_scene, requires_device

from pycl_render import SceneError, load_scene, scene_from_dict
from pycl_render.cli import main


def _set(path: str, value):
    """A mutator setting a dotted/indexed path in the base scene dict."""
    def mutate(d):
        keys = path.replace("]", "").replace("[", ".").split(".")
        node = d
        for k in keys[:-1]:
            node = node[int(k)] if k.isdigit() else node.setdefault(k, {})
        last = keys[-1]
        if value is _DELETE:
            del node[int(last) if last.isdigit() else last]
        elif last.isdigit():
            node[int(last)] = value
        else:
            node[last] = value
    return mutate


def _both(*mutators):
    def mutate(d):
        for m in mutators:
            m(d)
    return mutate


_DELETE = object()
SPOT = {"type": "spot", "position": [0, 3, 0], "direction": [0, -1, 0], "cutoff": 30}
TRI = {"type": "triangle", "vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0]], "material": "m"}

CASES = [
    # (id, mutation, key path and message fragment expected)
    ("unknown-key", _set("render.foo", 1), "render.foo: unknown key"),
    ("unknown-top-key", _set("cameras", {}), "cameras: unknown key (did you mean camera?)"),
    ("unknown-light-key", _set("lights.0.cutoff", 10), "lights[0].cutoff: unknown key"),
    # A "did you mean" from the keys valid at that place: a close spelling,
    # the initials of the words, a word of the key; none when nothing is near.
    ("misspelt-key", _set("camera.feild_of_view", 10),
     "camera.feild_of_view: unknown key (did you mean fov?)"),
    ("misspelt-render-key", _set("render.widht", 10),
     "render.widht: unknown key (did you mean width?)"),
    ("misspelt-material-key", _set("materials.m.difuse", [1, 1, 1]),
     "materials.m.difuse: unknown key (did you mean diffuse?)"),
    ("misspelt-light-kind", _set("lights.0.type", "pont"),
     """, got 'pont' (did you mean "point"?)"""),
    ("far-key", _set("render.zzz", 1), "render.zzz: unknown key"),
    ("missing-camera", _set("camera", _DELETE), "camera: missing required key"),
    ("missing-position", _set("camera.position", _DELETE), "camera.position: missing required key"),
    ("missing-light-type", _set("lights.0.type", _DELETE), "lights[0].type: missing required key"),
    ("missing-radius", _set("objects.0.radius", _DELETE),
     "objects[0].radius: missing required key"),
    ("missing-material", _set("objects.0.material", _DELETE),
     "objects[0].material: missing required key"),
    ("missing-cutoff", _set("lights.0", {k: v for k, v in SPOT.items() if k != "cutoff"}),
     "lights[0].cutoff: missing required key"),
    ("unknown-material", _set("objects.0.material", "gold"),
     "objects[0].material: unknown material 'gold'"),
    ("unknown-light-type", _set("lights.0.type", "area"), "lights[0].type: must be one of"),
    ("unknown-object-type", _set("objects.0.type", "cone"), "objects[0].type: must be one of"),
    ("zero-direction", _set("lights.0", {**SPOT, "direction": [0, 0, 0]}),
     "lights[0].direction: must not be the zero vector"),
    ("zero-normal", _set("objects.0", {"type": "plane", "point": [0, 0, 0], "normal": [0, 0, 0],
                                       "material": "m"}),
     "objects[0].normal: must not be the zero vector"),
    ("up-parallel", _set("camera.up", [0, 0, -2]),
     "camera.up: must not be parallel to the view direction"),
    ("eye-at-target", _set("camera.look_at", [0, 0, 5]),
     "camera.look_at: must differ from camera.position"),
    ("degenerate-triangle",
     _set("objects.0", {**TRI, "vertices": [[0, 0, 0], [1, 1, 1], [2, 2, 2]]}),
     "objects[0].vertices: degenerate triangle"),
    ("nan", _set("camera.position.1", float("nan")), "camera.position[1]: must be finite, got nan"),
    ("inf", _set("lights.0.intensity", [1, float("inf"), 1]),
     "lights[0].intensity[1]: must be finite"),
    ("negative-radius", _set("objects.0.radius", -1), "objects[0].radius: must be > 0, got -1"),
    ("zero-radius", _set("objects.0.radius", 0), "objects[0].radius: must be > 0, got 0"),
    ("negative-attenuation", _set("lights.0.attenuation", [1, -0.5, 0]),
     "lights[0].attenuation[1]: must be >= 0, got -0.5"),
    ("negative-shininess", _set("materials.m.shininess", -2),
     "materials.m.shininess: must be in [0, 1e+12], got -2"),
    ("negative-colour", _set("materials.m.diffuse", [0.5, -0.1, 0]),
     "materials.m.diffuse[1]: must be in [0, 1e+12], got -0.1"),
    ("samples-not-square", _set("render.samples", 3), "render.samples: must be a perfect square"),
    ("width-above-limit", _set("render.width", 20000),
     "render.width: must be in [1, 16384], got 20000"),
    ("height-zero", _set("render.height", 0), "render.height: must be in [1, 16384], got 0"),
    ("width-fraction", _set("render.width", 10.5), "render.width: must be an integer"),
    ("cutoff-range", _set("lights.0", {**SPOT, "cutoff": 120}),
     "lights[0].cutoff: must be in (0, 90], got 120"),
    ("fov-range", _set("camera.fov", 180), "camera.fov: must be in (0, 180), got 180"),
    ("gamma-zero", _set("render.gamma", 0), "render.gamma: must be > 0, got 0"),
    ("bool-as-number", _set("objects.0.radius", True),
     "objects[0].radius: must be a number, got a boolean"),
    ("string-as-bool", _set("render.shadows", "yes"), "render.shadows: must be true or false"),
    ("bad-model", _set("render.model", "cook"), "render.model: must be one of"),
    ("bad-precision", _set("render.precision", "fp16"), "render.precision: must be one of"),
    ("bad-kernels", _set("render.kernels", "warps"), "render.kernels: must be one of"),
    # Past float32's range an exponent became inf, and a highlight's centre NaN.
    ("huge-shininess", _set("materials.m.shininess", 1e39),
     "materials.m.shininess: must be in [0, 1e+12], got 1e+39"),
    ("huge-falloff", _set("lights.0", {**SPOT, "falloff": 1e39}),
     "lights[0].falloff: must be in [0, 1e+12], got 1e+39"),
    ("bad-ray-bvh", _set("render.ray_bvh", "wide"),
     """render.ray_bvh: must be one of "binary" | "wide8", got 'wide' (did you mean "wide8"?)"""),
    ("short-vector", _set("camera.position", [0, 1]),
     "camera.position: must be a list of 3 numbers"),
    ("lights-not-list", _set("lights", {"type": "point"}), "lights: must be an array of tables"),
    ("mesh-missing", _set("objects.0", {"type": "mesh", "file": "nope.obj", "material": "m"}),
     "objects[0].file: "),
    ("animation-path", _set("animation", {"frames": 3, "keys": [{"frame": 1, "camera.zoom": 2}]}),
     'animation.keys[0]."camera.zoom": unknown animated path'),
    ("animation-index",
     _set("animation", {"frames": 3, "keys": [{"frame": 1, "lights[4].position": [0, 0, 0]}]}),
     "no lights[4]: the scene has 1"),
    ("animation-frame-range", _set("animation", {"frames": 3, "keys": [{"frame": 9}]}),
     "animation.keys[0].frame: must be in [1, 3], got 9"),
    ("animation-frames-missing", _set("animation", {"keys": []}),
     "animation.frames: missing required key"),
    ("animation-direction-passes-zero",
     _both(_set("lights.0", SPOT),
           _set("animation", {"frames": 3,
                              "keys": [{"frame": 1, "lights[0].direction": [0, -1, 0]},
                                       {"frame": 3, "lights[0].direction": [0, 1, 0]}]})),
     "lights[0].direction: animation: frame 2: must not be the zero vector"),
]


def _scene_with(mutate) -> dict:
    d = copy.deepcopy(base_scene())
    mutate(d)
    return d


def _write(tmp_path, data: dict):
    path = tmp_path / "bad_scene.json"
    path.write_text(json.dumps(data))  # json writes NaN/Infinity literals
    return path


@pytest.mark.parametrize("mutate,expected", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_scene_message_names_file_and_key(tmp_path, mutate, expected):
    path = _write(tmp_path, _scene_with(mutate))
    with pytest.raises(SceneError) as info:
        load_scene(path)
    message = str(info.value)
    assert message.startswith(f"{path}: "), message
    assert expected in message, message
    assert "\n" not in message
    if "did you mean" not in expected:
        assert "did you mean" not in message, message


@pytest.mark.parametrize("mutate,expected", [c[1:] for c in CASES[::4]],
                         ids=[c[0] for c in CASES[::4]])
def test_cli_bad_scene_exits_2_one_line_no_file(tmp_path, capsys, mutate, expected):
    path = _write(tmp_path, _scene_with(mutate))
    out = tmp_path / "out.png"
    status = main(["render", str(path), "-o", str(out)])
    err = capsys.readouterr().err
    assert status == 2
    assert err.count("\n") == 1 and str(path) in err and expected in err
    assert list(tmp_path.iterdir()) == [path]  # no image, no temporary file


def test_toml_nan_inf_and_syntax(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('[camera]\nposition = [0, nan, 5]\nlook_at = [0, 0, 0]\n')
    with pytest.raises(SceneError, match=r"s\.toml: camera\.position\[1\]: must be finite"):
        load_scene(path)
    path.write_text('[camera]\nposition = [0, 0, 5]\nlook_at = [0, 0, 0]\nfov = inf\n')
    with pytest.raises(SceneError, match=r"camera\.fov: must be finite"):
        load_scene(path)
    path.write_text('[camera\nposition = 1\n')
    with pytest.raises(SceneError, match=r"s\.toml: invalid TOML: .*line 1"):
        load_scene(path)


def test_missing_and_unsupported_files(tmp_path):
    with pytest.raises(SceneError, match="no such file"):
        load_scene(tmp_path / "none.toml")
    (tmp_path / "x.yaml").write_text("a: 1")
    with pytest.raises(SceneError, match="x.yaml: unsupported scene file type"):
        load_scene(tmp_path / "x.yaml")


def test_malformed_mesh_names_line(tmp_path):
    (tmp_path / "bad.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 7\n")
    data = base_scene()
    data["objects"] = [{"type": "mesh", "file": "bad.obj", "material": "m"}]
    with pytest.raises(SceneError, match=r"objects\[0\]\.file: bad.obj: line 5: "
                                         r"vertex index 7 out of range"):
        scene_from_dict(data, source="s.toml", base_dir=tmp_path)
    (tmp_path / "bad.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nbogus 1 2\nf 1 2 3\n")
    with pytest.raises(SceneError, match=r"line 4: unknown statement 'bogus'"):
        scene_from_dict(data, source="s.toml", base_dir=tmp_path)


def test_degenerate_mesh_faces_dropped_with_warning(tmp_path):
    (tmp_path / "m.obj").write_text(
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 2 0 0\nf 1 2 3\nf 1 2 4\nf 1 1 2\n")
    data = base_scene()
    data["objects"] = [{"type": "mesh", "file": "m.obj", "material": "m"}]
    scene = scene_from_dict(data, source="s.toml", base_dir=tmp_path)
    assert len(scene.objects[0].corners) == 1
    assert scene.warnings == ("s.toml: objects[0].file: m.obj: dropped 2 degenerate faces",)


def test_cli_override_errors(tmp_path, capsys):
    scene = tmp_path / "ok.json"
    scene.write_text(json.dumps(base_scene()))
    for args, fragment in [(["--samples", "2"], "--samples: must be a perfect square"),
                           (["--width", "0"], "--width: must be in [1, 16384]")]:
        assert main(["render", str(scene), "-o", str(tmp_path / "o.png"), *args]) == 2
        assert fragment in capsys.readouterr().err
    assert main(["render", str(scene), "-o", str(tmp_path / "o.jpg")]) == 2
    assert "unsupported output format '.jpg'" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ok.json"]


@requires_device
def test_cli_unknown_device(tmp_path, capsys):
    scene = tmp_path / "ok.json"
    scene.write_text(json.dumps(base_scene()))
    assert main(["render", str(scene), "-o", str(tmp_path / "o.png"),
                 "--device", "no-such-gpu"]) == 2
    assert "--device: no OpenCL device matches 'no-such-gpu'" in capsys.readouterr().err
    assert main(["render", str(scene), "-o", str(tmp_path / "o.png"), "--device", "1:\u00b2"]) == 2
    assert "--device: no OpenCL device matches" in capsys.readouterr().err  # not a traceback
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ok.json"]


def test_console_script_prints_no_traceback(tmp_path):
    path = _write(tmp_path, _scene_with(_set("render.samples", 5)))
    proc = subprocess.run([sys.executable, "-m", "pycl_render", "render", str(path), "-o",
                           str(tmp_path / "x.png")], capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "Traceback" not in proc.stderr
    assert "render.samples: must be a perfect square" in proc.stderr
    assert not (tmp_path / "x.png").exists()


def test_validate_command(tmp_path, capsys):
    good = tmp_path / "good.json"
    good.write_text(json.dumps(base_scene()))
    bad = _write(tmp_path, _scene_with(_set("objects.0.radius", -1)))
    assert main(["validate", str(good)]) == 0
    assert capsys.readouterr().out == f"{good}: ok\n"
    assert main(["validate", str(good), str(bad)]) == 2
    captured = capsys.readouterr()
    assert captured.out == f"{good}: ok\n"  # errors go to stderr, one line each
    assert "objects[0].radius: must be > 0" in captured.err and captured.err.count("\n") == 1


BASE_JSON = json.dumps(base_scene())
HOSTILE = [
    # (file name, text, message): what parsing alone would have raised as a traceback
    ("digits.json", BASE_JSON.replace('"radius": 1', '"radius": ' + "9" * 5000),
     "invalid JSON: 'Exceeds the limit (4300 digits)"),
    ("digits.toml", "[camera]\nposition = [0, 0, 5]\nlook_at = [0, 0, 0]\nfov = " + "9" * 5000,
     "invalid TOML: 'Exceeds the limit (4300 digits)"),
    ("huge.json", BASE_JSON.replace('"radius": 1', '"radius": ' + "9" * 400),
     "objects[0].radius: must be finite, got an integer beyond the double range"),
    ("huge.toml", "[camera]\nposition = [0, 0, 5]\nlook_at = [0, 0, 0]\nfov = " + "9" * 400,
     "camera.fov: must be finite, got an integer beyond the double range"),
    ("deep.json", BASE_JSON[:-1] + ', "x": ' + "[" * 100000 + "]" * 100000 + "}",
     "nested deeper than 32 levels"),
    ("deep.toml", "x = " + "[" * 5000 + "]" * 5000 + "\n", "nested deeper than 32 levels"),
    ("shallow.json", BASE_JSON[:-1] + ', "x": ' + "[" * 40 + "]" * 40 + "}",
     "nested deeper than 32 levels"),
    # 100,000 parts took tomllib over 60 s and 6 GB; refused before it parses
    ("dotted.toml", "a" + ".a" * 100000 + " = 1\n",
     "nested deeper than 32 levels (a dotted key of 100,001 parts)"),
    ("quoted-dots.toml", '"a"' + ' . "b"' * 40 + " = 1\n", "(a dotted key of 41 parts)"),
    ("many.json", BASE_JSON[:-1] + ', "x": [' + ",".join(["0"] * 1000001) + "]}",
     "more than 1,000,000 values"),
    ("long-key.json", BASE_JSON[:-1] + ', "' + "k" * 100000 + '": 1}',
     "is 100,000 characters long, more than 256"),
    ("bright.json", BASE_JSON.replace('"materials": {"m": {}}',
                                      '"materials": {"m": {"emission": [1e39, 0, 0]}}'),
     "materials.m.emission[0]: must be in [0, 1e+12], got 1e+39"),
]


def test_dots_in_strings_and_comments_are_not_keys(tmp_path):
    path = tmp_path / "dots.toml"
    path.write_text('[camera] # a.b.c.d.e.f.g.h.i.j.k.l.m.n.o.p.q.r.s.t.u.v.w.x.y.z.a.b.c.d.e.f.g\n'
                    'position = [0.5, 1.5, 5.0]\nlook_at = [0, 0, 0]\n'
                    '[materials."a.b.c.d.e.f.g.h.i.j.k.l.m.n.o.p.q.r.s.t.u.v.w.x.y.z.a.b.c.d.e.f.g"]\n'
                    'diffuse = [1.0, 1.0, 1.0]\n')
    assert load_scene(path).materials[0].name.count(".") == 32


@pytest.mark.parametrize("name, text, message", HOSTILE, ids=[h[0] for h in HOSTILE])
def test_hostile_files_end_in_one_line(tmp_path, capsys, name, text, message):
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(SceneError) as info:
        load_scene(path)
    assert message in str(info.value) and "\n" not in str(info.value)
    assert len(str(info.value)) < 300
    assert main(["validate", str(path)]) == 2


def test_the_python_api_checks_its_arguments():
    scene = scene_from_dict(base_scene())
    for bad in (None, 3):
        with pytest.raises(SceneError, match="load_scene: needs a file path"):
            load_scene(bad)
    with pytest.raises(SceneError, match="base_dir must be a folder path"):
        scene_from_dict(base_scene(), base_dir=None)
    with pytest.raises(SceneError, match="must be a table"):
        scene_from_dict([1, 2])
    with pytest.raises(SceneError, match=r"render\.width: must be in \[1, 16384\], got an integer "
                                         r"of about 5000 digits"):
        scene_from_dict(base_scene(width=10 ** 4999))
    for change, message in [({"width": 0}, r"render\.width: must be in \[1, 16384\]"),
                            ({"precision": "fp16"}, "render.precision: must be one of"),
                            ({"model": "x"}, "render.model: must be one of"),
                            ({"samples": 2}, "render.samples: must be a perfect square"),
                            ({"colour": 1}, "render.colour: unknown key")]:
        with pytest.raises(SceneError, match=message):
            scene.with_render(**change)
    assert scene.with_render(width=7).render.width == 7
    assert scene.with_render().render == scene.render


@requires_device
def test_the_renderer_checks_its_arguments():
    from pycl_render import Renderer, UserError

    with pytest.raises(UserError, match="device must be a pyopencl Device"):
        Renderer(123)
    with pytest.raises(UserError, match="needs a Scene"):
        Renderer().render({})


@pytest.mark.parametrize("change, where", [
    (lambda d: d["objects"].append({"type": "mesh", "file": "far.obj", "material": "m"}),
     "objects[1], far.obj"),
    (lambda d: d["lights"][0].update(position=[0, 0, 5e13]), "lights[0].position"),
    (lambda d: d["objects"][0].update(center=[0, 3e13, 0]), "objects[0]"),
])
def test_a_scale_past_fp32_names_what_holds_it(tmp_path, change, where):
    from pycl_render.scene.extent import check_extent

    (tmp_path / "far.obj").write_text("v 0 0 0\nv 2e13 0 0\nv 0 1 0\nf 1 2 3\n")
    data = base_scene()
    change(data)
    (tmp_path / "s.json").write_text(json.dumps(data))
    with pytest.raises(SceneError, match=rf"this one's is \S+ \(at {re.escape(where)}\);"):
        check_extent(load_scene(tmp_path / "s.json"))
