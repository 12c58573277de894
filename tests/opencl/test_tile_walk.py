"""Tiles of primary rays (kernels/bvh.cl, pr_bvh_tile_nearest) and the
packets' bound (PR_PACKET_BOUND) find the packet walk's hits.

The bound of a tile's rays only skips boxes that no lane's own box test
would accept, and every packet still meets every leaf its lanes meet, so
each finds the nearest hits it finds alone: the same distances, and the
same ids and colours where no two primitives lie at one distance along a
ray (the walks meet leaves in other orders, and each keeps the first of a
tie). Tested against the packet walk, not the reference: the reference
tests already hold the packet walk (and now these walks, the defaults) to
the contract."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest
from conftest import SCENES, generic_features

from pycl_render.kernel.features import MAX_TILE_PACKETS, features_for
from pycl_render.scene.load import load_scene

PASSES = ("depth", "object")


def _scenes():
    """Spheres, planes and a triangle with 2x2 samples, at a size with
    partial tiles; a smooth mesh over a terrain of quads (the tree's cases)."""
    showcase = load_scene(SCENES / "showcase.toml").with_render(width=37, height=21, samples=4,
                                                                 passes=PASSES)
    meshes = load_scene(SCENES / "mesh_torus.toml").with_render(width=61, height=43,
                                                                passes=PASSES)
    return {"showcase": showcase, "meshes": meshes}


SCENES_BY_NAME = _scenes()


def _check_same(tiled, packet, ties: float = 0.01) -> None:
    """The same nearest distance at every pixel; the same primitive, and so
    the same colour, wherever two primitives do not tie at that distance:
    on at most the fraction `ties` of the pixels (a far camera's fp32
    distances tie often: each walk keeps the first it meets, and the walks
    meet leaves in other orders)."""
    assert tiled.features.primary_packets > 1 and packet.features.primary_packets == 1
    assert np.isfinite(tiled.image).all()
    np.testing.assert_array_equal(tiled.passes["depth"], packet.passes["depth"])
    same = (tiled.passes["object"] == packet.passes["object"]).all(-1)
    assert same.mean() >= 1 - ties
    np.testing.assert_array_equal(tiled.image[same], packet.image[same])


# One build per mode serves both scenes (every primitive and light compiled in).
MODES = [("fp32", "watertight", 2), ("fp32", "watertight", MAX_TILE_PACKETS),
         ("fp32", "moller", 4), ("fp64", "watertight", 4), ("fp64", "moller", 4)]


@pytest.mark.parametrize("precision, triangle_test, packets", MODES)
@pytest.mark.parametrize("name", list(SCENES_BY_NAME))
def test_tiles_find_the_packet_walks_hits(pocl_renderer, name, precision, triangle_test, packets):
    scene = SCENES_BY_NAME[name]
    base = dataclasses.replace(generic_features(precision, False, triangle_test), passes=PASSES,
                               kernels="packets")
    packet = pocl_renderer.render(scene, dataclasses.replace(base, tile_packets=1,
                                                             packet_bound=False))
    tiled = pocl_renderer.render(scene, dataclasses.replace(base, tile_packets=packets))
    _check_same(tiled, packet)


def test_tiles_of_16_lane_packets_find_the_packet_walks_hits(pocl_renderer):
    # AVX-512 devices trace 16 rays a packet: a tile of 4 is then 4x16 pixels.
    scene = SCENES_BY_NAME["meshes"]
    base = dataclasses.replace(generic_features("fp32", False), passes=PASSES, kernels="packets",
                               lanes=16)
    packet = pocl_renderer.render(scene, dataclasses.replace(base, tile_packets=1,
                                                             packet_bound=False))
    tiled = pocl_renderer.render(scene, dataclasses.replace(base, tile_packets=4))
    assert tiled.features.tile_pixels == 64
    _check_same(tiled, packet)


def test_the_default_tiles_find_the_packet_walks_hits_on_every_device(renderer):
    scene = SCENES_BY_NAME["meshes"]
    features = renderer.resolve(features_for(scene))
    if features.kernels != "packets":
        pytest.skip("the device renders on the rays path (one ray a work-item, no tiles)")
    tiled = renderer.render(scene, features)
    packet = renderer.render(scene, dataclasses.replace(features, tile_packets=1,
                                                        packet_bound=False))
    _check_same(tiled, packet)


# Cameras that make a tile's bound degenerate: nearly parallel rays, rays
# spread over almost a half-space, one pixel, one column or one row of
# pixels (every tile partial), and a camera a million units away.
CAMERAS = {
    "fov 1e-3": ({"fov": 1e-3}, {}),
    "fov 179": ({"fov": 179}, {"width": 480, "height": 320}),  # the mesh in the centre pixels
    "1x1": ({}, {"width": 1, "height": 1}),
    "1x10000": ({}, {"width": 1, "height": 10000}),
    "10000x1": ({}, {"width": 10000, "height": 1}),
    "far, fov 1e-4": ({"position": [0, 3e5, 1e6], "fov": 1e-4}, {}),
}


@pytest.mark.parametrize("camera, render", list(CAMERAS.values()), ids=list(CAMERAS))
def test_degenerate_tiles_render_as_the_packets_do(pocl_renderer, camera, render):
    scene = SCENES_BY_NAME["meshes"]
    scene = load_scene_with_camera(scene, camera).with_render(**{"width": 24, "height": 16,
                                                                 **render})
    base = dataclasses.replace(generic_features("fp32", False), passes=PASSES, kernels="packets")
    packet = pocl_renderer.render(scene, dataclasses.replace(base, tile_packets=1,
                                                             packet_bound=False))
    tiled = pocl_renderer.render(scene, dataclasses.replace(base, tile_packets=4))
    # 10^6 away, fp32 distances step by 0.06, ten times the mesh's triangles
    _check_same(tiled, packet, ties=0.1 if "position" in camera else 0.01)
    assert (packet.passes["object"] >= 0).any() or render.get("width") == 1


def load_scene_with_camera(scene, changes: dict):
    """The scene with its camera's `changes` (position, fov)."""
    camera = scene.camera
    if "position" in changes:
        camera = dataclasses.replace(camera, position=tuple(float(c) for c in changes["position"]))
    if "fov" in changes:
        camera = dataclasses.replace(camera, fov=float(changes["fov"]))
    return dataclasses.replace(scene, camera=camera)


def test_a_device_refusing_tiles_renders_one_packet_a_work_item(monkeypatch, pocl_renderer):
    """A build of several-packet tiles that fails (as on a device whose
    private memory a tile's packets exceed) is said once, in one line, and
    the device renders one packet a work-item from then on: the image that
    build gives."""
    from conftest import POCL_FIRST

    from pycl_render.errors import BuildError, DeviceWarning
    from pycl_render.opencl import program as program_module
    from pycl_render.opencl.renderer import Renderer

    scene = SCENES_BY_NAME["meshes"]
    expected = pocl_renderer.render(scene, dataclasses.replace(
        pocl_renderer.resolve(features_for(scene)), tile_packets=1))
    built = program_module.build_program

    def refusing(context, entry, options):
        if any(o.startswith("-DPR_TILE_PACKETS=") and o != "-DPR_TILE_PACKETS=1"
               for o in options):
            raise BuildError("device X: building render.cl failed: uses too much private memory")
        return built(context, entry, options)

    monkeypatch.setattr(program_module, "build_program", refusing)
    renderer = Renderer(POCL_FIRST)
    assert renderer.resolve(features_for(scene)).primary_packets > 1
    with pytest.warns(DeviceWarning) as said:
        result = renderer.render(scene)
    assert len(said) == 1 and "\n" not in str(said[0].message)
    assert "4-packet tiles failed" in str(said[0].message)
    assert "too much private memory" in str(said[0].message)
    assert result.features.primary_packets == 1
    np.testing.assert_array_equal(result.image, expected.image)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # said once: the next render asks for no tiles
        again = renderer.render(scene)
        rays_hits = renderer.trace_rays(scene, np.array([[0.0, 2.0, 3.0]]),
                                        np.array([[0.0, -0.55, -0.83]]))
    np.testing.assert_array_equal(again.image, expected.image)
    assert rays_hits[1][0] >= 0
