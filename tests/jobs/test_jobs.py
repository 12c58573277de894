"""The job loop: scenes and overrides -> jobs (one frame each, with its
output path); running them -> per job its timings or its error."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from conftest import SCENES, base_scene

from pycl_render import UserError
from pycl_render.jobs.loop import plan_batch, run_jobs
from pycl_render.output.result import RenderResult
from pycl_render.reference.renderer import ReferenceRenderer
from pycl_render.scene.passes import pass_dtype, pass_shape


def fake_passes(scene) -> dict[str, np.ndarray]:
    """Each pass the scene asks for, numbered pixel by pixel (each value its own)."""
    height, width = scene.render.height, scene.render.width
    return {name: np.arange(np.prod(pass_shape(name, height, width)))
            .reshape(pass_shape(name, height, width)).astype(pass_dtype(name, np.float64))
            for name in scene.render.passes}


class FakeRenderer:
    """Renders a flat image of the scene's size, with numbered passes; fails
    on scenes named 'bad'."""

    kind, label = "fake", "fake device"

    def memory_estimate(self, scene, *, streamed=False):
        return ReferenceRenderer().memory_estimate(scene, streamed=streamed)

    def device_memory(self):
        return None

    def render(self, scene, *, rows=None):
        if scene.stem == "bad":
            raise UserError(f"{scene.source}: cannot render")
        image = np.full((scene.render.height, scene.render.width, 3), 0.5)
        passes = fake_passes(scene)
        if rows is not None:  # the job loop streams: two bands
            rows(image[:1], {name: values[:1] for name, values in passes.items()})
            rows(image[1:], {name: values[1:] for name, values in passes.items()})
            image, passes = None, {}
        return RenderResult(image, render_s=0.001, passes=passes)


@pytest.fixture
def scenes(tmp_path):
    paths = []
    for name in ("a", "bad", "c"):
        path = tmp_path / f"{name}.json"
        path.write_text(json.dumps(base_scene()))
        paths.append(path)
    return paths


def test_plan_one_scene_many_scenes_and_frames(tmp_path, scenes):
    (job,) = plan_batch(scenes[:1], tmp_path / "out.npy", {"width": 8}).jobs
    assert job.output == tmp_path / "out.npy" and job.frame == 1 and job.load_s > 0
    assert job.static_scene().render.width == 8
    jobs = plan_batch(scenes, tmp_path / "renders").jobs
    assert [j.output.name for j in jobs] == ["a.png", "bad.png", "c.png"]
    assert not (tmp_path / "renders").exists()  # made by run_jobs, once a renderer exists
    frames = plan_batch([SCENES / "animated.toml"], tmp_path / "clip.npy").jobs
    assert [j.output.name for j in frames] == [f"clip_{f:04d}.npy" for f in range(1, 13)]
    assert frames[0].load_s > 0 and all(j.load_s == 0 for j in frames[1:])
    assert frames[0].scene is frames[-1].scene  # loaded once for all its frames
    with pytest.raises(UserError, match="unsupported output format"):
        plan_batch(scenes[:1], tmp_path / "out.jpg")


def test_run_stops_at_the_first_failure_unless_asked(tmp_path, scenes):
    seen = []
    jobs = plan_batch(scenes, tmp_path / "out").jobs
    results = run_jobs(jobs, FakeRenderer,
                       progress=lambda done, total, r: seen.append((done, total)))
    assert [r.ok for r in results] == [True, False] and seen == [(1, 3), (2, 3)]
    assert "cannot render" in str(results[1].error) and results[1].timings is None
    # the failed job left nothing, not even its camera metadata
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["a.camera.json", "a.png"]
    results = run_jobs(jobs, FakeRenderer, keep_going=True)
    assert [r.ok for r in results] == [True, False, True]
    timings = results[2].timings
    assert timings["renderer"] == "fake" and timings["device"] == "fake device"
    assert set(timings) == {"scene", "renderer", "device", "load_s", "build_s", "render_s",
                            "write_s"}


def test_a_renderer_that_cannot_be_made_fails_the_run(tmp_path, scenes):
    def broken():
        raise UserError("no device")

    with pytest.raises(UserError, match="no device"):
        run_jobs(plan_batch(scenes[:1], tmp_path / "x.png").jobs, broken)
    assert run_jobs([], broken) == []


def test_reference_jobs(tmp_path, scenes):
    jobs = plan_batch(scenes[:1], tmp_path / "ref.npy", {"width": 8, "height": 6}).jobs
    (result,) = run_jobs(jobs, ReferenceRenderer)
    assert result.ok and result.timings["renderer"] == "reference"
    image = np.load(tmp_path / "ref.npy")
    assert image.shape == (6, 8, 3) and image.max() > 0


def test_opencl_jobs_keep_their_timeline_as_plain_data(tmp_path, scenes, renderer):
    (result,) = run_jobs(plan_batch(scenes[:1], tmp_path / "k.npy", {"width": 8, "height": 6}).jobs,
                         lambda: renderer)
    assert result.ok and result.timings["renderer"] == "opencl"
    kernels = [op for op in result.timeline if op.kind == "kernel"]
    assert [op.name for op in kernels] == ["pr_trace_primary", "pr_shade"]
    assert all(op.event is None for op in result.timeline)


def test_no_file_is_planned_twice(tmp_path):
    # A scene named like another's animation frame, and --timings on an
    # image: refused before anything is written, the folder not even made.
    anim = tmp_path / "anim.toml"
    anim.write_text((SCENES / "animated.toml").read_text())
    other = tmp_path / "anim_0001.json"
    other.write_text(json.dumps(base_scene()))
    with pytest.raises(UserError, match=r"anim_0001\.png: written twice, by .*anim\.toml frame 1 "
                                        r"and by .*anim_0001\.json"):
        plan_batch([anim, other], tmp_path / "out")
    assert not (tmp_path / "out").exists()
    (tmp_path / "b").mkdir()
    twin = tmp_path / "b" / "anim_0001.json"
    twin.write_text(other.read_text())
    with pytest.raises(UserError, match=r"anim_0001\.png: written twice"):
        plan_batch([other, twin], tmp_path / "out")
    image = tmp_path / "same.png"
    with pytest.raises(UserError, match="same.png: written twice, by --timings"):
        plan_batch([other], image, reserved={image: "--timings"})


@pytest.mark.parametrize("output, message", [
    ("", "-o: needs a file or directory name"), (".png", "-o needs a name before the extension"),
    ("-", "-o -: images are not written to stdout"),
    ("/dev/null", "not a regular file or a directory .*use pycl-render bench"),
    ("a.json", "an existing file without an image extension: -o names an image file"),
    ("a.json/x", "a.json is not a directory"),
    ("/dev/stdout", "a link to a process's open file"), ("/dev/fd/1", "a process's open file"),
    ("y" * 300, "the folder name 'yyy.* is longer than this file system allows"),
    ("y" * 300 + ".png", "the file name is longer than this file system allows \\(304 bytes"),
])
def test_output_names_that_mean_nothing(tmp_path, scenes, output, message, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(UserError, match=message):
        plan_batch(scenes[:1], output)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json", "bad.json", "c.json"]


def test_write_failures_are_output_errors_and_leave_nothing(tmp_path, scenes, monkeypatch):
    import errno

    from pycl_render.errors import OutputError
    from pycl_render.output import atomic

    class FullDisk:
        """A file on a disk that fills up after 100 bytes."""

        def __init__(self, f):
            self.f, self.room = f, 100

        def write(self, data):
            if len(data) > self.room:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            self.room -= len(data)
            return self.f.write(data)

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.f.close()

    fdopen = os.fdopen
    monkeypatch.setattr(atomic.os, "fdopen", lambda fd, mode: FullDisk(fdopen(fd, mode)))
    (result,) = run_jobs(plan_batch(scenes[:1], tmp_path / "x.npy").jobs, FakeRenderer)
    assert isinstance(result.error, OutputError)
    assert str(result.error) == f"{tmp_path / 'x.npy'}: cannot write: No space left on device"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json", "bad.json", "c.json"]
    (result,) = run_jobs(plan_batch(scenes[:1], "/proc/x.png").jobs, FakeRenderer)
    assert isinstance(result.error, OutputError)
    assert "/proc/x.png: cannot write" in str(result.error)


def test_a_trailing_slash_means_a_directory(tmp_path, scenes):
    jobs = plan_batch(scenes[:1], f"{tmp_path / 'new.png'}/").jobs
    assert [job.output for job in jobs] == [tmp_path / "new.png" / "a.png"]
    (tmp_path / "file.png").write_text("")
    with pytest.raises(UserError, match="file.png: an existing file without an image extension"):
        plan_batch(scenes[:1], f"{tmp_path / 'file.png'}/")


def test_something_not_a_file_at_an_output_path_is_refused_before_rendering(tmp_path, scenes):
    (tmp_path / "out" / "a.png").mkdir(parents=True)
    with pytest.raises(UserError, match="a.png: exists and is not a regular file"):
        plan_batch(scenes[:1], tmp_path / "out")


def test_skip_existing_renders_again_what_is_not_a_whole_image(tmp_path, scenes):
    jobs = plan_batch([scenes[0], scenes[2]], tmp_path / "out").jobs
    first = run_jobs(jobs, FakeRenderer)
    assert all(r.ok and not r.skipped for r in first)
    (tmp_path / "out" / "c.png").write_bytes(b"\x89PNG\r\n\x1a\n")  # a stub: the header only
    again = run_jobs(jobs, FakeRenderer, skip_existing=True)
    assert [(r.job.output.name, r.skipped) for r in again] == [("a.png", True), ("c.png", False)]
    (tmp_path / "out" / "a.png").write_bytes(b"")
    # a whole image, of the wrong size
    resized = plan_batch([scenes[2]], tmp_path / "out", {"width": 8}).jobs
    assert [r.skipped for r in run_jobs(resized, FakeRenderer, skip_existing=True)] == [False]
    # a.png empty, c.png 8 pixels wide: both again, and then both are there
    assert [r.skipped for r in run_jobs(jobs, FakeRenderer, skip_existing=True)] == [False, False]
    assert [r.skipped for r in run_jobs(jobs, FakeRenderer, skip_existing=True)] == [True, True]


def test_bands_are_reported_as_they_are_written(tmp_path, scenes):
    jobs = plan_batch([scenes[0], scenes[2]], tmp_path / "out").jobs
    seen = []
    run_jobs(jobs, FakeRenderer, bands=lambda job, pixels: seen.append((job.output.name, pixels)))
    # FakeRenderer writes each 32x24 image as a band of 1 row and one of 23
    assert seen == [("a.png", 0), ("a.png", 32), ("a.png", 32 * 23),
                    ("c.png", 0), ("c.png", 32), ("c.png", 32 * 23)]


def test_an_output_through_a_symlink_replaces_the_file_it_names(tmp_path, scenes):
    (tmp_path / "link.png").symlink_to("real.png")
    (job,) = plan_batch(scenes[:1], tmp_path / "link.png").jobs
    assert job.output == tmp_path / "real.png"
    run_jobs([job], FakeRenderer)
    assert (tmp_path / "link.png").is_symlink() and (tmp_path / "real.png").stat().st_size > 0


def test_passes_and_the_camera_are_written_with_each_frame(tmp_path):
    jobs = plan_batch([SCENES / "animated.toml"], tmp_path / "clip.npy",
                     {"width": 6, "height": 4, "passes": ("material", "depth")}).jobs[:2]
    assert all(r.ok for r in run_jobs(jobs, FakeRenderer))
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        f"clip_{f:04d}{end}" for f in (1, 2)
        for end in (".npy", ".camera.json", ".depth.npy", ".material.npy"))
    expected = fake_passes(jobs[0].static_scene())
    np.testing.assert_array_equal(np.load(tmp_path / "clip_0001.depth.npy"),
                                  expected["depth"].astype(np.float32))
    np.testing.assert_array_equal(np.load(tmp_path / "clip_0002.material.npy"),
                                  expected["material"])
    cameras = [json.loads((tmp_path / f"clip_{f:04d}.camera.json").read_text()) for f in (1, 2)]
    assert [c["frame"] for c in cameras] == [1, 2]
    assert cameras[0]["world_from_camera"] != cameras[1]["world_from_camera"]  # it orbits


def test_a_file_beside_an_image_that_is_another_output_is_refused(tmp_path):
    for stem in ("x", "x.depth"):
        (tmp_path / f"{stem}.json").write_text(json.dumps(base_scene()))
    scenes = [tmp_path / "x.json", tmp_path / "x.depth.json"]
    with pytest.raises(UserError, match=r"x.depth.npy: written twice, by .*x.depth.npy and "
                                        r"beside .*x.npy"):
        plan_batch(scenes, tmp_path / "out", {"passes": ("depth",)}, fmt=".npy")
    assert len(plan_batch(scenes, tmp_path / "out", fmt=".npy").jobs) == 2  # no pass: no clash
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "x.camera.json").mkdir()
    with pytest.raises(UserError, match="x.camera.json: exists and is not a regular file"):
        plan_batch(scenes[:1], tmp_path / "out", fmt=".npy")
