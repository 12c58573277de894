"""What a scene can make the renderer read: only regular files of bounded
size inside its own folder tree or a folder the user allows, and nothing of
a file's content in an error beyond a short escaped token."""

from __future__ import annotations

import json
import os
import threading

import pytest
from conftest import base_scene

from pycl_render import SceneError, load_scene
from pycl_render.cli import main
from pycl_render.files import ALLOW_PATHS_ENV, MAX_FILE_BYTES_ENV, ReadPolicy, quoted

TRIANGLE = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"
SECRET = "root:x:0:0:SECRET-LINE-THAT-MUST-NOT-LEAK:/root:/bin/bash"


@pytest.fixture
def tree(tmp_path, monkeypatch):
    """scenes/ with a scene file, a mesh inside, and outside/ beside it."""
    monkeypatch.delenv(ALLOW_PATHS_ENV, raising=False)
    monkeypatch.delenv(MAX_FILE_BYTES_ENV, raising=False)
    (tmp_path / "scenes" / "meshes").mkdir(parents=True)
    (tmp_path / "outside").mkdir()
    (tmp_path / "scenes" / "meshes" / "ok.obj").write_text(TRIANGLE)
    (tmp_path / "outside" / "mesh.obj").write_text(TRIANGLE)
    (tmp_path / "outside" / "passwd").write_text(SECRET + "\n")
    return tmp_path


def scene_with_mesh(tree, file) -> str:
    data = base_scene()
    data["objects"] = [{"type": "mesh", "file": str(file), "material": "m"}]
    path = tree / "scenes" / "s.json"
    path.write_text(json.dumps(data))
    return str(path)


@pytest.mark.parametrize("file", ["meshes/ok.obj", "./meshes/../meshes/ok.obj"])
def test_files_inside_the_scene_tree_are_read(tree, file):
    scene = load_scene(scene_with_mesh(tree, file))
    assert len(scene.objects[0].corners) == 1


@pytest.mark.parametrize("file", ["../outside/mesh.obj", "{tree}/outside/mesh.obj",
                                  "../outside/passwd", "/etc/passwd", "/proc/self/environ"])
def test_files_outside_are_refused_without_their_content(tree, file, capsys):
    path = scene_with_mesh(tree, file.format(tree=tree))
    refused = r"objects\[0\]\.file: .*outside the scene's folder"
    with pytest.raises(SceneError, match=refused) as info:
        load_scene(path)
    assert "--allow-path" in str(info.value) and "SECRET" not in str(info.value)
    assert main(["validate", path]) == 2
    out = capsys.readouterr()
    assert "SECRET" not in out.out + out.err and "root:" not in out.out + out.err


def test_a_symlink_out_of_the_tree_is_refused(tree):
    (tree / "scenes" / "meshes" / "link.obj").symlink_to(tree / "outside" / "mesh.obj")
    with pytest.raises(SceneError, match="outside the scene's folder"):
        load_scene(scene_with_mesh(tree, "meshes/link.obj"))


def test_allowed_folders_widen_the_tree(tree, monkeypatch, tmp_path):
    path = scene_with_mesh(tree, "../outside/mesh.obj")
    policy = ReadPolicy.from_env([str(tree / "outside")], environ={})
    assert len(load_scene(path, policy).objects[0].corners) == 1
    monkeypatch.setenv(ALLOW_PATHS_ENV, os.pathsep.join(["/nonexistent", str(tree / "outside")]))
    assert len(load_scene(path).objects[0].corners) == 1
    monkeypatch.delenv(ALLOW_PATHS_ENV)
    assert main(["validate", path]) == 2
    assert main(["validate", path, "--allow-path", str(tree / "outside")]) == 0
    assert main(["validate", path, "--allow-path", str(tree / "nope")]) == 2


def test_only_regular_files_are_read(tree):
    fifo = tree / "scenes" / "meshes" / "fifo.obj"
    os.mkfifo(fifo)
    done = []
    worker = threading.Thread(target=lambda: done.append(
        pytest.raises(SceneError, load_scene, scene_with_mesh(tree, "meshes/fifo.obj"))))
    worker.start()
    worker.join(timeout=10)
    assert done, "reading a FIFO blocked"
    assert "not a regular file" in str(done[0].value)
    with pytest.raises(SceneError, match="not a regular file"):
        load_scene(scene_with_mesh(tree, "/dev/zero"), ReadPolicy.from_env(["/dev"], environ={}))
    with pytest.raises(SceneError, match="not a regular file"):
        load_scene(scene_with_mesh(tree, "meshes"))  # a directory
    fifo_scene = tree / "scenes" / "fifo.toml"
    os.mkfifo(fifo_scene)
    with pytest.raises(SceneError, match=r"fifo\.toml: not a regular file"):
        load_scene(fifo_scene)


def test_files_have_a_size_limit(tree, monkeypatch):
    path = scene_with_mesh(tree, "meshes/ok.obj")
    monkeypatch.setenv(MAX_FILE_BYTES_ENV, "10")
    with pytest.raises(SceneError, match=rf"more than the limit of 10 \({MAX_FILE_BYTES_ENV}\)"):
        load_scene(path)
    monkeypatch.setenv(MAX_FILE_BYTES_ENV, "lots")
    with pytest.raises(SceneError, match=f"{MAX_FILE_BYTES_ENV}: must be a number of bytes"):
        load_scene(path)


def test_errors_show_no_more_than_a_short_token_of_a_file(tree):
    (tree / "scenes" / "meshes" / "bad.obj").write_text(TRIANGLE + SECRET + " 1 2\n")
    with pytest.raises(SceneError, match="unknown statement") as info:
        load_scene(scene_with_mesh(tree, "meshes/bad.obj"))
    assert "SECRET" not in str(info.value)


def test_quoted_is_short_and_escaped():
    assert quoted("plain") == "'plain'"
    assert quoted("a\nb\x1b[31m") == "'a\\nb\\x1b[31m'"
    assert len(quoted("x" * 10_000)) < 50
    assert len(quoted("\U0001f600" * 40)) < 50  # escaped first, then cut


@pytest.mark.parametrize("file", ["a\u0000b", "\ud800.obj", "loop/x.obj", "\x1b[31mred\n.obj",
                                  "x" * 5000, "/etc/no-such-file", "../no-such-file"])
def test_hostile_file_names_end_in_one_escaped_line(tree, capsys, file):
    (tree / "scenes" / "loop").symlink_to(tree / "scenes" / "loop")
    data = base_scene()
    data["objects"] = [{"type": "mesh", "file": file, "material": "m"}]
    path = tree / "scenes" / "s.json"
    path.write_text(json.dumps(data))  # JSON escapes carry NUL and lone surrogates
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "\x1b" not in err and len(err) < 400, err
    if file.startswith(("/etc", "..")):  # outside: refused before anyone looks for the file
        assert "outside the scene's folder" in err and "no such file" not in err


def test_keys_with_control_characters_give_one_line(tmp_path):
    data = base_scene()
    data["render"]["bad\nkey\x1b[2J"] = 1
    path = tmp_path / "k.json"
    path.write_text(json.dumps(data))
    with pytest.raises(SceneError) as info:
        load_scene(path)
    assert "\n" not in str(info.value) and "\x1b" not in str(info.value)
    assert "unknown key" in str(info.value)
