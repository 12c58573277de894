"""The pycl-render command: outputs, formats, timings, devices, animation."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys

import imageio.v3 as iio
import numpy as np
import pytest
from conftest import DEVICES, SCENES, base_scene, read_pfm, requires_device

from pycl_render.cli import main
from pycl_render.errors import OutputError
from pycl_render.output.encode import encode_8bit

TIMING_KEYS = {"scene", "renderer", "device", "load_s", "build_s", "render_s", "write_s"}
DEVICE_TIMING_KEYS = TIMING_KEYS | {"kernel_s", "copy_s"}  # OpenCL renders' profiled share


@pytest.fixture
def scene_file(tmp_path):
    path = tmp_path / "ball.json"
    path.write_text(json.dumps(base_scene(gamma=2.2)))
    return path


@requires_device
def test_png_npy_pfm_agree(tmp_path, scene_file):
    for suffix in (".png", ".npy", ".pfm"):
        assert main(["render", str(scene_file), "-o", str(tmp_path / f"out{suffix}")]) == 0
    linear = np.load(tmp_path / "out.npy")
    assert linear.dtype == np.float32 and linear.shape == (24, 32, 3)
    np.testing.assert_array_equal(read_pfm(tmp_path / "out.pfm"), linear)
    png = iio.imread(tmp_path / "out.png")
    np.testing.assert_array_equal(png, encode_8bit(linear, 2.2))
    # the three images share a stem, so one camera metadata file
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ball.json", "out.camera.json",
                                                          "out.npy", "out.pfm", "out.png"]


@requires_device
def test_several_scenes_to_a_directory_with_timings(tmp_path, scene_file):
    other = tmp_path / "other.toml"
    other.write_text((SCENES / "emission_ambient.toml").read_text())
    timings = tmp_path / "t.json"
    out = tmp_path / "renders"
    assert main(["render", str(scene_file), str(other), "-o", str(out), "--timings", str(timings),
                 "--width", "20", "--height", "10"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["ball.camera.json", "ball.png",
                                                     "other.camera.json", "other.png"]
    assert iio.imread(out / "other.png").shape == (10, 20, 3)
    entries = json.loads(timings.read_text())
    assert [e["scene"] for e in entries] == [str(scene_file), str(other)]
    for e in entries:
        assert set(e) == DEVICE_TIMING_KEYS and e["renderer"] == "opencl"
        assert all(e[k] >= 0 for k in DEVICE_TIMING_KEYS - {"scene", "renderer", "device"})
        assert e["kernel_s"] + e["copy_s"] <= e["render_s"]


@requires_device
def test_reference_renderer_and_its_timings(tmp_path, scene_file):
    timings = tmp_path / "t.json"
    assert main(["render", str(scene_file), "-o", str(tmp_path / "r.npy"), "--reference",
                 "--timings", str(timings)]) == 0
    assert main(["render", str(scene_file), "-o", str(tmp_path / "k.npy"),
                 "--precision", "fp64"]) == 0
    np.testing.assert_allclose(np.load(tmp_path / "r.npy"), np.load(tmp_path / "k.npy"), atol=1e-6)
    (entry,) = json.loads(timings.read_text())
    assert entry["renderer"] == "reference" and set(entry) == TIMING_KEYS


@requires_device
def test_overrides_change_the_render(tmp_path, scene_file):
    args = ["render", str(scene_file), "-o"]
    assert main([*args, str(tmp_path / "a.npy")]) == 0
    assert main([*args, str(tmp_path / "b.npy"), "--model", "blinn", "--samples", "4",
                 "--no-shadows", "--fast-math"]) == 0
    assert not np.array_equal(np.load(tmp_path / "a.npy"), np.load(tmp_path / "b.npy"))


@requires_device
def test_animation_writes_numbered_frames(tmp_path):
    out = tmp_path / "frames"
    assert main(["render", str(SCENES / "animated.toml"), "-o", str(out), "--width", "16",
                 "--height", "12"]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == [f"animated_{i:04d}{end}" for i in range(1, 13)
                     for end in (".camera.json", ".png")]
    assert main(["render", str(SCENES / "animated.toml"), "-o", str(tmp_path / "clip.npy"),
                 "--width", "16", "--height", "12"]) == 0
    assert (tmp_path / "clip_0001.npy").exists() and (tmp_path / "clip_0012.npy").exists()


@requires_device
def test_devices_lists_every_device(capsys):
    assert main(["devices"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("platform 0:")
    for word in ("0:0", "compute units", "global memory", "max work-group", "fp64 yes", "OpenCL"):
        assert word in out
    # the default is marked, and the last line says why
    marked = [line for line in out.splitlines()
              if line.startswith("* ") and "compute units" in line]
    assert len(marked) == 1
    spec = marked[0].split()[1]
    assert out.splitlines()[-1].startswith(f"* default {spec}: ")


@requires_device
def test_device_by_index_name_and_env(tmp_path, scene_file, monkeypatch):
    from pycl_render.opencl.choice import device_candidates
    from pycl_render.opencl.devices import device_label

    spec = DEVICES[0]  # a usable one: index 0:0 may be a device that cannot render
    name = device_label(device_candidates(spec)[0]).split(" / ")[1]
    assert main(["render", str(scene_file), "-o", str(tmp_path / "a.png"), "--device", spec]) == 0
    assert main(["render", str(scene_file), "-o", str(tmp_path / "b.png"),
                 "--device", name]) == 0
    monkeypatch.setenv("PYOPENCL_CTX", "0:7")
    assert main(["render", str(scene_file), "-o", str(tmp_path / "c.png")]) == 2


@requires_device
def test_installed_package_renders_from_another_directory(tmp_path):
    # The quick start installs the project before testing (non-editable in CI):
    # run from a folder outside the checkout, with the checkout off the
    # path, so the kernels must come from the installed package.
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    probe = subprocess.run([sys.executable, "-c",
                            "import pycl_render; print(pycl_render.__file__)"],
                           cwd=tmp_path, env=env, capture_output=True, text=True)
    assert probe.returncode == 0, "pycl_render is not installed: pip install '.[test]' first"
    proc = subprocess.run([sys.executable, "-m", "pycl_render", "render",
                           str(SCENES / "showcase.toml"),
                           "-o", "show.png", "--width", "64", "--height", "36"],
                          cwd=tmp_path, env=env, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert iio.imread(tmp_path / "show.png").shape == (36, 64, 3)


def test_timings_on_the_image_is_refused(tmp_path, scene_file, capsys):
    out = tmp_path / "same.png"
    assert main(["render", str(scene_file), "-o", str(out), "--timings", str(out)]) == 2
    assert "written twice, by --timings" in capsys.readouterr().err
    assert not out.exists()


def test_write_failures_exit_1_in_one_line(tmp_path, scene_file, capsys, monkeypatch):
    from pycl_render.cli import render

    def full_disk(path, write):
        raise OutputError(f"{path}: cannot write: No space left on device")

    monkeypatch.setattr(render, "atomic_write", full_disk)
    timings = tmp_path / "t.json"
    assert main(["render", str(scene_file), "-o", str(tmp_path / "x.npy"), "--reference",
                 "--timings", str(timings)]) == 1
    err = capsys.readouterr().err
    assert err == f"pycl-render: {timings}: cannot write: No space left on device\n"


@pytest.mark.parametrize("timings, message", [
    ("a_dir", "a_dir: is a directory; --timings needs a file name"),
    ("", "--timings: needs a file name, got ''"),
    ("t" * 256 + ".json", "the file name is longer than this file system allows"),
    ("no_dir/t.json", "directory .*no_dir does not exist"),
    ("/dev/stdout", "/dev/stdout: a link to a process's open file")])
def test_timings_paths_are_checked_before_anything_renders(tmp_path, scene_file, capsys,
                                                           timings, message):
    (tmp_path / "a_dir").mkdir()
    argv = ["render", str(scene_file), "-o", str(tmp_path / "x.npy"), "--reference"]
    assert main([*argv, "--timings", str(tmp_path / timings) if timings else timings]) == 2
    (line,) = capsys.readouterr().err.splitlines()
    assert re.search(message, line), line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_dir", "ball.json"]


def test_a_run_that_cannot_start_creates_nothing(tmp_path, scene_file):
    out = tmp_path / "new_folder"
    assert main(["render", str(scene_file), "-o", str(out), "--device", "no-such-device"]) == 2
    assert not out.exists()


def test_sigterm_while_writing_leaves_no_temporary_file(tmp_path, scene_file):
    script = f"""
import os, signal, sys, time
from pycl_render.output import npy
from pycl_render.cli import main
def rows(self, y, linear, passes_band=None):
    self.f.write(b"partial")
    os.kill(os.getpid(), signal.SIGTERM)
    time.sleep(30)
npy.NpyEncoder.rows = rows
sys.exit(main(["render", {str(scene_file)!r}, "-o", {str(tmp_path / "x.npy")!r}, "--reference",
               "--width", "4", "--height", "4"]))
"""
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=60, check=False)
    assert proc.returncode == 128 + 15, proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ball.json"]


@requires_device
def test_triangle_test_flag(tmp_path):
    # --triangle-test overrides render.triangle_test (render, bench and tradeoff take it).
    images = {}
    for test in ("moller", "watertight"):
        out = tmp_path / f"{test}.npy"
        assert main(["render", str(SCENES / "triangles.toml"), "-o", str(out), "--width", "40",
                     "--height", "30", "--triangle-test", test]) == 0
        images[test] = np.load(out)
    assert np.isfinite(images["moller"]).all()
    assert np.mean(np.abs(images["moller"] - images["watertight"]) > 1 / 255) < 0.01


@requires_device
def test_a_device_refusing_tiles_is_one_warning_line(tmp_path, capsys, monkeypatch):
    """The CLI says a device's refused tile size as its other warnings,
    `warning: ...` on one line, and renders (kernels/opencl
    test_tile_walk.py holds the image to the one-packet build's)."""
    from pycl_render.errors import BuildError
    from pycl_render.opencl import program as program_module

    built = program_module.build_program

    def refusing(context, entry, options):
        if "-DPR_TILE_PACKETS=4" in options:
            raise BuildError("device X: building render.cl failed: private memory exceeded")
        return built(context, entry, options)

    monkeypatch.setattr(program_module, "build_program", refusing)
    out = tmp_path / "torus.png"
    assert main(["render", str(SCENES / "mesh_torus.toml"), "-o", str(out), "--width", "40",
                 "--height", "30", "--device", DEVICES[0], "--kernels", "packets"]) == 0
    warned = [line for line in capsys.readouterr().err.splitlines() if "tiles failed" in line]
    assert len(warned) == 1 and warned[0].startswith("warning: device ")
    assert "private memory exceeded" in warned[0] and out.is_file()
