"""Image files: the 8-bit formula, PFM's layout, and atomic writes."""

from __future__ import annotations

import os
import threading

import numpy as np
import pytest

from pycl_render.image import atomic_write, encode_8bit, read_pfm, write_image


def test_encode_8bit_formula():
    c = np.array([-1.0, 0.0, 0.25, 0.5, 1.0, 7.0])
    np.testing.assert_array_equal(encode_8bit(c, 1.0), np.floor(255 * np.clip(c, 0, 1) + 0.5))
    np.testing.assert_array_equal(encode_8bit(c, 2.0),
                                  np.floor(255 * np.clip(c, 0, 1) ** 0.5 + 0.5))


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


@pytest.mark.parametrize("suffix", [".png", ".npy", ".pfm"])
def test_non_finite_images_are_never_written(tmp_path, suffix):
    from pycl_render import UserError

    image = np.zeros((4, 5, 3))
    image[1, 2, 0] = np.nan
    image[3, 3, 1] = np.inf
    image[0, 0, 2] = 1e39  # finite in float64, inf in the float32 file
    with pytest.raises(UserError, match="3 of 20 pixels are NaN or infinite"):
        write_image(tmp_path / f"x{suffix}", image)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("suffix", [".png", ".npy", ".pfm"])
def test_rows_streamed_in_bands_make_the_same_file(tmp_path, suffix):
    from pycl_render.image import ImageWriter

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
    else:
        import imageio.v3 as iio

        np.testing.assert_array_equal(iio.imread(tmp_path / "bands.png"),
                                      encode_8bit(image.astype(np.float32), 2.2))


def test_streamed_writes_that_go_wrong_leave_nothing(tmp_path):
    from pycl_render import UserError
    from pycl_render.image import ImageWriter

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
    assert list(tmp_path.iterdir()) == []


@pytest.mark.skipif(not hasattr(__import__("signal"), "pthread_sigmask"), reason="POSIX only")
def test_interrupts_wait_while_a_temporary_file_is_made_or_removed(tmp_path, monkeypatch):
    # A SIGTERM landing between creating the temporary file and noting its
    # name left a 201 MB .tmp once in 25 tries: now no interrupt can land there.
    import signal

    from pycl_render import image

    held = []
    real_open, real_unlink = image.os.open, image.Path.unlink

    def note(call):
        def wrapper(*args, **kwargs):
            held.append(signal.SIGTERM in signal.pthread_sigmask(signal.SIG_BLOCK, []))
            return call(*args, **kwargs)
        return wrapper

    monkeypatch.setattr(image.os, "open", note(real_open))
    monkeypatch.setattr(image.Path, "unlink", note(real_unlink))
    with pytest.raises(RuntimeError):
        with image.atomic_file(tmp_path / "a.bin") as f:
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

    from pycl_render.image import _interrupts_held

    go = threading.Event()
    receiver = threading.Thread(
        target=lambda: go.wait() and signal.pthread_kill(threading.get_ident(), signal.SIGINT))
    receiver.start()
    done = []
    with pytest.raises(KeyboardInterrupt):
        with _interrupts_held():
            go.set()
            receiver.join()
            for _ in range(10000):  # many bytecodes, where a handler would run
                done.append(1)
            done.append("end")
    assert done[-1] == "end" and signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_an_exclusive_write_keeps_the_file_already_there(tmp_path):
    # --shared-output: a frame rendered twice (its task retried) is written once.
    from pycl_render.image import atomic_file

    path = tmp_path / "frame.png"
    with atomic_file(path, exclusive=True) as f:
        f.write(b"first")
    with atomic_file(path, exclusive=True) as f:
        f.write(b"second")
    assert path.read_bytes() == b"first" and [p.name for p in tmp_path.iterdir()] == ["frame.png"]
