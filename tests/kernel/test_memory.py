"""Memory planned before it is spent: the estimate, the refusal, --max-memory,
and the peak of a big render streamed to its file."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import SCENES, base_scene, requires_device

from pycl_render import load_scene, scene_from_dict
from pycl_render.cli import main
from pycl_render.kernel.memory import DeviceMemory, estimate, parse_size, refusal
from pycl_render.resources import GIB


@pytest.mark.parametrize("text, size", [("1000", 1000), ("8G", 8 * GIB), ("512m", 512 << 20),
                                        ("1.5GiB", 3 * GIB // 2), ("2 kb", 2048), ("1T", 1 << 40)])
def test_sizes(text, size):
    assert parse_size(text) == size


@pytest.mark.parametrize("text", ["", "G", "-1G", "1.2.3", "8X", "1e9", "nan"])
def test_bad_sizes(text):
    with pytest.raises(ValueError, match="not a size"):
        parse_size(text)


def test_estimate_grows_with_the_mesh_the_image_and_the_precision():
    mesh = load_scene(SCENES / "mesh_torus.toml")
    small = scene_from_dict(base_scene())
    fp32 = estimate(mesh, "fp32", band_pixels=1 << 20)
    assert fp32.host_bytes > estimate(small, "fp32", band_pixels=1 << 20).host_bytes
    assert estimate(mesh, "fp64", band_pixels=1 << 20).device_bytes > fp32.device_bytes
    big = mesh.with_render(width=16384, height=16384)
    streamed = estimate(big, "fp32", band_pixels=1 << 20, streamed=True)
    whole = estimate(big, "fp32", band_pixels=1 << 20, streamed=False)
    assert streamed.host_bytes < GIB < whole.host_bytes  # the image is 3 GiB of float32
    assert streamed.host_bytes == fp32.host_bytes  # streamed: the size costs no host memory


def test_estimate_counts_the_passes():
    """Each pass's band buffers (device and host) and, unless streamed, its
    whole-frame array: all seven at 640x480 in fp32 are 13 values a pixel
    (depth, z, normal 3, albedo 3, object 2, material, uv 2)."""
    scene = scene_from_dict(base_scene(width=640, height=480))
    plain = estimate(scene, "fp32", band_pixels=4096, streamed=False)
    every = estimate(scene.with_render(passes=["depth", "z", "normal", "albedo", "object",
                                               "material", "uv"]),
                     "fp32", band_pixels=4096, streamed=False)
    assert every.host["passes"] >= 640 * 480 * 13 * 4
    assert every.device["band"] - plain.device["band"] == 4096 * (4 * 11 + 8)
    streamed = estimate(scene.with_render(passes=["depth"]), "fp32", band_pixels=4096)
    assert streamed.host["passes"] < 640 * 480  # bands only


def test_refusals_name_the_scene_and_the_limit():
    est = estimate(scene_from_dict(base_scene()), "fp32", band_pixels=1 << 20)
    cpu = DeviceMemory(64 * GIB, 16 * GIB, unified=True)
    assert refusal("s.toml", est, cpu, 64 * GIB, None) is None
    message = refusal("s.toml", est, cpu, 64 * GIB, 1 << 20)
    assert message.startswith("s.toml: needs about ")
    assert "more than --max-memory 1.0 MiB" in message
    assert "memory is available" in refusal("s.toml", est, cpu, 1 << 10, None)
    gpu = DeviceMemory(1 << 20, 1 << 19, unified=False)
    assert "the device has 1.0 MiB" in refusal("s.toml", est, gpu, 64 * GIB, None)
    assert "allocates at once" in refusal("s.toml", est, DeviceMemory(GIB, 1 << 16, False),
                                          64 * GIB, None)


@requires_device
def test_max_memory_refuses_before_anything_is_made(tmp_path, capsys, monkeypatch):
    scene = tmp_path / "ball.json"
    scene.write_text(json.dumps(base_scene()))
    out = tmp_path / "out" / "ball.png"
    assert main(["render", str(scene), "-o", str(tmp_path / "out"), "--max-memory", "1M"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"pycl-render: {scene}: needs about ") and "\n" not in err
    assert not out.parent.exists()
    monkeypatch.setenv("PYCL_RENDER_MAX_MEMORY", "lots")
    assert main(["render", str(scene), "-o", str(out)]) == 2
    assert "PYCL_RENDER_MAX_MEMORY: not a size" in capsys.readouterr().err
    monkeypatch.setenv("PYCL_RENDER_MAX_MEMORY", "64G")
    assert main(["render", str(scene), "-o", str(tmp_path / "ball.png")]) == 0


@requires_device
@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self/status")
def test_a_big_render_is_streamed_to_its_file(tmp_path):
    # 4096 x 2048 pixels: held whole, the float32 RGBA sums, the image and
    # the 8-bit conversion's float64 copies came to about 0.9 GB; streamed in
    # bands the peak is the process plus one band. The process's own part
    # (the OpenCL runtimes: Intel's alone is some 200 MB) is measured by a
    # tiny render of the same scene.
    def peak(width: int, height: int, name: str) -> int:
        scene = tmp_path / f"{name}.json"
        scene.write_text(json.dumps(base_scene(width=width, height=height, shadows=False)))
        script = f"""
import sys
from pycl_render.cli import main
status = main(["render", {str(scene)!r}, "-o", {str(tmp_path / f"{name}.png")!r}, "-q"])
hwm = [line for line in open("/proc/self/status") if line.startswith("VmHWM:")][0]
print(status, int(hwm.split()[1]) * 1024)
"""
        proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                              timeout=300, check=True)
        status, bytes_ = (int(x) for x in proc.stdout.split())
        assert status == 0
        return bytes_

    base, big = peak(64, 32, "tiny"), peak(4096, 2048, "big")
    assert big - base < 250 << 20, f"peak {big / 2**20:.0f} MiB, {base / 2**20:.0f} MiB tiny"
    import imageio.v3 as iio

    png = iio.imread(tmp_path / "big.png")
    assert png.shape == (2048, 4096, 3) and np.any(png)


def test_a_mesh_the_machine_cannot_hold_is_refused_before_it_is_parsed(monkeypatch):
    from pycl_render import SceneError
    from pycl_render.scene import access as scene_module

    monkeypatch.setattr(scene_module, "available_host_bytes", lambda: 1000)
    with pytest.raises(SceneError, match=r"objects\[\d\]\.file: .*: reading it needs about "
                                         r"[\d.]+ MiB, more than the 0\.0 MiB of memory available"):
        load_scene(SCENES / "mesh_torus.toml")
