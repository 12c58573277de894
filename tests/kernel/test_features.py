"""Specialised builds: what a scene needs decides what is compiled, and
every -D option the kernels read comes from Features (one definition on the
host, guarded by #error in the kernels)."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest
from conftest import SCENES, base_scene, surfaces_build

from pycl_render import constants, load_scene, scene_from_dict
from pycl_render.errors import BuildError
from pycl_render.kernel.features import MAX_TILE_PACKETS, Features, features_for
from pycl_render.opencl.program import build_program, kernel_dir


def test_flags_follow_the_scene():
    showcase = features_for(load_scene(SCENES / "showcase.toml"))
    assert (showcase.spheres, showcase.planes, showcase.triangles) == (True, True, True)
    assert (showcase.point, showcase.spot, showcase.directional) == (True, True, True)
    assert not showcase.smooth
    spheres_only = features_for(scene_from_dict(base_scene()))
    assert spheres_only == Features(planes=False, triangles=False, smooth=False, spot=False,
                                    directional=False, bvh=False, packet_bound=False,
                                    tile_packets=1)
    options = dataclasses.replace(spheres_only, lanes=8).build_options()
    assert "-DPR_HAS_SPOT=0" in options and "-DPR_HAS_PLANES=0" in options
    assert "-cl-fast-relaxed-math" not in options
    mesh = dataclasses.replace(features_for(load_scene(SCENES / "mesh_smooth.toml")), lanes=16)
    assert mesh.smooth and mesh.bvh and "-DPR_HAS_BVH=1" in mesh.build_options()


def test_shared_constants_come_from_the_host():
    defines = Features(lanes=16).defines()
    assert defines["PR_LANES"] == "16"
    assert defines["PR_TILE_W"] == str(constants.TILE_WIDTH)
    assert defines["PR_BVH_STACK"] == str(constants.BVH_STACK)
    assert defines["PR_LEAF_COUNT_BITS"] == str(constants.LEAF_COUNT_BITS)
    assert float(defines["PR_OFFSET_NEAR_ORIGIN"].rstrip("f")) == \
        constants.OFFSET_NEAR_ORIGIN["fp32"]
    assert float(Features(precision="fp64", lanes=8).defines()["PR_OFFSET_NEAR_ORIGIN"]) == \
        constants.OFFSET_NEAR_ORIGIN["fp64"]
    assert {defines[f"PR_LIGHT_{k.upper()}"] for k in constants.LIGHT_KINDS} == {"0", "1", "2"}
    assert float(defines["PR_TRIANGLE_REACH"].rstrip("f")) == constants.TRIANGLE_REACH["fp32"]


def test_triangle_reach_exceeds_every_distance_in_a_renderable_scene():
    # Points within the extent are at most 2 sqrt(3) extent apart; any-hit
    # triangle tests cut tmax to the reach, which must not cut a real hit.
    from pycl_render.scene.extent import EXTENT_RANGE

    for precision, (_, largest) in EXTENT_RANGE.items():
        assert constants.TRIANGLE_REACH[precision] >= 2 * 3 ** 0.5 * largest
        assert constants.TRIANGLE_REACH[precision] < constants.FAR[precision]


def test_kernel_sources_never_define_a_host_constant():
    # A second definition in the kernels would shadow the host's -D (and
    # the two could disagree: a stack of another depth writes out of bounds).
    host = set(Features(lanes=8).defines())
    for path in kernel_dir().glob("*.[ch]*"):
        defined = set(re.findall(r"^\s*#\s*define\s+(\w+)", path.read_text(), re.M))
        assert not defined & host, (path.name, defined & host)


def test_features_check_their_knobs():
    with pytest.raises(ValueError, match="lanes"):
        Features(lanes=12)
    with pytest.raises(ValueError, match="tile_width"):
        Features(lanes=8, tile_width=3)
    with pytest.raises(ValueError, match="set by Features itself"):
        Features(extra_defines=(("PR_LANES", "8"),))
    with pytest.raises(ValueError, match="unresolved"):
        Features().build_options()
    extra = Features(lanes=8, extra_defines=(("PR_EXP", "1"),))
    assert "-DPR_EXP=1" in extra.build_options()
    with pytest.raises(ValueError, match="ray_bvh"):
        Features(ray_bvh="wide4")
    for packets in (0, MAX_TILE_PACKETS + 1):
        with pytest.raises(ValueError, match="tile_packets"):
            Features(tile_packets=packets)


def test_the_bound_and_tiles_come_with_a_tree_of_more_than_one_node():
    small = features_for(load_scene(SCENES / "mtl_textures.toml"))  # 12 triangles
    assert small.bvh and (small.packet_bound, small.tile_packets) == (False, 1)
    big = features_for(load_scene(SCENES / "mesh_smooth.toml"))
    assert big.bvh and (big.packet_bound, big.tile_packets) == (True, constants.TILE_PACKETS)


def test_primary_tiles_are_packets_through_a_tree_without_counters():
    # The tile walk needs the tree and counts nothing; the rays path has no packets.
    tiled = Features(lanes=8, tile_packets=4)
    assert (tiled.primary_packets, tiled.primary_rays, tiled.tile_pixels) == (4, 32, 32)
    defines = tiled.defines()
    assert (defines["PR_TILE_PACKETS"], defines["PR_TILE_PIXELS"]) == ("4", "32")
    for other in (dataclasses.replace(tiled, bvh=False), dataclasses.replace(tiled, counters=True),
                  tiled.for_device("rays", 1)):
        assert (other.primary_packets, other.defines()["PR_TILE_PACKETS"]) == (1, "1")
        assert other.tile_pixels == (64 if other.kernels == "rays" else 8)
    # The packets' bound is the packets path's alone.
    assert tiled.defines()["PR_PACKET_BOUND"] == "1"
    assert tiled.for_device("rays", 1).defines()["PR_PACKET_BOUND"] == "0"
    assert dataclasses.replace(tiled, packet_bound=False).defines()["PR_PACKET_BOUND"] == "0"
    assert dataclasses.replace(tiled, counters=True).defines()["PR_PACKET_BOUND"] == "0"


def test_the_rays_tree_is_the_scenes_else_the_renderers_else_binary():
    # render.ray_bvh reaches the build; the packets' tree is always 8-wide,
    # so their build is one whatever the key says (one program, one cache entry).
    data = base_scene()
    data.setdefault("render", {})["ray_bvh"] = "wide8"
    wide = features_for(scene_from_dict(data))
    assert wide.ray_bvh == "wide8" and Features().ray_bvh is None
    rays = wide.for_device("rays", 8)
    assert rays.tree_layout == "wide_quantised" and rays.defines()["PR_RAY_WIDE"] == "1"
    packets = wide.for_device("packets", 8)
    assert packets.ray_bvh is None
    assert packets.tree_layout == "wide" and packets.defines()["PR_RAY_WIDE"] == "0"
    assert packets == dataclasses.replace(wide, ray_bvh=None).for_device("packets", 8)
    plain = Features().for_device("rays", 8)
    assert plain.tree_layout == "binary" and plain.defines()["PR_RAY_WIDE"] == "0"
    assert Features().for_device("rays", 8, "wide8").tree_layout == "wide_quantised"
    assert wide.for_device("rays", 8, "binary").tree_layout == "wide_quantised"  # the scene's


def test_every_host_define_is_required_by_the_kernels(renderer):
    # Each -D Features sets is checked by an #error in common.h: a build
    # that lacks one fails before any code could use a wrong value.
    # (probe.cl includes only common.h, where every check is: a quick build.)
    from pycl_render.kernel.layout import probe_fields

    options = Features(lanes=8).build_options()
    build_program(renderer.context, "probe.cl", [*options, f"-DPR_PROBE_FIELDS={probe_fields()}"])
    for option in options:
        rest = [o for o in options if o != option]
        with pytest.raises(BuildError, match="must be set|is missing"):
            build_program(renderer.context, "probe.cl",
                          [*rest, f"-DPR_PROBE_FIELDS={probe_fields()}"])


def spot_scene():
    data = base_scene(width=17, height=17)
    data["lights"] = [{"type": "spot", "position": [0, 0, 5], "direction": [0, 0, -1],
                       "cutoff": 20}]
    data["ambient"] = {"intensity": [0.1, 0.1, 0.1]}
    return scene_from_dict(data)


def test_build_without_spots_has_no_spot_code(renderer):
    # The spot light is in the buffers either way; only a build with spot
    # code can light anything with it. Without it, the centre pixel keeps the
    # ambient term alone: the spot path is not in that program.
    scene = spot_scene()
    needed = features_for(scene)
    assert needed.spot
    with_spot = renderer.render(scene, needed).image
    without_spot = renderer.render(scene, dataclasses.replace(needed, spot=False)).image
    np.testing.assert_allclose(without_spot[8, 8], 0.1 * 0.8, rtol=1e-6)
    assert with_spot[8, 8, 0] > 0.5


def test_generic_build_renders_the_same_image(renderer):
    scene = load_scene(SCENES / "showcase.toml").with_render(width=64, height=36)
    specialised = renderer.render(scene).image
    generic_features = features_for(scene).generic()
    assert generic_features == Features()
    np.testing.assert_array_equal(specialised, renderer.render(scene, generic_features).image)


@pytest.mark.parametrize("name", sorted(p.name for p in SCENES.iterdir()
                                        if p.suffix in (".toml", ".json")))
def test_every_scenes_own_build_renders_its_generic_image(first_renderer, name):
    """Each shipped scene's specialised build, on both kernel paths: the
    image of its generic build, bit for bit (what lets
    tests/kernels_vs_reference/test_kernels_vs_reference.py test the generic builds alone, in
    every precision; the flags that specialise are the same in fp64)."""
    scene = load_scene(SCENES / name).with_render(width=40, height=30)
    scene = scene.at_frame(3) if scene.animation else scene
    own = features_for(scene)
    np.testing.assert_array_equal(first_renderer.render(scene, own).image,
                                  first_renderer.render(scene, own.generic()).image)


@pytest.mark.parametrize("name", ["showcase.toml", "mtl_textures.toml", "mesh_smooth.toml"])
def test_the_surface_features_change_no_image_without_them(first_renderer, name):
    """Every map, the texture transform, vertex colours and cutouts compiled
    into a build whose scene has none of them (or only a diffuse texture):
    the same image bit for bit (what lets the surface tests share
    conftest.surfaces_build; a colours build once read past a scene's
    one-entry colour buffer)."""
    scene = load_scene(SCENES / name).with_render(width=40, height=30)
    np.testing.assert_array_equal(first_renderer.render(scene, features_for(scene).generic()).image,
                                  first_renderer.render(scene, surfaces_build(scene)).image)


def test_every_sample_count_renders_with_one_program(renderer):
    # The samples per pixel are a value in the frame: a preview at 1 spp and
    # a render at 16 share the build (each used to compile its own).
    from pycl_render.reference.renderer import render_reference

    scene = load_scene(SCENES / "showcase.toml").with_render(width=24, height=16,
                                                            precision="fp64")
    renderer.render(scene.with_render(samples=1))
    built = len(renderer.programs)
    for samples in (4, 9):
        sampled = scene.with_render(samples=samples)
        image = renderer.render(sampled).image
        assert len(renderer.programs) == built
        # at each count's sample positions (fp64 against float64: 1e-9, as everywhere)
        np.testing.assert_allclose(image, render_reference(sampled), rtol=0, atol=1e-9)


@pytest.mark.parametrize("lanes, tile_width", [(8, 2), (16, 8)])
def test_packet_and_tile_shape_are_knobs(renderer, lanes, tile_width):
    # Any packet width and tile shape the kernels accept renders the same
    # image: the host's tile order follows Features as the kernels do.
    scene = load_scene(SCENES / "showcase.toml").with_render(width=37, height=21)
    default = renderer.render(scene).image
    shaped = renderer.render(scene, dataclasses.replace(features_for(scene), lanes=lanes,
                                                        tile_width=tile_width))
    assert shaped.features.lanes == lanes
    np.testing.assert_allclose(shaped.image, default, atol=1e-6)
