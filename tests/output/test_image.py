"""Image files: the 8-bit formulas (sRGB by default), PFM's and EXR's
layouts, PNG bytes whatever the bands, complete-file checks, and atomic
writes."""

from __future__ import annotations

import itertools
import json
import os
import struct
import threading

import imageio.v3 as iio
import numpy as np
import OpenEXR
import pytest
from conftest import read_pfm

from pycl_render import SceneError, UserError, scene_from_dict
from pycl_render.cli import main
from pycl_render.meshes.textures import SRGB_TO_LINEAR
from pycl_render.output.atomic import atomic_write
from pycl_render.output.complete import is_complete_image
from pycl_render.output.encode import encode_8bit
from pycl_render.output.png import IDAT_BYTES
from pycl_render.output.writer import ImageWriter, write_image


def test_encode_8bit_formula():
    c = np.array([-1.0, 0.0, 0.25, 0.5, 1.0, 7.0])
    np.testing.assert_array_equal(encode_8bit(c, 1.0), np.floor(255 * np.clip(c, 0, 1) + 0.5))
    np.testing.assert_array_equal(encode_8bit(c, 2.0),
                                  np.floor(255 * np.clip(c, 0, 1) ** 0.5 + 0.5))
    # IEC 61966-2-1: the linear toe below 0.0031308, the 1/2.4 power above
    srgb = [0, 0, 1.055 * 0.25 ** (1 / 2.4) - 0.055, 1.055 * 0.5 ** (1 / 2.4) - 0.055, 1, 1]
    np.testing.assert_array_equal(encode_8bit(c, "srgb"), np.floor(255 * np.array(srgb) + 0.5))
    assert encode_8bit(np.array([0.002]))[0] == np.floor(255 * 12.92 * 0.002 + 0.5)  # default


@pytest.mark.parametrize("gamma", ["srgb", 2.2, 1.0, 0.4])
def test_float32_images_are_encoded_as_the_float64_formula(gamma):
    # float32 bands are looked up (_StepTable), not computed: the same bytes
    # where it matters most, on each side of every step, and anywhere else.
    from pycl_render.output.encode import _StepTable

    table = _StepTable.of(gamma)
    assert (table is None) == (gamma == 0.4)  # two steps in a group: the formula serves
    steps = table.step[table.step != 0xFFFFFFFF] if table else np.array([], np.uint32)
    bits = np.concatenate([steps, steps - 1, np.arange(0, 0x3F80 + 1, dtype=np.uint32) << 16])
    values = np.concatenate([bits.view(np.float32), [-0.0, -1e-30, -2.0, 1.0, 1.0000001, 7.0,
                                                     np.inf, -np.inf],
                             np.random.default_rng(1).uniform(-0.1, 1.1, 100000)])
    values = values.astype(np.float32)
    np.testing.assert_array_equal(encode_8bit(values, gamma),
                                  encode_8bit(values.astype(np.float64), gamma))


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_srgb_encoding_inverts_the_texture_decoding(dtype):
    # A texel decoded to linear light and written to a PNG is the byte it was.
    np.testing.assert_array_equal(encode_8bit(SRGB_TO_LINEAR.astype(dtype)), np.arange(256))


def test_render_gamma_is_srgb_by_default_or_a_number():
    def gamma_of(**render):
        data = {"render": render, "camera": {"position": [0, 0, 5], "look_at": [0, 0, 0]}}
        return scene_from_dict(data).render.gamma

    assert gamma_of() == "srgb" and gamma_of(gamma="srgb") == "srgb" and gamma_of(gamma=2.2) == 2.2
    for value, message in [("sRGB", 'must be "srgb" or a number > 0, got the string \'sRGB\''),
                           (True, 'must be "srgb" or a number > 0, got a boolean'),
                           (-1, "must be > 0, got -1")]:
        with pytest.raises(SceneError, match=f"render.gamma: {message}"):
            gamma_of(gamma=value)


def _png_chunks(data: bytes) -> list[tuple[bytes, bytes]]:
    chunks, at = [], 8
    while at < len(data):
        (length,), kind = struct.unpack(">I", data[at:at + 4]), data[at + 4:at + 8]
        chunks.append((kind, data[at + 8:at + 8 + length]))
        at += 12 + length
    return chunks


def test_png_is_srgb_unless_gamma_says_otherwise(tmp_path):
    image = np.random.default_rng(5).uniform(0, 1, (6, 7, 3))
    write_image(tmp_path / "default.png", image)
    write_image(tmp_path / "linear.png", image, 1.0)
    np.testing.assert_array_equal(iio.imread(tmp_path / "default.png"),
                                  encode_8bit(image.astype(np.float32), "srgb"))
    np.testing.assert_array_equal(iio.imread(tmp_path / "linear.png"),
                                  encode_8bit(image.astype(np.float32), 1.0))
    kinds = [kind for kind, _ in _png_chunks((tmp_path / "default.png").read_bytes())]
    assert kinds[:2] == [b"IHDR", b"sRGB"]  # the sRGB chunk says how to show it
    assert b"sRGB" not in [kind for kind, _ in _png_chunks((tmp_path / "linear.png").read_bytes())]


def test_a_textured_quad_comes_out_in_its_texture_colours(tmp_path):
    # A quad lit by ambient light alone (ka*T*Ia = T) filling the view, one
    # image pixel to each half texel: its PNG pixels are the texture's bytes.
    blocks = np.array([[[200, 30, 30], [30, 200, 30]], [[30, 30, 200], [128, 64, 32]]], np.uint8)
    texture = np.repeat(np.repeat(blocks, 8, axis=0), 8, axis=1)  # 16x16 texels
    iio.imwrite(tmp_path / "blocks.png", texture)
    (tmp_path / "quad.mtl").write_text("newmtl flat\nKd 0 0 0\nKa 1 1 1\nmap_Kd blocks.png\n")
    (tmp_path / "quad.obj").write_text(
        "mtllib quad.mtl\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\n"
        "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nusemtl flat\nf 1/1 2/2 3/3 4/4\n")
    (tmp_path / "quad.json").write_text(json.dumps({
        "render": {"width": 32, "height": 32},
        "camera": {"position": [0, 0, 1], "look_at": [0, 0, 0], "fov": 90},
        "ambient": {"intensity": [1, 1, 1]},
        "objects": [{"type": "mesh", "file": "quad.obj"}]}))
    assert main(["render", str(tmp_path / "quad.json"), "-o", str(tmp_path / "out.png"),
                 "--reference", "-q"]) == 0
    png = iio.imread(tmp_path / "out.png").astype(int)
    expected = np.repeat(np.repeat(texture, 2, axis=0), 2, axis=1).astype(int)
    # away from the blocks' edges, where bilinear filtering blends two colours
    inside = np.r_[2:14, 18:30]
    assert np.abs(png[np.ix_(inside, inside)] - expected[np.ix_(inside, inside)]).max() <= 1


def test_png_bytes_do_not_depend_on_how_the_rows_come(tmp_path):
    # A Dask run writes whole images in chunks of 64 rows, a local render in
    # its bands: the files must be the same bytes (checksums), IDAT split too.
    image = np.random.default_rng(9).uniform(0, 1, (160, 150, 3))  # ~70 KB deflated: 2+ IDATs
    splits = {"one": [0, 160], "rows": list(range(161)), "bands": [0, 7, 64, 65, 100, 160]}
    files = {}
    for name, edges in splits.items():
        with ImageWriter(tmp_path / f"{name}.png", 150, 160) as out:
            for start, stop in itertools.pairwise(edges):
                out.write_rows(image[start:stop])
        files[name] = (tmp_path / f"{name}.png").read_bytes()
    assert files["one"] == files["rows"] == files["bands"]
    idats = [data for kind, data in _png_chunks(files["one"]) if kind == b"IDAT"]
    assert len(idats) > 1 and all(len(data) == IDAT_BYTES for data in idats[:-1])
    np.testing.assert_array_equal(iio.imread(tmp_path / "rows.png"),
                                  encode_8bit(image.astype(np.float32)))


def test_pfm_is_bottom_to_top_little_endian(tmp_path):
    image = np.zeros((2, 3, 3), np.float32)
    image[0, 0] = [1, 2, 3]  # top-left
    write_image(tmp_path / "a.pfm", image)
    data = (tmp_path / "a.pfm").read_bytes()
    assert data.startswith(b"PF\n3 2\n-1.0\n")
    pixels = np.frombuffer(data[len(b"PF\n3 2\n-1.0\n"):], "<f4").reshape(2, 3, 3)
    assert pixels[1, 0].tolist() == [1, 2, 3]  # last row in the file
    np.testing.assert_array_equal(read_pfm(tmp_path / "a.pfm"), image)


@pytest.mark.parametrize("data, message", [
    (b"P6\n1 1\n255\n", "not a colour PFM"), (b"PF\n1\n-1.0\n", "bad PFM header"),
    (b"PF\n0 4\n-1.0\n", "bad PFM header"), (b"PF\n2 2\n-1.0\n" + bytes(12), "too short"),
    (b"PF", "not a colour PFM"),
])
def test_read_pfm_rejects_other_files(tmp_path, data, message):
    (tmp_path / "x.pfm").write_bytes(data)
    with pytest.raises(ValueError, match=message):
        read_pfm(tmp_path / "x.pfm")


def test_atomic_write_gives_the_usual_mode_and_leaves_nothing_on_failure(tmp_path):
    umask = os.umask(0o022)
    try:
        atomic_write(tmp_path / "a.bin", lambda f: f.write(b"1"))
        assert (tmp_path / "a.bin").stat().st_mode & 0o777 == 0o644
        def fail(f):
            f.write(b"partial")
            raise RuntimeError("disk full")

        with pytest.raises(RuntimeError):
            atomic_write(tmp_path / "b.bin", fail)
        assert sorted(p.name for p in tmp_path.iterdir()) == ["a.bin"]
    finally:
        os.umask(umask)


def test_atomic_writes_from_threads(tmp_path):
    # No thread changes the process's umask: every file gets the same mode.
    def write(k):
        atomic_write(tmp_path / f"{k}.bin", lambda f: f.write(bytes([k])))

    threads = [threading.Thread(target=write, args=(k,)) for k in range(16)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    modes = {(tmp_path / f"{k}.bin").stat().st_mode & 0o777 for k in range(16)}
    assert len(modes) == 1 and len(list(tmp_path.iterdir())) == 16


@pytest.mark.parametrize("suffix", [".png", ".npy", ".pfm", ".exr"])
def test_non_finite_images_are_never_written(tmp_path, suffix):
    image = np.zeros((4, 5, 3))
    image[1, 2, 0] = np.nan
    image[3, 3, 1] = np.inf
    image[0, 0, 2] = 1e39  # finite in float64, inf in the float32 file
    with pytest.raises(UserError, match="3 of 20 pixels are NaN or infinite"):
        write_image(tmp_path / f"x{suffix}", image)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("suffix", [".png", ".npy", ".pfm", ".exr"])
def test_rows_streamed_in_bands_make_the_same_file(tmp_path, suffix):
    rng = np.random.default_rng(3)
    image = rng.uniform(-0.2, 1.5, (37, 11, 3))
    write_image(tmp_path / f"whole{suffix}", image, 2.2)
    with ImageWriter(tmp_path / f"bands{suffix}", 11, 37, 2.2) as out:
        for start, stop in [(0, 1), (1, 16), (16, 30), (30, 37)]:
            out.write_rows(image[start:stop])
    assert (tmp_path / f"whole{suffix}").read_bytes() == (tmp_path / f"bands{suffix}").read_bytes()
    if suffix == ".npy":
        np.testing.assert_array_equal(np.load(tmp_path / "bands.npy"), image.astype(np.float32))
    elif suffix == ".pfm":
        np.testing.assert_array_equal(read_pfm(tmp_path / "bands.pfm"), image.astype(np.float32))
    elif suffix == ".exr":
        np.testing.assert_array_equal(_exr_pixels(tmp_path / "bands.exr"), image.astype(np.float32))
    else:
        np.testing.assert_array_equal(iio.imread(tmp_path / "bands.png"),
                                      encode_8bit(image.astype(np.float32), 2.2))


def test_streamed_writes_that_go_wrong_leave_nothing(tmp_path):
    rows = np.zeros((2, 4, 3))
    with pytest.raises(ValueError, match="do not continue"), \
            ImageWriter(tmp_path / "a.png", 5, 4) as out:
        out.write_rows(rows)  # 4 pixels wide, not 5
    with pytest.raises(ValueError, match="2 of 4 rows"), \
            ImageWriter(tmp_path / "b.png", 4, 4) as out:
        out.write_rows(rows)
    late = np.zeros((2, 4, 3))
    late[1, 3, 2] = np.nan
    with pytest.raises(UserError, match="1 of 16 pixels"), \
            ImageWriter(tmp_path / "c.npy", 4, 4) as out:
        out.write_rows(rows)
        out.write_rows(late)  # the first band was written already: the file still never appears
    with pytest.raises(KeyboardInterrupt), ImageWriter(tmp_path / "d.pfm", 4, 4) as out:
        out.write_rows(rows)
        raise KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt), ImageWriter(tmp_path / "e.exr", 4, 4) as out:
        out.write_rows(rows)
        raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


def _exr_pixels(path, dtype=np.float32) -> np.ndarray:
    """The R, G, B channels of an EXR file, as OpenEXR reads them, checked
    to be the only ones and of `dtype`."""
    channels = OpenEXR.File(str(path), separate_channels=True).channels()
    assert sorted(channels) == ["B", "G", "R"]
    assert all(channels[c].pixels.dtype == dtype for c in "RGB")
    return np.stack([channels[c].pixels for c in "RGB"], axis=-1)


def test_exr_holds_the_linear_image_in_float32_or_half(tmp_path):
    image = np.random.default_rng(4).uniform(-0.5, 300.0, (21, 13, 3))  # unclamped, signed
    image[0, 0] = [1e-7, 3.0e4, 0.1]
    write_image(tmp_path / "full.exr", image)
    write_image(tmp_path / "half.exr", image, half=True)
    np.testing.assert_array_equal(_exr_pixels(tmp_path / "full.exr"), image.astype(np.float32))
    np.testing.assert_array_equal(_exr_pixels(tmp_path / "half.exr", np.float16),
                                  image.astype(np.float16))
    header = OpenEXR.File(str(tmp_path / "full.exr"), header_only=True).header()
    assert [list(corner) for corner in header["dataWindow"]] == [[0, 0], [12, 20]]


def test_half_floats_past_their_range_are_refused(tmp_path):
    image = np.zeros((2, 2, 3))
    image[1, 1, 0] = 70000.0  # float32 holds it, half does not
    write_image(tmp_path / "full.exr", image)
    with pytest.raises(UserError, match="1 of 4 pixels .* beyond 65504.*--exr-half"):
        write_image(tmp_path / "half.exr", image, half=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["full.exr"]


def test_exr_rows_go_to_the_file_as_they_come(tmp_path):
    # Memory stays one band: by the time half the rows are given, the
    # temporary file holds most of their bytes (OpenXR's OutputFile writes
    # each 16-row block as it fills); noise, so ZIP cannot shrink it much.
    width, height = 256, 512
    band = np.random.default_rng(2).uniform(0, 1, (64, width, 3))
    with ImageWriter(tmp_path / "big.exr", width, height) as out:
        for _ in range(height // 64 // 2):
            out.write_rows(band)
        (temporary,) = tmp_path.glob(".big.exr.*.tmp")
        assert temporary.stat().st_size > 0.5 * (height // 2) * width * 12
        for _ in range(height // 64 // 2):
            out.write_rows(band)
    np.testing.assert_array_equal(_exr_pixels(tmp_path / "big.exr"),
                                  np.tile(band, (height // 64, 1, 1)).astype(np.float32))


def test_exr_without_the_streaming_writer_writes_the_whole_image(tmp_path, monkeypatch):
    # OutputFile is deprecated in openexr 3.x: without it OpenEXR.File writes
    # the image (gathered whole) at the end, with the same channels.
    monkeypatch.delattr(OpenEXR, "OutputFile")
    image = np.random.default_rng(6).uniform(0, 5, (19, 8, 3))
    write_image(tmp_path / "full.exr", image)
    write_image(tmp_path / "half.exr", image, half=True)
    np.testing.assert_array_equal(_exr_pixels(tmp_path / "full.exr"), image.astype(np.float32))
    np.testing.assert_array_equal(_exr_pixels(tmp_path / "half.exr", np.float16),
                                  image.astype(np.float16))


def test_exr_without_openexr_is_one_line_before_anything_renders(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(__import__("sys").modules, "OpenEXR", None)  # import fails
    scene = tmp_path / "s.json"
    scene.write_text(json.dumps({"render": {"width": 4, "height": 3},
                                 "camera": {"position": [0, 0, 5], "look_at": [0, 0, 0]}}))
    out = tmp_path / "renders"  # made only once a run starts
    assert main(["render", str(scene), "-o", str(out), "--format", "exr", "--reference"]) == 2
    err = capsys.readouterr().err
    assert err == (f"pycl-render: {out / 's.exr'}: EXR output needs OpenEXR's bindings: "
                   "pip install 'pycl-render[exr]'\n")
    assert not out.exists()
    assert main(["render", str(scene), "-o", str(tmp_path / "s.png"), "--exr-half",
                 "--reference"]) == 2
    assert "--exr-half: applies to .exr outputs only" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.json"]


def test_exr_half_through_the_command_line(tmp_path):
    scene = tmp_path / "s.json"
    scene.write_text(json.dumps({"render": {"width": 5, "height": 4},
                                 "camera": {"position": [0, 0, 5], "look_at": [0, 0, 0]},
                                 "materials": {"m": {}},
                                 "lights": [{"type": "point", "position": [0, 0, 5]}],
                                 "objects": [{"type": "sphere", "center": [0, 0, 0], "radius": 2,
                                              "material": "m"}]}))
    for name, flags in [("s.npy", []), ("s.exr", []), ("h.exr", ["--exr-half"])]:
        assert main(["render", str(scene), "-o", str(tmp_path / name), "--reference", "-q",
                     *flags]) == 0
    linear = np.load(tmp_path / "s.npy")
    assert linear.max() > 0.5
    np.testing.assert_array_equal(_exr_pixels(tmp_path / "s.exr"), linear)
    np.testing.assert_array_equal(_exr_pixels(tmp_path / "h.exr", np.float16),
                                  linear.astype(np.float16))


@pytest.mark.parametrize("suffix", [".png", ".npy", ".pfm", ".exr"])
def test_a_complete_image_is_told_from_stubs(tmp_path, suffix):
    path = tmp_path / f"a{suffix}"
    write_image(path, np.random.default_rng(8).uniform(0, 1, (40, 30, 3)))
    assert is_complete_image(path, 30, 40)
    assert not is_complete_image(path, 40, 30) and not is_complete_image(path, 30, 41)
    data = path.read_bytes()
    stubs = {"empty": b"", "junk": b"not an image at all, just some bytes" * 3}
    if suffix != ".exr":  # OpenEXR reads the header alone: a cut tail is not seen there
        stubs["cut"] = data[:len(data) // 2]
        stubs["header"] = data[:40]
    for name, stub in stubs.items():
        (tmp_path / f"{name}{suffix}").write_bytes(stub)
        assert not is_complete_image(tmp_path / f"{name}{suffix}", 30, 40), name
    (tmp_path / f"dir{suffix}").mkdir()
    assert not is_complete_image(tmp_path / f"dir{suffix}", 30, 40)
    assert not is_complete_image(tmp_path / f"missing{suffix}", 30, 40)
    os.symlink(path, tmp_path / f"link{suffix}")  # a link to a whole image is one
    assert is_complete_image(tmp_path / f"link{suffix}", 30, 40)


@pytest.mark.skipif(not hasattr(__import__("signal"), "pthread_sigmask"), reason="POSIX only")
def test_interrupts_wait_while_a_temporary_file_is_made_or_removed(tmp_path, monkeypatch):
    # A SIGTERM landing between creating the temporary file and noting its
    # name left a 201 MB .tmp once in 25 tries: now no interrupt can land there.
    import signal

    from pycl_render.output import atomic

    held = []
    real_open, real_unlink = atomic.os.open, atomic.Path.unlink

    def note(call):
        def wrapper(*args, **kwargs):
            held.append(signal.SIGTERM in signal.pthread_sigmask(signal.SIG_BLOCK, []))
            return call(*args, **kwargs)
        return wrapper

    monkeypatch.setattr(atomic.os, "open", note(real_open))
    monkeypatch.setattr(atomic.Path, "unlink", note(real_unlink))
    with pytest.raises(RuntimeError):
        with atomic.atomic_file(tmp_path / "a.bin") as f:
            f.write(b"partial")
            raise RuntimeError
    assert held == [True, True] and list(tmp_path.iterdir()) == []
    assert signal.SIGTERM not in signal.pthread_sigmask(signal.SIG_BLOCK, [])  # restored


@pytest.mark.skipif(not hasattr(__import__("signal"), "pthread_kill"), reason="POSIX only")
def test_an_interrupt_inside_a_held_block_acts_as_it_ends():
    # A Ctrl-C that arrives just before the temporary file is made used to
    # raise inside the block, between the OS call and the bookkeeping that
    # removes the file (seen 1 run in 5 by test_batch's Ctrl-C test). It is
    # received by another thread, as a process's signal may be while the
    # main thread blocks it: a thread started before the block (so not
    # blocking it) signals itself, and has run the C-level handler by the
    # time it is joined. (os.kill left it to the kernel which thread took
    # it and when, and the test failed when that came after the block.)
    import signal
    import threading

    from pycl_render.output.atomic import interrupts_held

    go = threading.Event()
    receiver = threading.Thread(
        target=lambda: go.wait() and signal.pthread_kill(threading.get_ident(), signal.SIGINT))
    receiver.start()
    done = []
    with pytest.raises(KeyboardInterrupt):
        with interrupts_held():
            go.set()
            receiver.join()
            for _ in range(10000):  # many bytecodes, where a handler would run
                done.append(1)
            done.append("end")
    assert done[-1] == "end" and signal.getsignal(signal.SIGINT) is signal.default_int_handler
