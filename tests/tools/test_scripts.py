"""The A/B measurement scripts run through the library's knobs (Features,
BvhParams), with nothing patched."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from conftest import DEVICES, REPO, requires_device


@pytest.fixture
def spheres(tmp_path):
    # Ten spheres: enough for a BVH, small enough to render quickly.
    scene = {"render": {"width": 32, "height": 16},
             "camera": {"position": [0, 1, 6], "look_at": [0, 0, 0]},
             "materials": {"m": {}}, "lights": [{"type": "point", "position": [2, 4, 3]}],
             "objects": [{"type": "sphere", "center": [i - 4.5, 0, 0], "radius": 0.4,
                          "material": "m"} for i in range(10)]}
    path = tmp_path / "spheres.json"
    path.write_text(json.dumps(scene))
    return path


def run(*args):
    proc = subprocess.run([sys.executable, *args], capture_output=True, text=True, cwd=REPO,
                          check=False)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


@pytest.mark.slow
@requires_device
def test_ab_kernels(spheres):
    # Every knob of B at once: an extra define, the packet width, the tile width.
    out = run("scripts/ab_kernels.py", "--b=-DPR_UNUSED=1", "--b-lanes", "8", "--b-tile-width",
              "2", "--runs", "2", str(spheres))
    assert "B/A primary" in out


@pytest.mark.slow
@requires_device
def test_ab_kernels_of_the_rays_walk(spheres):
    # As scripts/gpu_check.sh times the rays path's trail against its stack build.
    out = run("scripts/ab_kernels.py", "--b=-DPR_RAY_STACKED=1", "--kernels", "rays", "--device",
              DEVICES[0], "--local-size", "64", "--runs", "2", str(spheres))
    assert "B/A primary" in out


@pytest.mark.slow
@requires_device
def test_ab_bvh(spheres):
    out = run("scripts/ab_bvh.py", '[{}, {"leaf_max": 2}, {"LEAF_MAX": 4}]', str(spheres))
    lines = out.splitlines()
    assert len(lines) == 3 and "{'leaf_max': 2}" in lines[1] and "{'leaf_max': 4}" in lines[2]


@pytest.mark.parametrize("lights", [1, 4])
def test_make_mesh_writes_the_benchmark_scenes(tmp_path, lights):
    from pycl_render.scene.load import load_scene
    from pycl_render.scene.model import Mesh

    obj, toml = tmp_path / "t.obj", tmp_path / "t.toml"
    run("scripts/make_mesh.py", "torus", "2000", str(obj), "--scene", str(toml),
        "--lights", str(lights))
    scene = load_scene(toml)
    assert [light.kind for light in scene.lights] == ["point"] * lights
    (mesh,) = [o for o in scene.objects if isinstance(o, Mesh)]
    assert len(mesh.corners) >= 1900 and mesh.shaded_smooth
    # the four-light frame is diffuse, as Mitsuba's comparison renders it
    specular = scene.materials[mesh.material].specular
    assert (specular == (0.0, 0.0, 0.0)) == (lights == 4)


def test_make_mesh_scatters_separate_tori_at_many_depths(tmp_path):
    import numpy as np

    from pycl_render.meshes.load import read_mesh

    obj = tmp_path / "s.obj"
    run("scripts/make_mesh.py", "scatter", "4000", str(obj), "--seed", "3")
    mesh = read_mesh(obj)
    assert len(mesh.faces) == 4000  # 20 tori of 200 triangles
    corners = mesh.positions[mesh.faces]
    assert np.isfinite(corners).all() and (np.abs(corners) < 1.3).all()
    # each torus is its own closed grid: no face uses two tori's vertices
    piece = mesh.faces // (len(mesh.positions) // 20)
    assert (piece == piece[:, :1]).all() and len(np.unique(piece)) == 20
    depths = corners.reshape(-1, 3)[:, 2]
    assert depths.max() - depths.min() > 1.5


@pytest.mark.slow
@requires_device
def test_ab_passes(spheres):
    # Two passes alone (each is a build): the others go through the same loop.
    out = run("scripts/ab_passes.py", str(spheres), "--rounds", "2", "--passes", "uv,depth")
    lines = out.splitlines()
    assert [line.split()[0] for line in lines[1:]] == ["none", "depth", "uv", "all"]


@pytest.mark.slow
@requires_device
def test_the_surface_scenes_and_their_paired_rounds(tmp_path):
    from pycl_render import load_scene
    from pycl_render.kernel.features import features_for

    run("scripts/make_surface_scenes.py", str(tmp_path), "--columns", "8", "--rows", "6",
        "--size", "32x24")
    maps = {name: features_for(load_scene(tmp_path / name / "scene.json")).maps
            for name in ("plain", "normal", "bump", "both")}
    assert maps == {"plain": (), "normal": ("normal",), "bump": ("bump",),
                    "both": ("normal", "bump")}
    out = run("scripts/ab_scenes.py", str(tmp_path / "plain" / "scene.json"),
              str(tmp_path / "both" / "scene.json"), "--rounds", "2")
    lines = out.splitlines()
    assert len(lines) == 3 and "shade" in lines[2] and "(  +0.0)" in lines[1]
