"""What a scene can make the renderer read: only regular files of bounded
size inside its own folder tree or a folder the user allows, and nothing of
a file's content in an error beyond a short escaped token."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from conftest import base_scene

from pycl_render import SceneError, load_scene
from pycl_render.cli import main
from pycl_render.files import ALLOW_PATHS_ENV, MAX_FILE_BYTES_ENV, ReadPolicy
from pycl_render.output.atomic import create_temporary, remove_stale_temporaries
from pycl_render.text import quoted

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
    for text in ("lots", "2\u00b2"):  # a Unicode digit is no number int() reads
        monkeypatch.setenv(MAX_FILE_BYTES_ENV, text)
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


# A process that writes an output's temporary file (files.create_temporary),
# then either holds it (a run still writing) or dies without cleaning up.
WRITER = """
import os, sys, time
from pathlib import Path
from pycl_render.output.atomic import create_temporary
fd, tmp = create_temporary(Path(sys.argv[1]))
print(tmp, flush=True)
if sys.argv[2] == "hold":
    time.sleep(60)
os._exit(0)  # as SIGKILL or a crash would: no cleanup
"""


def temporary_of(output, mode):
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(output), mode],
                            stdout=subprocess.PIPE, text=True)
    tmp = Path(proc.stdout.readline().strip())
    assert tmp.exists() and tmp.name.startswith(f".{output.name}.")
    if mode != "hold":
        proc.wait(timeout=30)
    return proc, tmp


def age(path, seconds=60):
    past = time.time() - seconds
    os.utime(path, (past, past))


def test_only_the_temporaries_of_dead_writers_are_removed(tmp_path):
    _, dead = temporary_of(tmp_path / "a.png", "exit")
    holder, live = temporary_of(tmp_path / "b.png", "hold")
    try:
        _, young = temporary_of(tmp_path / "c.png", "exit")
        others = [tmp_path / ".a.png.0123456789ab.tmp", tmp_path / "notes.tmp"]
        for path in others:
            path.write_text("not ours")
        for path in (dead, live, *others):
            age(path)
        assert remove_stale_temporaries(tmp_path) == [dead]
        assert live.exists() and young.exists() and all(p.exists() for p in others)
        age(young)  # a file this young may be one its writer has not locked yet
        assert remove_stale_temporaries(tmp_path) == [young]
    finally:
        holder.kill()
        holder.wait(timeout=30)
    assert remove_stale_temporaries(tmp_path) == [live]  # its writer is gone now


def test_a_run_into_a_folder_removes_what_killed_runs_left(tmp_path):
    scene = tmp_path / "s.json"
    scene.write_text(json.dumps(base_scene()))
    out = tmp_path / "out"
    out.mkdir()
    _, stale = temporary_of(out / "s.png", "exit")
    age(stale)
    assert main(["render", str(scene), "-o", str(out), "--reference", "--width", "4",
                 "--height", "2", "-q"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["s.camera.json", "s.png"]


def test_a_name_the_file_system_takes_is_written_whatever_its_length(tmp_path):
    # The temporary name adds its PID and tag: the name in it is cut to fit.
    output = tmp_path / ("n" * (250 - len(".png")) + ".png")
    fd, tmp = create_temporary(output)
    os.close(fd)
    assert len(tmp.name) <= 255 and tmp.name.startswith(".nnn")
    assert remove_stale_temporaries(tmp_path) == []  # ours, and young
