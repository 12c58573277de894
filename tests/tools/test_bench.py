"""pycl-render bench: the JSON the issue specifies, with consistent numbers."""

from __future__ import annotations

import json

import pytest
from conftest import SCENES, requires_device

from pycl_render.cli import main


@requires_device
def test_bench_json(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["bench", str(SCENES / "mesh_smooth.toml"), str(SCENES / "showcase.toml"),
                 "--repeat", "2", "--width", "64", "--height", "48", "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "Mrays/s" in printed and "SAH cost" in printed
    mesh, showcase = json.loads(out.read_text())
    for r in (mesh, showcase):
        assert {"scene", "device", "width", "height", "triangles", "rays", "build_s", "stage_s",
                "mrays_per_s"} <= set(r)
        assert set(r["rays"]) == {"primary", "shadow"}
        assert set(r["build_s"]) == {"load", "program", "accel"}
        assert set(r["stage_s"]) == {"primary", "shade", "total"}
        assert set(r["mrays_per_s"]) == {"primary", "shadow", "total"}
        assert r["stage_s"]["total"] > 0 and r["mrays_per_s"]["primary"] > 0
        assert (r["width"], r["height"]) == (64, 48)
    assert showcase["rays"]["primary"] == 64 * 48 * 4           # 4 samples per pixel
    assert 0 < showcase["rays"]["shadow"] <= 3 * 64 * 48 * 4    # at most one per light and sample
    # 48-byte triangles plus the tree's share; one of the two meshes smooth: 48 bytes of
    # vertex normals for each of its triangles.
    assert mesh["triangles"] == 160 and 48 < mesh["accel"]["bytes_per_triangle"] < 64
    assert mesh["accel"]["normal_bytes_per_triangle"] == 48 / 2
    assert mesh["accel"]["sah_cost"] <= mesh["accel"]["sah_cost_median_split"]
    # which path ran, said: the device's default here (a CPU: packets)
    assert mesh["kernels"] == "packets" and mesh["lanes"] in (8, 16)
    assert mesh["accel"]["layout"] == "8-wide" and "kernels packets (" in printed


@requires_device
@pytest.mark.parametrize("tree, layout", [(None, "binary"), ("wide8", "8-wide quantised")])
def test_bench_says_the_rays_path_ran(tmp_path, capsys, tree, layout):
    out = tmp_path / "bench.json"
    options = ["--ray-bvh", tree] if tree else []
    assert main(["bench", str(SCENES / "mesh_smooth.toml"), "--repeat", "1", "--width", "32",
                 "--height", "24", "--kernels", "rays", *options, "--json", str(out)]) == 0
    (r,) = json.loads(out.read_text())
    assert r["kernels"] == "rays" and r["lanes"] == 1 and r["accel"]["layout"] == layout
    assert r["ray_bvh"] == (tree or "binary")
    printed = capsys.readouterr().out
    assert f"kernels rays (1 ray a work-item, {tree or 'binary'} tree)" in printed
    assert f" {layout} nodes, depth" in printed


def test_bench_shadow_rays_are_counted_exactly(renderer):
    # One point light, no occluders in the way of nothing: every lit pixel
    # with L.N > 0 casts exactly one shadow ray.
    from pycl_render import scene_from_dict

    scene = scene_from_dict({
        "render": {"width": 16, "height": 16},
        "camera": {"position": [0, 0, 5], "look_at": [0, 0, 0], "fov": 20},
        "materials": {"m": {}},
        "lights": [{"type": "point", "position": [0, 0, 5]}],
        "objects": [{"type": "plane", "point": [0, 0, 0], "normal": [0, 0, 1], "material": "m"}]})
    assert renderer.render(scene).rays == {"primary": 256, "shadow": 256}


@requires_device
def test_compare_embree_without_the_extra_is_a_clear_error(tmp_path, capsys, monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_embree(name, *args, **kwargs):
        if name.startswith("embreex"):
            raise ImportError(name)
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_embree)
    assert main(["bench", str(SCENES / "mesh_smooth.toml"), "--repeat", "1", "--width", "16",
                 "--height", "16", "--compare-embree"]) == 2
    assert "pip install '.[bench]'" in capsys.readouterr().err


@pytest.mark.slow
@requires_device
def test_compare_embree_hit_counts_match(capsys, tmp_path):
    out_json = tmp_path / "b.json"
    assert main(["bench", str(SCENES / "mesh_torus.toml"), "--repeat", "1",
                 "--compare-embree", "--json", str(out_json)]) == 0
    out = capsys.readouterr().out.splitlines()
    embree = next(line for line in out if "embree" in line)
    ours, theirs = (int(x) for x in embree.split("hits ")[1].split(" vs "))
    assert abs(ours - theirs) <= 3  # rays through exact edges may go either way
    # The shadow rays of those hits, one per lit hit and light: as many as
    # the render traced (give or take the few that fp32 and fp64 decide
    # apart at N.L = 0), blocked alike by both.
    (result,) = json.loads(out_json.read_text())
    shadow = result["embree"]["shadow"]
    assert abs(shadow["rays"] - result["rays"]["shadow"]) <= 0.001 * shadow["rays"]
    assert shadow["occluded"] > 0
    assert abs(shadow["occluded"] - shadow["embree_occluded"]) <= 0.001 * shadow["rays"]
    assert shadow["ratio"] > 0 and shadow["embree_mrays_per_s"]["2"] > 0


def _mitsuba_works() -> bool:
    try:
        from pycl_render.tools.peers import _mitsuba

        _mitsuba()
        return True
    except Exception:  # noqa: BLE001 - any failure: the test below says which
        return False


@pytest.mark.slow
@requires_device
def test_compare_mitsuba_traces_the_same_rays(tmp_path):
    # The bench extra brings Mitsuba and CI installs the LLVM it needs: a
    # missing one is a failure here, not a skip.
    assert _mitsuba_works(), "Mitsuba 3's LLVM backend did not start (pip install '.[bench]', " \
                             "and an LLVM >= 16 such as Debian's libllvm19)"
    out_json = tmp_path / "m.json"
    assert main(["bench", str(SCENES / "mesh_torus.toml"), "--repeat", "1", "--width", "160",
                 "--height", "100", "--compare-mitsuba", "--json", str(out_json)]) == 0
    (result,) = json.loads(out_json.read_text())
    m = result["mitsuba"]
    assert m["rays"] == 160 * 100 and m["hits"] > 0
    assert abs(m["hits"] - m["mitsuba_hits"]) <= 3  # the same rays, the same triangles
    frame = m["frame"]
    assert frame["lights"] == 2 and frame["mitsuba_s"] > 0 and frame["render_s"] > 0
    assert frame["ratio"] == pytest.approx(frame["mitsuba_s"] / frame["render_s"])


@requires_device
def test_compare_mitsuba_without_its_llvm_is_a_clear_error(capsys, monkeypatch, request):
    import subprocess
    from types import SimpleNamespace

    from pycl_render.tools import peers

    # the probe's answer is kept per process: ask anew, and forget the fake one after
    peers.backend_failure.cache_clear()
    request.addfinalizer(peers.backend_failure.cache_clear)
    monkeypatch.setattr(subprocess, "run", lambda *a, **k: SimpleNamespace(
        returncode=-6, stderr="Critical Dr.Jit compiler failure: cannot use LLVM 15"))
    assert main(["bench", str(SCENES / "mesh_smooth.toml"), "--repeat", "1", "--width", "16",
                 "--height", "16", "--compare-mitsuba"]) == 2
    err = capsys.readouterr().err
    assert "LLVM" in err and "DRJIT_LIBLLVM_PATH" in err and len(err.strip().splitlines()) == 1


@requires_device
def test_bench_reports_the_build_time_even_for_a_cached_tree(tmp_path):
    # The second bench of the same scene finds its BVH in the cache: it must
    # still report what the build took, while the render does not pay it.
    from pycl_render.opencl.renderer import Renderer
    from pycl_render.tools.bench import bench_scene

    renderer = Renderer()
    first = bench_scene(renderer, str(SCENES / "mesh_smooth.toml"), 1, {"width": 16, "height": 12})
    again = bench_scene(renderer, str(SCENES / "mesh_smooth.toml"), 1, {"width": 16, "height": 12})
    assert first.build_s.accel > 0
    assert again.build_s.accel == first.build_s.accel


@requires_device
def test_generic_build_renders_the_same_rays(tmp_path):
    out = tmp_path / "b.json"
    args = [str(SCENES / "blinn.toml"), "--repeat", "1", "--width", "32", "--height", "16"]
    assert main(["bench", *args, "--json", str(out)]) == 0
    assert main(["bench", *args, "--generic", "--json", str(out.with_suffix(".g.json"))]) == 0
    (specialised,), (generic,) = (json.loads(out.read_text()),
                                  json.loads(out.with_suffix(".g.json").read_text()))
    assert (specialised["build"], generic["build"]) == ("specialised", "generic")
    assert specialised["rays"] == generic["rays"]
