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
