"""Where passes go: layers of an EXR, `<stem>.<pass>.npy`
beside a PNG or .npy image, streamed by bands, written all or nothing; the
camera metadata beside every image and in an EXR's header."""

from __future__ import annotations

import json
import os

import numpy as np
import OpenEXR
import pytest
from conftest import base_scene

from pycl_render.cli import main
from pycl_render.output.complete import is_complete_output
from pycl_render.output.sidecars import pass_path
from pycl_render.output.writer import ImageWriter, write_image
from pycl_render.scene.passes import ID_PASSES, MISS_VALUES, PASSES, pass_dtype, pass_shape

H, W = 5, 7
CAMERA = json.dumps({"width": W, "height": H, "K": [[1, 0, 3.5], [0, 1, 2.5], [0, 0, 1]]})


def numbered_passes(names=PASSES, dtype=np.float64) -> dict[str, np.ndarray]:
    """Every pass with its own value per pixel and channel; the first row a
    miss (inf depth, -1 ids), as a render's background gives."""
    passes = {}
    for name in names:
        shape = pass_shape(name, H, W)
        values = np.arange(np.prod(shape)).reshape(shape).astype(pass_dtype(name, dtype))
        values[0] = MISS_VALUES[name]  # the first row: what a miss gives
        passes[name] = values / 16 if name not in ID_PASSES else values
    return passes


def image():
    return np.linspace(0, 1, H * W * 3).reshape(H, W, 3)


def exr_channels(path):
    channels = OpenEXR.File(str(path), separate_channels=True).channels()
    return {name: c.pixels for name, c in channels.items()}


def test_an_exr_holds_every_pass_as_named_layers_and_the_camera_in_its_header(tmp_path):
    passes = numbered_passes()
    write_image(tmp_path / "a.exr", image(), passes=passes, camera=CAMERA)
    channels = exr_channels(tmp_path / "a.exr")
    assert sorted(channels) == sorted(
        ["R", "G", "B", "depth.Z", "z.Z", "normal.X", "normal.Y", "normal.Z", "albedo.R",
         "albedo.G", "albedo.B", "object.id", "object.face", "material.id", "uv.U", "uv.V"])
    np.testing.assert_array_equal(channels["depth.Z"], passes["depth"].astype(np.float32))
    assert np.isinf(channels["depth.Z"][0]).all()
    np.testing.assert_array_equal(channels["normal.Y"], passes["normal"][..., 1])
    np.testing.assert_array_equal(channels["uv.V"], passes["uv"][..., 1])
    assert channels["object.id"].dtype == np.uint32 and channels["material.id"].dtype == np.uint32
    assert (channels["object.id"][0] == 0xFFFFFFFF).all()  # a miss's -1
    np.testing.assert_array_equal(channels["object.face"][1:], passes["object"][1:, :, 1])
    np.testing.assert_array_equal(channels["material.id"][1:], passes["material"][1:])
    assert OpenEXR.File(str(tmp_path / "a.exr")).header()["camera"] == CAMERA
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.camera.json", "a.exr"]
    assert (tmp_path / "a.camera.json").read_text() == CAMERA


def test_a_half_exr_keeps_distances_and_texture_coordinates_in_float32(tmp_path):
    write_image(tmp_path / "h.exr", image(), half=True, passes=numbered_passes())
    channels = exr_channels(tmp_path / "h.exr")
    assert channels["R"].dtype == channels["normal.X"].dtype == channels["albedo.G"].dtype \
        == np.float16
    assert channels["depth.Z"].dtype == channels["z.Z"].dtype == channels["uv.U"].dtype \
        == np.float32


def test_without_the_streaming_exr_writer_the_passes_are_the_same(tmp_path, monkeypatch):
    passes = numbered_passes(("depth", "object", "normal"))
    write_image(tmp_path / "streamed.exr", image(), passes=passes, camera=CAMERA)
    monkeypatch.delattr(OpenEXR, "OutputFile")
    write_image(tmp_path / "whole.exr", image(), passes=passes, camera=CAMERA)
    streamed, whole = exr_channels(tmp_path / "streamed.exr"), exr_channels(tmp_path / "whole.exr")
    assert sorted(streamed) == sorted(whole)
    for name in streamed:
        assert streamed[name].dtype == whole[name].dtype
        np.testing.assert_array_equal(streamed[name], whole[name])
    assert OpenEXR.File(str(tmp_path / "whole.exr")).header()["camera"] == CAMERA


@pytest.mark.parametrize("suffix", [".png", ".npy"])
def test_beside_png_and_npy_each_pass_is_an_npy_file_of_its_own(tmp_path, suffix):
    passes = numbered_passes()
    write_image(tmp_path / f"a{suffix}", image(), passes=passes, camera=CAMERA)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [f"a{suffix}", "a.camera.json"] + [f"a.{name}.npy" for name in PASSES])
    shapes = {"depth": (H, W), "z": (H, W), "normal": (H, W, 3), "albedo": (H, W, 3),
              "object": (H, W, 2), "material": (H, W), "uv": (H, W, 2)}
    for name, values in passes.items():
        stored = np.load(pass_path(tmp_path / f"a{suffix}", name))
        assert stored.shape == shapes[name]
        assert stored.dtype == (np.int32 if name in ID_PASSES else np.float32)
        np.testing.assert_array_equal(stored, values.astype(stored.dtype))


def test_pass_files_do_not_depend_on_how_the_bands_come(tmp_path):
    passes = numbered_passes(("depth", "object", "uv"))
    write_image(tmp_path / "whole.npy", image(), passes=passes)
    with ImageWriter(tmp_path / "bands.npy", W, H, passes=tuple(passes)) as out:
        for start, stop in ((0, 1), (1, 4), (4, 5)):
            out.write_rows(image()[start:stop],
                           {name: values[start:stop] for name, values in passes.items()})
    for name in passes:
        assert pass_path(tmp_path / "whole.npy", name).read_bytes() == \
            pass_path(tmp_path / "bands.npy", name).read_bytes()


def test_a_write_that_goes_wrong_leaves_neither_image_nor_passes(tmp_path):
    passes = numbered_passes(("depth", "normal"))
    with pytest.raises(ValueError, match="passes"), \
            ImageWriter(tmp_path / "a.png", W, H, passes=("depth", "normal"),
                        camera=CAMERA) as out:
        out.write_rows(image()[:2], {"depth": passes["depth"][:2]})  # normal left out
    with pytest.raises(KeyboardInterrupt), \
            ImageWriter(tmp_path / "b.npy", W, H, passes=("depth",), camera=CAMERA) as out:
        out.write_rows(image()[:2], {"depth": passes["depth"][:2]})
        raise KeyboardInterrupt
    with pytest.raises(ValueError, match="rows"), \
            ImageWriter(tmp_path / "c.exr", W, H, passes=("depth",)) as out:
        out.write_rows(image()[:2], {"depth": passes["depth"][:2]})  # 2 rows of 5
    assert list(tmp_path.iterdir()) == []


def test_when_the_image_cannot_be_renamed_its_passes_are_removed_too(tmp_path, monkeypatch):
    replace = os.replace

    def failing_for_the_image(source, target):
        if str(target).endswith("a.png"):
            raise PermissionError(13, "Permission denied")
        replace(source, target)

    monkeypatch.setattr(os, "replace", failing_for_the_image)
    with pytest.raises(Exception, match="a.png: cannot write: Permission denied"):
        write_image(tmp_path / "a.png", image(), passes=numbered_passes(("depth", "uv")),
                    camera=CAMERA)
    assert list(tmp_path.iterdir()) == []


def test_a_pfm_or_an_unknown_pass_is_refused_by_the_writer(tmp_path):
    with pytest.raises(ValueError, match="cannot hold the passes depth"):
        ImageWriter(tmp_path / "a.pfm", W, H, passes=("depth",))
    with pytest.raises(ValueError, match="cannot hold the passes colour"):
        ImageWriter(tmp_path / "a.png", W, H, passes=("colour",))


@pytest.mark.parametrize("suffix", [".png", ".npy", ".exr"])
def test_an_output_is_complete_only_with_every_file_beside_it(tmp_path, suffix):
    path = tmp_path / f"a{suffix}"
    names = ("depth", "object")
    write_image(path, image(), passes=numbered_passes(names), camera=CAMERA)
    assert is_complete_output(path, W, H, names, camera=True)
    assert not is_complete_output(path, W, H, ("depth", "object", "uv"), camera=True)
    assert not is_complete_output(path, W + 1, H, names, camera=True)
    os.unlink(tmp_path / "a.camera.json")
    assert is_complete_output(path, W, H, names) and \
        not is_complete_output(path, W, H, names, camera=True)
    if suffix != ".exr":
        depth = pass_path(path, "depth")
        depth.write_bytes(depth.read_bytes()[:-4])  # cut short
        assert not is_complete_output(path, W, H, names)
        assert is_complete_output(path, W, H, ("object",))
        os.unlink(depth)
        assert not is_complete_output(path, W, H, names)


@pytest.fixture
def ball(tmp_path):
    path = tmp_path / "ball.json"
    data = base_scene(width=12, height=9)
    data["camera"] = {"position": [0.3, 0.2, 4], "look_at": [0, 0, 0]}
    path.write_text(json.dumps(data))
    return path


def test_the_cli_writes_passes_into_an_exr_and_beside_a_png(tmp_path, ball):
    passes = ["--passes", "object,depth , normal", "--reference", "-q"]
    assert main(["render", str(ball), "-o", str(tmp_path / "out.exr"), *passes]) == 0
    assert main(["render", str(ball), "-o", str(tmp_path / "out.png"), *passes]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "ball.json", "out.camera.json", "out.depth.npy", "out.exr", "out.normal.npy",
        "out.object.npy", "out.png"]
    channels = exr_channels(tmp_path / "out.exr")
    depth = np.load(tmp_path / "out.depth.npy")
    np.testing.assert_array_equal(channels["depth.Z"], depth)
    hit = np.isfinite(depth)
    assert 0.1 < hit.mean() < 0.9 and np.all(depth[hit] > 2.9)  # the ball, 4 units away
    objects = np.load(tmp_path / "out.object.npy")
    assert objects.dtype == np.int32 and objects.shape == (9, 12, 2)
    assert (objects[hit] == 0).all() and (objects[~hit] == -1).all()
    np.testing.assert_array_equal(channels["object.id"], objects[..., 0].view(np.uint32))
    normals = np.load(tmp_path / "out.normal.npy")
    np.testing.assert_allclose(np.linalg.norm(normals[hit], axis=-1), 1, rtol=1e-6)
    camera = json.loads((tmp_path / "out.camera.json").read_text())
    assert json.loads(OpenEXR.File(str(tmp_path / "out.exr")).header()["camera"]) == camera
    assert (camera["width"], camera["height"], camera["scene"]) == (12, 9, str(ball))


def test_skip_existing_renders_again_an_output_missing_a_pass(tmp_path, ball, capsys):
    args = ["render", str(ball), "-o", str(tmp_path / "out.png"), "--passes", "depth",
            "--reference", "--skip-existing"]
    assert main(args) == 0
    assert main(args) == 0 and "0 rendered, 1 skipped" in capsys.readouterr().err
    os.unlink(tmp_path / "out.depth.npy")
    assert main(args) == 0 and "out.png  12x9" in capsys.readouterr().out  # rendered again
    assert (tmp_path / "out.depth.npy").exists()
    args[args.index("depth")] = "depth,uv"  # a pass the earlier run did not write
    assert main(args) == 0 and "out.png  12x9" in capsys.readouterr().out
    assert (tmp_path / "out.uv.npy").exists()


@pytest.mark.parametrize("passes, output, message", [
    ("depth,colour", "out.png", "--passes: unknown pass 'colour': valid passes are depth, z, "
                                "normal, albedo, object, material, uv"),
    ("depth,depth", "out.png", "--passes: pass 'depth' is listed twice"),
    ("depth", "out.pfm", "out.pfm: .pfm holds one colour image: write the passes depth with "
                         "png, npy, exr"),
])
def test_bad_passes_are_one_line_before_anything_renders(tmp_path, ball, capsys, passes,
                                                         output, message):
    assert main(["render", str(ball), "-o", str(tmp_path / output), "--passes", passes]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ball.json"]
