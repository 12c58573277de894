"""The Renderer: uploads reused by content, the timeline of every device
operation, fp64 refusal, and use from several threads."""

from __future__ import annotations

import dataclasses
import pickle
import threading

import numpy as np
import pytest
from conftest import SCENES, base_scene

from pycl_render import UserError, load_scene, scene_from_dict
from pycl_render.kernel.features import features_for
from pycl_render.kernel.layout import struct_dtype
from pycl_render.opencl.renderer import Renderer
from pycl_render.operations import stage_seconds


def mesh_scene():
    return load_scene(SCENES / "mesh_smooth.toml").with_render(width=16, height=12).at_frame(1)


def test_uploads_are_reused_for_equal_content(renderer):
    # A scene of the same content, even one that went through pickle (as to
    # a worker process), renders without packing or uploading again; other
    # content or other features repack.
    renderer.render(scene_from_dict(base_scene()))  # whatever earlier tests uploaded is gone
    scene = mesh_scene()
    features = features_for(scene)
    first_packed, _, fresh = renderer.upload(scene, features)
    assert fresh and [op.name for op in renderer.upload_timeline][:2] == ["frame", "spheres"]
    first = renderer.render(scene, features)
    assert first.accel_s == 0.0 and not any(op.stage == "scene" for op in first.timeline)
    copy = pickle.loads(pickle.dumps(scene))
    assert copy is not scene and copy.fingerprint == scene.fingerprint
    again = renderer.render(copy, features)
    assert np.array_equal(first.image, again.image)
    assert renderer.upload(copy, features)[0] is first_packed
    assert renderer.upload(scene, dataclasses.replace(features, bvh=False))[2]
    assert renderer.upload(scene.with_render(width=17), features)[2]
    moved = dataclasses.replace(scene, camera=dataclasses.replace(scene.camera, fov=40.0))
    assert moved.fingerprint != scene.fingerprint


def test_timeline_lists_every_launch_and_copy(renderer):
    other = base_scene()
    other["objects"][0]["radius"] = 2  # other objects: this scene's upload is all fresh
    renderer.render(scene_from_dict(other))
    scene = scene_from_dict(base_scene(samples=4)).with_render(width=20, height=10)
    result = renderer.render(scene)
    ops = result.timeline
    kinds = [op.kind for op in ops]
    # 17 scene buffers up (packing.kernel_arrays), counters zeroed, 4 passes of two
    # kernels, image and counts down.
    assert kinds == ["upload"] * 18 + ["kernel"] * 8 + ["download"] * 2
    assert [op.name for op in ops if op.kind == "kernel"] == ["pr_trace_primary", "pr_shade"] * 4
    lanes = result.features.lanes
    padded = -(-20 // 4) * 4 * -(-10 // (lanes // 4)) * (lanes // 4)
    for op in ops:
        assert op.end_ns >= op.start_ns >= op.queued_ns > 0 and op.event is not None
        if op.kind == "kernel":
            assert op.local_size == (64,) and op.global_size[0] % 64 == 0
            assert op.global_size[0] * lanes >= padded and op.nbytes == 0
        else:  # a copy's event holds its host array no longer
            assert op.nbytes > 0 and op.global_size == () and op.event.get_ward() is None
    image_op = next(op for op in ops if op.name == "image")
    assert image_op.nbytes == padded * 4 * 4  # real4 per pixel in fp32
    frame_op = next(op for op in ops if op.name == "frame")
    assert frame_op.nbytes == struct_dtype("pr_frame", "fp32").itemsize
    assert result.stage_s == stage_seconds(ops) and set(result.stage_s) == {"primary", "shade"}
    assert result.stage_s["shade"] == sum(op.seconds for op in ops if op.name == "pr_shade")
    # The timeline is plain data: it survives pickling without its events.
    back = pickle.loads(pickle.dumps(result))
    assert back.timeline == ops and back.timeline[0].event is None


def test_frames_of_the_same_objects_upload_only_what_changed(renderer):
    # An animation's frames (or scenes) that share their objects keep the
    # geometry's buffers on the device; the frame, materials and lights go up.
    data = base_scene()
    data["objects"].append({"type": "mesh", "file": "meshes/icosphere.obj", "material": "m",
                            "transform": {"translate": [2, 0, 0]}})
    first = scene_from_dict(data, base_dir=SCENES)
    renderer.render(first)
    data["camera"]["position"] = [1, 1, 5]
    data["lights"][0]["intensity"] = [0.5, 0.5, 0.5]
    moved = scene_from_dict(data, base_dir=SCENES)
    result = renderer.render(moved)
    assert [op.name for op in result.timeline if op.kind == "upload"] == [
        "frame", "materials", "lights", "texmaps", "shadow-ray counters"]  # maps go with them
    assert result.accel_s == 0.0
    fresh = Renderer(renderer.device).render(moved)
    np.testing.assert_array_equal(result.image, fresh.image)


def test_ray_launches_are_recorded_too(renderer):
    scene = scene_from_dict(base_scene())
    origins = np.tile([0.0, 0.0, 5.0], (50, 1))
    directions = np.tile([0.0, 0.0, -1.0], (50, 1))
    t, prim, seconds = renderer.trace_rays(scene, origins, directions)
    np.testing.assert_allclose(t, 4.0, rtol=1e-6)
    assert (prim == 0).all() and seconds > 0
    blocked, seconds = renderer.occluded_rays(scene, origins, directions, np.full(50, 3.0))
    assert not blocked.any() and seconds > 0


def test_fp64_on_a_device_without_it_is_a_user_error(renderer, monkeypatch):
    import pycl_render.opencl.session as session

    monkeypatch.setattr(session, "has_fp64", lambda device: False)
    with pytest.raises(UserError, match="has no fp64 support .*use --precision fp32"):
        renderer.render(scene_from_dict(base_scene()).with_render(precision="fp64"))


def test_threads_share_one_renderer(renderer):
    scenes = [scene_from_dict(base_scene()).with_render(width=24 + k, height=16) for k in range(4)]
    alone = [renderer.render(s).image for s in scenes]
    together = [None] * len(scenes)

    def work(k):
        together[k] = renderer.render(scenes[k]).image

    threads = [threading.Thread(target=work, args=(k,)) for k in range(len(scenes))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for a, b in zip(alone, together, strict=True):
        assert np.array_equal(a, b)


def test_bands_are_whole_rows_and_change_nothing(renderer, monkeypatch):
    # Images bigger than a band are rendered, read back and handed on a band
    # at a time; small bands here make several of a small image.
    from pycl_render.kernel import bands as render

    scene = load_scene(SCENES / "showcase.toml").with_render(width=45, height=29, samples=4)
    whole = renderer.render(scene).image
    monkeypatch.setattr(render, "MAX_BAND_PIXELS", 300)  # under one row of tiles: one row each
    bands = []
    result = renderer.render(scene, rows=lambda band, passes_band: bands.append(band))
    assert result.image is None and len(bands) > 3
    assert all(b.shape[1:] == (45, 3) and b.dtype == whole.dtype for b in bands)
    np.testing.assert_array_equal(np.concatenate(bands), whole)
    monkeypatch.setattr(render, "MAX_BAND_PIXELS", 1000)  # several rows of tiles each
    np.testing.assert_array_equal(renderer.render(scene).image, whole)


@pytest.mark.parametrize("lanes", [8, 16])
@pytest.mark.parametrize("local_size", [None, 1, 64, 100, 256])
@pytest.mark.parametrize("size", [(1920, 1080), (7680, 4320), (16384, 3), (5, 16384)])
def test_no_band_launches_more_work_items_than_one_kernel_variant_covers(lanes, local_size, size):
    # PoCL compiles a second variant of a kernel for grids of 65535 work-items
    # or more, which the warm-up launch does not compile: no band may be one.
    from pycl_render.kernel.bands import MAX_LAUNCH_ITEMS, band_pixels, global_size
    from pycl_render.kernel.tiles import Tiles

    tiles = Tiles(*size, lanes)
    band = band_pixels(tiles, lanes, local_size)
    assert band % tiles.row_pixels == 0 or band == tiles.padded_pixels
    assert global_size(band, lanes, local_size)[0] <= MAX_LAUNCH_ITEMS < 65535


def test_bands_stay_under_the_launch_limit_and_change_nothing(renderer, monkeypatch):
    from pycl_render.kernel import bands as render

    scene = load_scene(SCENES / "showcase.toml").with_render(width=61, height=40)
    whole = renderer.render(scene).image
    monkeypatch.setattr(render, "MAX_LAUNCH_ITEMS", 3 * render.LOCAL_SIZE + 5)
    narrow = renderer.render(scene)
    launches = [op for op in narrow.timeline if op.kind == "kernel"]
    assert len(launches) > 2 and all(op.global_size[0] <= 3 * render.LOCAL_SIZE for op in launches)
    np.testing.assert_array_equal(narrow.image, whole)


@pytest.mark.parametrize("local_size", [None, 8, 128])
def test_every_work_group_size_renders_the_same_image(renderer, local_size):
    scene = scene_from_dict(base_scene(samples=4)).with_render(width=37, height=23)
    other = Renderer(renderer.device, local_size=local_size).render(scene)
    np.testing.assert_array_equal(other.image, renderer.render(scene).image)
    launches = [op for op in other.timeline if op.kind == "kernel"]
    assert {op.local_size for op in launches} == {(local_size,) if local_size else ()}


def test_a_work_group_size_the_device_cannot_run_is_refused(renderer):
    for bad in (0, renderer.device.max_work_group_size + 1, 2.5):
        with pytest.raises(UserError, match="local size: must be in"):
            Renderer(renderer.device, local_size=bad)


def test_bands_are_sized_by_measured_time_and_give_the_same_image(renderer, monkeypatch):
    # No launch may run long (display GPUs kill those past about a second):
    # each band holds what BAND_SECONDS of the kernel time per pixel that the
    # band before measured allows. With a tiny budget every band is one row
    # of tiles; the image is the same.
    from pycl_render.kernel import bands as render_module

    scene = scene_from_dict(base_scene(samples=4)).with_render(width=64, height=40)
    whole = renderer.render(scene)
    budget = render_module.BAND_SECONDS
    monkeypatch.setattr(render_module, "BAND_SECONDS", 1e-9)
    monkeypatch.setattr(render_module, "FIRST_BAND_PIXELS", 1)
    rows = []
    banded = Renderer(renderer.device).render(scene, rows=lambda band, passes_band:
                                              rows.append(band))
    np.testing.assert_array_equal(np.concatenate(rows), whole.image)
    assert banded.rays == whole.rays
    reads = [op for op in banded.timeline if op.name == "image"]
    assert len(reads) == len(rows) > 2 and len({len(r) for r in rows}) == 1
    kernels = [op for op in whole.timeline if op.kind == "kernel"]
    assert max(op.seconds for op in kernels) < budget


def test_a_gpu_defaults_to_the_rays_path_and_wide_launches():
    """Chosen without a GPU at hand: from the device's type and compute units."""
    from types import SimpleNamespace

    import pyopencl as cl

    from pycl_render.kernel.bands import GPU_ITEMS_PER_UNIT, MAX_LAUNCH_ITEMS, launch_items
    from pycl_render.opencl.devices import default_kernels

    gpu = SimpleNamespace(type=cl.device_type.GPU, max_compute_units=132)
    cpu = SimpleNamespace(type=cl.device_type.CPU, max_compute_units=2)
    assert default_kernels(gpu) == "rays" and default_kernels(cpu) == "packets"
    assert launch_items(gpu=True, compute_units=132) == 132 * GPU_ITEMS_PER_UNIT > 1_000_000
    assert launch_items(gpu=False, compute_units=2) == MAX_LAUNCH_ITEMS
    assert launch_items(gpu=True, compute_units=1) == MAX_LAUNCH_ITEMS  # never fewer than a CPU's


def test_the_rays_path_tiles_a_work_group_as_8x8_pixels(renderer):
    from pycl_render.kernel.features import features_for

    scene = load_scene(SCENES / "showcase.toml").with_render(width=21, height=13)
    rays = renderer.resolve(dataclasses.replace(features_for(scene), kernels="rays"))
    assert (rays.lanes, rays.tile_width, rays.tile_pixels) == (1, 8, 64)
    assert "-DPR_TILE_PIXELS=64" in rays.build_options()
    packets = renderer.resolve(features_for(scene))
    # the same image either way, padding cropped (21 x 13 fills no tile)
    np.testing.assert_array_equal(renderer.render(scene, rays).image,
                                  renderer.render(scene, packets).image)
