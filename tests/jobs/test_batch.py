"""Batches on one machine: inputs as files, folders and globs;
broken scenes reported while the rest render; a summary and exit 1; --strict;
--skip-existing; --frames; a line per output; output paths that say what
they mean; Ctrl-C that stops at once and leaves nothing partial; programs,
BVHs and mesh buffers reused across frames."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import DEVICES, SCENES, base_scene, requires_device

from pycl_render import UserError
from pycl_render.cli import main
from pycl_render.jobs.batch import Progress, expand_inputs, parse_frames


def write_scene(path, **render):
    path.write_text(json.dumps(base_scene(**render)))
    return path


def test_inputs_are_files_folders_and_globs(tmp_path):
    shots = tmp_path / "shots"
    shots.mkdir()
    for name in ("b.json", "a.toml", "notes.txt"):
        (shots / name).write_text("")
    (tmp_path / "c.json").write_text("")
    (tmp_path / "empty").mkdir()
    paths, nothing = expand_inputs([str(shots), str(tmp_path / "*.json"), str(shots / "a.toml"),
                                    str(tmp_path / "empty"), str(tmp_path / "*.nope"),
                                    str(tmp_path / "missing.toml")])
    assert [p.relative_to(tmp_path).as_posix() for p in paths] == [
        "shots/a.toml", "shots/b.json", "c.json", "missing.toml"]  # each once, in order
    assert [why for _, why in nothing] == ["a folder without .toml or .json scenes",
                                           "matches no .toml or .json file"]


@pytest.mark.parametrize("text, frames", [("3", [3]), ("1-3,7", [1, 2, 3, 7]),
                                          (" 2-2 , 5-6", [2, 5, 6]), ("7,1-3,2-4", [1, 2, 3, 4, 7]),
                                          ("5-99999999999", [5, 6, 7, 8, 9, 10])])
def test_frame_lists(text, frames):
    assert parse_frames(text).of(10) == frames


@pytest.mark.parametrize("text", ["", "0", "3-1", "a-b", "1-", "-4", "1,,2", "9" * 5000])
def test_bad_frame_lists(text):
    with pytest.raises(UserError, match="--frames"):
        parse_frames(text)


def test_frame_ranges_far_past_the_end_cost_nothing():
    import tracemalloc

    text = ",".join(f"{i}-10000000" for i in range(1, 41))  # 40 ranges: 400M frames unclipped
    tracemalloc.start()
    started = time.perf_counter()
    frames = parse_frames(text).of(12)
    seconds = time.perf_counter() - started
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert frames == list(range(1, 13))
    assert seconds < 0.1 and peak < 1 << 20, (seconds, peak)


@requires_device
def test_a_broken_scene_does_not_stop_the_batch(tmp_path, capsys):
    good = [write_scene(tmp_path / f"good{i}.json") for i in range(2)]
    broken = tmp_path / "broken.json"
    broken.write_text(json.dumps({**base_scene(), "camera": {"position": [0, 0, 5]}}))
    out = tmp_path / "out"
    status = main(["render", str(good[0]), str(broken), str(good[1]), "-o", str(out)])
    captured = capsys.readouterr()
    assert status == 1
    assert sorted(p.name for p in out.glob("*.png")) == ["good0.png", "good1.png"]
    assert f"pycl-render: {broken}: camera.look_at: missing required key" in captured.err
    assert "pycl-render: 2 rendered, 1 failed" in captured.err
    lines = captured.out.splitlines()  # one per output: path, size, seconds
    assert [line.split()[:2] for line in lines] == [[str(out / "good0.png"), "32x24"],
                                                    [str(out / "good1.png"), "32x24"]]
    assert all(line.endswith(" s") for line in lines)
    # --strict: the whole batch refused, nothing rendered.
    strict_out = tmp_path / "strict"
    assert main(["render", str(good[0]), str(broken), "-o", str(strict_out), "--strict"]) == 2
    assert not strict_out.exists()
    # -q: no lines on stdout.
    assert main(["render", str(good[0]), "-o", str(tmp_path / "q.png"), "-q"]) == 0
    assert capsys.readouterr().out == ""


@requires_device
def test_a_device_failing_mid_batch_fails_that_frame_in_one_line(tmp_path, capsys, monkeypatch):
    """OUT_OF_RESOURCES (or a lost device) in the middle of a render: that
    output fails with one line naming the device and the error, no
    traceback, no partial file; the batch goes on with the others."""
    import pyopencl as cl

    from pycl_render.opencl import timeline

    scenes = [write_scene(tmp_path / f"s{i}.json") for i in range(3)]
    real, launches = timeline.Recorder.launch, []

    def launch(self, *args, **kwargs):
        launches.append(1)
        if len(launches) == 3:  # in the second scene's render
            raise cl.RuntimeError(cl._cl._ErrorRecord(
                "clEnqueueNDRangeKernel failed: OUT_OF_RESOURCES",
                cl.status_code.OUT_OF_RESOURCES, "clEnqueueNDRangeKernel"))
        return real(self, *args, **kwargs)

    monkeypatch.setattr(timeline.Recorder, "launch", launch)
    out = tmp_path / "out"
    # (a named device: the default's calibration would count launches too)
    status = main(["render", *map(str, scenes), "-o", str(out), "--device", DEVICES[0]])
    err = capsys.readouterr().err
    assert status == 1
    assert sorted(p.name for p in out.glob("*.png")) == ["s0.png", "s2.png"]
    failed = [line for line in err.splitlines() if "OUT_OF_RESOURCES" in line]
    assert len(failed) == 1 and failed[0].startswith("pycl-render: device ")
    assert " failed: clEnqueueNDRangeKernel failed: OUT_OF_RESOURCES" in failed[0]
    assert "Traceback" not in err and "pycl-render: 2 rendered, 1 failed" in err


@requires_device
def test_skip_existing_resumes_and_renders_nothing_again(tmp_path, capsys):
    scenes = [write_scene(tmp_path / f"s{i}.json") for i in range(3)]
    out = tmp_path / "out"
    assert main(["render", *map(str, scenes), "-o", str(out)]) == 0
    (out / "s1.png").unlink()  # as if the batch had been interrupted there
    # (s1's camera metadata is written again with it)
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir() if p.stem != "s1.camera"}
    capsys.readouterr()
    assert main(["render", *map(str, scenes), "-o", str(out), "--skip-existing"]) == 0
    captured = capsys.readouterr()
    assert captured.out.split()[0] == str(out / "s1.png")
    assert "1 rendered, 2 skipped (already there), 0 failed" in captured.err
    assert all(p.stat().st_mtime_ns == before[p.name] for p in out.iterdir() if p.name in before)
    assert main(["render", *map(str, scenes), "-o", str(out), "--skip-existing"]) == 0
    captured = capsys.readouterr()
    assert captured.out == "" and "0 rendered, 3 skipped" in captured.err


@requires_device
def test_frames_renders_exactly_the_frames_it_names(tmp_path, capsys):
    out = tmp_path / "clip"
    timings = tmp_path / "t.json"
    assert main(["render", str(SCENES / "animated.toml"), "-o", str(out), "--frames", "2-3,11",
                 "--width", "16", "--height", "12", "--timings", str(timings)]) == 0
    assert sorted(p.name for p in out.glob("*.png")) == ["animated_0002.png",
                                                         "animated_0003.png", "animated_0011.png"]
    assert [e["frame"] for e in json.loads(timings.read_text())] == [2, 3, 11]
    # Frames past the end select nothing of this 12-frame animation: said, not an error.
    assert main(["render", str(SCENES / "animated.toml"), "-o", str(tmp_path / "none"),
                 "--frames", "13-20"]) == 0
    assert "selects none of its 12 frames" in capsys.readouterr().err


@requires_device
def test_output_paths_say_what_they_mean(tmp_path, capsys):
    a, b = write_scene(tmp_path / "a.json"), write_scene(tmp_path / "b.json")
    assert main(["render", str(a), str(b), "-o", str(tmp_path / "two.npy")]) == 2
    assert "two.npy: an image file takes one scene, not 2: give a directory, with --format" \
        in capsys.readouterr().err
    assert not (tmp_path / "two.npy").exists()
    assert main(["render", str(a), str(b), "-o", str(tmp_path / "linear"), "--format", "npy"]) == 0
    assert sorted(p.name for p in (tmp_path / "linear").glob("*.npy")) == ["a.npy", "b.npy"]
    assert np.load(tmp_path / "linear" / "a.npy").shape == (24, 32, 3)
    assert main(["render", str(a), "-o", str(tmp_path / "x.png"), "--format", "npy"]) == 2
    assert "--format npy contradicts the extension .png" in capsys.readouterr().err


def test_a_long_frame_is_counted_in_pixels_too(capsys):
    job = SimpleNamespace(output=Path("big.png"), scene=SimpleNamespace(
        render=SimpleNamespace(width=16384, height=16384)))
    shown = Progress(1, enabled=True, band_after_s=0.0)  # as if the frame had taken long
    shown.band(job, 0)
    for _ in range(4):
        shown.band(job, 16384 * 1024)
    assert shown.pixels.n == 4 * 16384 * 1024 and shown.pixels.total == 16384 * 16384
    shown.advance()
    assert shown.pixels is None  # each frame gets a bar of its own
    shown.close()
    assert "big.png" in capsys.readouterr().err  # the pixel bar was drawn, named by its file
    quick = Progress(1, enabled=True)  # the default: only past BAND_BAR_AFTER_S
    quick.band(job, 0)
    quick.band(job, 100)
    quick.close()
    assert "big.png" not in capsys.readouterr().err
    silent = Progress(1, enabled=False)  # -q, or not a terminal: nothing at all
    silent.band(job, 0)
    assert silent.pixels is None


def test_the_progress_bar_only_on_a_terminal(capsys):
    quiet = Progress(5)  # stderr is captured here, not a terminal
    assert quiet.bar is None
    shown = Progress(5, enabled=True)
    shown.advance()
    shown.line("out.png  8x8  0.01 s")
    shown.close()
    captured = capsys.readouterr()
    assert "out.png  8x8  0.01 s" in captured.out and "1/5" in captured.err


@requires_device
def test_ctrl_c_stops_at_once_and_leaves_nothing_partial(tmp_path):
    # 40 frames of 640x480 with 16 samples: far more than a second each way.
    scene = tmp_path / "orbit.toml"
    scene.write_text((SCENES / "animated.toml").read_text().replace("frames = 12", "frames = 40"))
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "pycl_render", "render", str(scene), "-o",
                             str(out), "--samples", "16", "--width", "640", "--height", "480"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    first = proc.stdout.readline()  # the first frame is written
    assert first.startswith(str(out / "orbit_0001.png")), proc.stderr.read()
    proc.send_signal(signal.SIGINT)
    sent = time.perf_counter()
    _, err = proc.communicate(timeout=30)
    stopped = time.perf_counter() - sent
    assert proc.returncode == 130 and stopped < 1.5, (proc.returncode, stopped, err)
    assert "interrupted after" in err and "outputs written, none partial" in err
    assert not [p for p in out.iterdir() if p.name.endswith(".tmp")]
    names = sorted(p.name for p in out.glob("*.png"))
    assert 1 <= len(names) < 40
    import imageio.v3 as iio

    for name in names:  # each one complete
        assert iio.imread(out / name).shape == (480, 640, 3)


def test_a_second_ctrl_c_kills():
    script = """
import os, signal, sys, time
sys.argv = ["pycl-render"]
from pycl_render.jobs.batch import second_interrupt_kills
with second_interrupt_kills():
    try:
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(5)
    except KeyboardInterrupt:
        print("first", flush=True)
        os.kill(os.getpid(), signal.SIGINT)  # while still unwinding: killed
        time.sleep(5)
        print("survived", flush=True)
"""
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=20)
    assert proc.stdout == "first\n" and proc.returncode == -signal.SIGINT


@requires_device
def test_a_hundred_frames_of_one_mesh_build_its_bvh_once(tmp_path, monkeypatch):
    from pycl_render.kernel import bvh, packing

    builds = []
    real_build = bvh.build
    monkeypatch.setattr(packing.bvh, "build", lambda *a, **k: builds.append(1) or
                        real_build(*a, **k))
    packed = []
    real_pack = packing.pack_scene
    monkeypatch.setattr("pycl_render.opencl.session.pack_scene",
                        lambda *a, **k: packed.append(k.get("geometry") is None) or
                        real_pack(*a, **k))
    scene = tmp_path / "turntable.toml"
    scene.write_text(f"""
[render]
width = 16
height = 12
[camera]
position = [0, 1, 5]
look_at = [0, 0, 0]
[materials.m]
[[lights]]
type = "point"
position = [2, 4, 3]
[[objects]]
type = "mesh"
file = "{SCENES / 'meshes' / 'torus.obj'}"
material = "m"
[animation]
frames = 100
[[animation.keys]]
frame = 1
"camera.position" = [0, 1, 5]
[[animation.keys]]
frame = 100
"camera.position" = [5, 1, 0]
""")
    assert main(["render", str(scene), "-o", str(tmp_path / "out"), "-q", "--allow-path",
                 str(SCENES)]) == 0
    assert len(list((tmp_path / "out").glob("*.png"))) == 100
    assert len(builds) == 1  # the tree, once
    assert packed.count(True) == 1  # the mesh packed and uploaded once, 99 frames reuse it


# The CLI in a child process, each --reference frame made to take 0.1 s:
# long enough for a signal or a closed pipe to land mid-batch.
SLOW_CLI = """
import sys, time
from pycl_render.reference import renderer as reference
real = reference.ReferenceRenderer.render
def slow(self, *args, **kwargs):
    time.sleep(0.1)
    return real(self, *args, **kwargs)
reference.ReferenceRenderer.render = slow
from pycl_render.cli import main
sys.exit(main(sys.argv[1:]))
"""


def slow_render(out, *extra):
    return subprocess.Popen([sys.executable, "-c", SLOW_CLI, "render",
                             str(SCENES / "animated.toml"), "-o", str(out), "--reference",
                             "--width", "4", "--height", "2", *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP])
def test_sigterm_and_sighup_end_as_ctrl_c_does(tmp_path, signum):
    out = tmp_path / "out"
    proc = slow_render(out)
    assert proc.stdout.readline().startswith(str(out / "animated_0001.png"))
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 128 + signum, err
    name = signal.Signals(signum).name
    (line,) = err.splitlines()
    assert line.startswith(f"pycl-render: interrupted by {name} after ") and \
        line.endswith("outputs written, none partial; --skip-existing resumes"), line
    assert not [p for p in out.iterdir() if p.name.endswith(".tmp")]
    names = sorted(p.name for p in out.glob("*.png"))
    assert 1 <= len(names) < 12
    resumed = slow_render(out, "--skip-existing", "-q")
    _, err = resumed.communicate(timeout=60)
    assert resumed.returncode == 0 and f"{12 - len(names)} rendered, {len(names)} skipped" in err


def test_a_reader_that_stops_reading_does_not_stop_the_batch(tmp_path):
    # `pycl-render render ... | head -1`: the lines go nowhere, the frames are all written.
    out = tmp_path / "out"
    proc = slow_render(out)
    assert proc.stdout.readline().startswith(str(out / "animated_0001.png"))
    proc.stdout.close()
    err = proc.stderr.read()
    assert proc.wait(timeout=60) == 0, err
    assert err == "pycl-render: 12 rendered, 0 failed\n"
    assert len(list(out.glob("*.png"))) == 12
