"""`pycl-render profile`: per-kernel event times,
transfers, builds cold and warm, the host's share, the JSON and the trace."""

from __future__ import annotations

import json

import pytest
from conftest import DEVICES, POCL_FIRST, SCENES, base_scene, requires_device

from pycl_render.cli import main
from pycl_render.operations import HOST_STAGES
from pycl_render.scene.load import load_scene
from pycl_render.tools.profile import UNNAMED, format_profile, profile_scene

KEYS = {"scene", "device", "versions", "path", "build_s", "kernels", "transfers", "wall_s",
        "host_s", "host_stages", "named", "mrays_per_s"}


@pytest.fixture
def scene_file(tmp_path):
    path = tmp_path / "ball.json"
    path.write_text(json.dumps(base_scene(width=64, height=48, samples=4)))
    return path


@requires_device
def test_the_profile_accounts_for_the_wall_time(renderer, scene_file):
    r = profile_scene(renderer, str(scene_file), repeat=3, cold=False)
    assert KEYS <= set(r.to_json()) and r.build_s.cold is None and r.counters is None
    assert {"pyopencl", "opencl", "driver"} <= set(r.versions)
    assert [k.name for k in r.kernels] == ["pr_trace_primary", "pr_shade"]
    for k in r.kernels:
        assert k.launches == 4 and k.local_size == [64]  # one pass per sample
        assert 0 < k.min_s <= k.median_s <= k.max_s
    assert [t.direction for t in r.transfers] == ["host to device", "device to host"]
    image = next(t for t in r.transfers if t.direction == "device to host")
    assert image.bytes >= 64 * 48 * 16  # real4 per pixel
    # Kernels, copies and the host's rest make up the wall time.
    assert r.device_s + r.host_s == pytest.approx(r.wall_s)
    assert 0 < r.device_s <= r.wall_s * 1.1
    assert r.mrays_per_s.primary > 0 and r.rays["primary"] == 64 * 48 * 4
    trace = r.trace
    launches = [e for e in trace if e.get("cat") == "kernel"]
    assert len(launches) == sum(k.launches for k in r.kernels)
    assert {e["name"] for e in trace if (e.get("pid"), e.get("tid"), e["ph"]) == (1, 1, "X")} == {
        "load", "build", "pack", "bvh", "upload", "first render",
        "render 1", "render 2", "render 3"}
    # The traced render's operations lie inside its host span (render 2 of 3).
    span = next(e for e in trace if e.get("name") == "render 2")
    first = min(e["ts"] for e in launches)
    assert span["ts"] <= first <= span["ts"] + span["dur"]
    assert all(e["dur"] >= 0 and e["ts"] >= 0 for e in trace if e["ph"] == "X")
    # The host's steps inside the traced render, on their own track within its span.
    steps = [e for e in trace if e.get("cat") == "host stage"]
    assert {e["name"] for e in steps} == set(HOST_STAGES) and {e["tid"] for e in steps} == {2}
    assert all(span["ts"] <= e["ts"] and e["ts"] + e["dur"] <= span["ts"] + span["dur"] + 1
               for e in steps)


@pytest.mark.parametrize("size", [(320, 240), (1280, 720)])
def test_the_host_s_named_steps_hold_the_wall(pocl_renderer, size):
    # The wall of a render is the host's named steps (the waits for the
    # device among them) and nothing else worth naming: at least 90% named.
    width, height = size
    r = profile_scene(pocl_renderer, str(SCENES / "showcase.toml"), repeat=3, cold=False,
                      changes={"width": width, "height": height, "samples": 1})
    assert [h.name for h in r.host_stages] == [*HOST_STAGES, UNNAMED]
    assert r.named >= 0.9, format_profile(r)
    for h in r.host_stages:
        assert 0 <= h.min_s <= h.median_s <= h.max_s and 0 <= h.share <= 1
    assert "waiting for kernels" in "\n".join(format_profile(r))
    # The kernels run between their launch and the wait for them (one
    # in-order queue), so in each render those two steps hold their time,
    # however a loaded machine splits it between the two (per render: the
    # medians of the two steps may come from different renders).
    scene = load_scene(SCENES / "showcase.toml").with_render(width=width, height=height,
                                                             samples=1)
    for _ in range(3):
        result = pocl_renderer.render(scene)
        around = sum(s.end - s.start for s in result.host_steps
                     if s.name in ("launches", "waiting for kernels"))
        kernels = sum(op.seconds for op in result.timeline if op.kind == "kernel")
        assert around >= 0.9 * kernels


@requires_device
def test_the_command_writes_json_and_a_trace(tmp_path, scene_file, capsys):
    out, trace = tmp_path / "p.json", tmp_path / "trace.json"
    # On PoCL, whose disk cache makes the warm build faster than the cold
    # one (Intel's runtime compiles as long either way).
    assert main(["profile", str(scene_file), "--device", POCL_FIRST, "--repeat", "2",
                 "--json", str(out), "--trace", str(trace), "--counters"]) == 0
    printed = capsys.readouterr().out
    assert "pr_shade" in printed and "cold (empty caches)" in printed and "Mrays/s" in printed
    assert "per ray: mean / p99" in printed and "triangles" in printed
    (r,) = json.loads(out.read_text())
    assert KEYS <= set(r) and "_trace" not in r and "trace" not in r
    counts = r["counters"]
    assert counts["primary"]["rays"] == r["rays"]["primary"]
    assert counts["shadow"]["rays"] == r["rays"]["shadow"]
    assert set(counts["shadow"]) == {"rays", "nodes", "boxes", "triangles", "spheres"}
    assert set(counts["primary"]["spheres"]) == {"mean", "p99", "max"}
    cold, warm = r["build_s"]["cold"], r["build_s"]["warm"]
    assert cold > 0 and warm < cold  # the warm build reads the caches the cold one filled
    events = json.loads(trace.read_text())["traceEvents"]
    assert {e["args"]["name"] for e in events if e["name"] == "process_name"} == {"host",
                                                                                  "device"}
    assert len([e for e in events if e["name"] == "thread_name"]) == 3
    assert "cold build (another process)" in {e["name"] for e in events}
    assert main(["profile", str(scene_file), "--repeat", "0"]) == 2


@requires_device
def test_bench_and_profile_take_a_local_size_and_report_versions(scene_file, capsys):
    assert main(["bench", str(scene_file), "--device", DEVICES[0], "--repeat", "1",
                 "--local-size", "driver"]) == 0
    printed = capsys.readouterr().out
    assert "local size driver" in printed and "pyopencl" in printed
    assert main(["profile", str(scene_file), "--device", DEVICES[0], "--repeat", "1",
                 "--no-cold", "--local-size", "16"]) == 0
    assert "   16 " in capsys.readouterr().out
    assert main(["bench", str(scene_file), "--local-size", "big"]) == 2
    assert "--local-size: a number of work-items or 'driver', got 'big'" in \
        capsys.readouterr().err


@requires_device
def test_several_devices_side_by_side(scene_file, capsys):
    second = DEVICES[1] if len(DEVICES) > 1 else DEVICES[0]
    assert main(["profile", str(scene_file), "--device", DEVICES[0], "--device", second,
                 "--repeat", "1", "--no-cold"]) == 0
    printed = capsys.readouterr().out
    table = printed[printed.index("side by side"):].splitlines()
    assert [line.split()[0] for line in table[2:]] == [
        "pr_trace_primary", "pr_shade", "wall", "host", "build", "Mrays/s", "wall"]
    assert table[-1].split()[-2:][0].endswith("x")
