"""The job loop every front end runs (the CLI, a batch, a cluster worker):
scene files and overrides become a list of jobs, one frame of one scene with
its output path each; running them gives, per job, its timings or its error.
"""

from __future__ import annotations

import dataclasses
import functools
import os
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from ..errors import OutputError, SceneError, UserError
from ..files import ReadPolicy
from ..kernel import memory
from ..kernel.memory import DeviceMemory, MemoryEstimate
from ..output.atomic import name_too_long, remove_stale_temporaries
from ..output.camera import camera_json
from ..output.complete import is_complete_output
from ..output.formats import DEFAULT_SUFFIX, HALF_SUFFIXES, PASS_SUFFIXES, SUFFIXES, require_format
from ..output.result import RenderResult
from ..output.sidecars import sidecar_paths
from ..output.writer import ImageWriter
from ..resources import available_host_bytes
from ..scene.extent import check_extent
from ..scene.load import load_with_overrides
from ..scene.model import Scene
from ..text import display, quoted
from .batch import FrameRanges


class FrameRenderer(Protocol):
    """What the job loop asks of a renderer: the OpenCL Renderer and the
    NumPy ReferenceRenderer both are one."""

    kind: str   # "opencl" or "reference", for --timings
    label: str  # the device, for messages

    def render(self, scene: Scene, *, rows: Callable[[np.ndarray, dict[str, np.ndarray]], None]
               | None = None) -> RenderResult:
        """The static scene's image, or with `rows` its bands as they are made."""

    def memory_estimate(self, scene: Scene, *, streamed: bool = False) -> MemoryEstimate:
        """What rendering `scene` will hold, host and device."""

    def device_memory(self) -> DeviceMemory | None:
        """The device's memory (None: the host's only)."""


@dataclass(frozen=True)
class Job:
    scene: Scene       # the file's scene with the overrides applied (all its frames)
    frame: int         # 1-based; 1 for a static scene
    output: Path
    load_s: float = 0.0  # seconds loading the file: on its first frame's job, 0 on the others
    exr_half: bool = False  # an .exr output's channels in half floats (--exr-half)

    def static_scene(self) -> Scene:
        return self.scene.at_frame(self.frame)


@dataclass
class JobResult:
    job: Job
    timings: dict[str, Any] | None = None  # the --timings entry (see timings_entry)
    error: Exception | None = None         # why the job failed; then timings is None
    timeline: tuple = ()                   # the render's device operations (operations.Operation)
    skipped: bool = False                  # its output was already there (skip_existing)

    @property
    def ok(self) -> bool:
        return self.error is None


@dataclass(frozen=True)
class Broken:
    """A scene of a batch that does not load or validate, and why (one
    that would not fit in memory fails as its jobs' results: run_jobs)."""
    source: str
    error: Exception


@dataclass
class Plan:
    jobs: list[Job]      # one per frame to render, in order
    broken: list[Broken]  # the scenes left out (only when not strict)


def frame_suffix(frame: int, frames: int) -> str:
    return f"_{frame:0{max(4, len(str(frames)))}d}"


def load_scenes(paths: Iterable[str | Path], changes: dict | None = None,
                warn: Callable[[str], None] | None = None,
                policy: ReadPolicy | None = None) -> list[tuple[Scene, float]]:
    """Every scene loaded and checked, with the render overrides `changes`
    applied, and the seconds each took to load; `warn` gets each warning;
    `policy` says which files the scenes may read (see files.py)."""
    loaded = []
    for path in paths:
        start = time.perf_counter()
        scene = load_with_overrides(path, changes, policy)
        check_extent(scene)  # with the precision it will render in
        loaded.append((scene, time.perf_counter() - start))
        for warning in scene.warnings:
            if warn is not None:
                warn(warning)
    return loaded


def output_paths(scenes: list[Scene], output: str | Path,
                 reserved: dict[Path, str] | None = None, fmt: str | None = None,
                 frames: FrameRanges | None = None,
                 inputs: int | None = None) -> list[list[tuple[int, Path]]]:
    """Per scene, the (frame, file) pairs to write; checks the output path
    (run_jobs creates a missing output directory, once the renderer is made).

    An `output` with an image extension is one file (its suffix the format),
    so it takes one scene (`inputs`: how many were given, default
    len(scenes)); an animation then writes `<stem>_0001<suffix>` ... beside
    it. Any other `output`, or one ending in a slash, is a directory
    receiving `<stem><fmt>` (default .png). `frames` keeps only those frames
    of an animation. No file may be planned twice, nor be one of `reserved`
    (other outputs: path -> what writes it), nor be anything but a regular
    file where it exists, nor have a name the file system refuses.
    """
    inputs = len(scenes) if inputs is None else inputs
    as_folder = str(output).endswith(("/", os.sep))  # Path() drops the slash that says so
    output = Path(output)
    suffix = output.suffix.lower()
    why = name_too_long(output, folder=as_folder or suffix not in SUFFIXES)
    if why:
        raise UserError(f"{display(str(output), 80)}: {why}")
    if output.name.lower() in SUFFIXES and not as_folder:  # '.png' would become a folder
        raise UserError(f"{output}: -o needs a name before the extension (e.g. image{output.name})")
    if suffix in SUFFIXES and not as_folder:  # an image extension means one file
        if inputs > 1:
            kinds = "|".join(x[1:] for x in SUFFIXES)
            raise UserError(f"{output}: an image file takes one scene, not {inputs}: give a "
                            f"directory, with --format {kinds} for its images")
        if fmt is not None and fmt != suffix:
            raise UserError(f"{output}: --format {fmt[1:]} contradicts the extension {suffix}")
        if output.is_dir():
            raise UserError(f"{output}: is a directory; an image extension names one file")
        if not output.parent.is_dir():
            raise UserError(f"{output}: directory {output.parent} does not exist")
        folder, files = output.parent, [(output.stem, output.suffix)] * len(scenes)
    else:
        if inputs == 1 and suffix and not output.is_dir() and not output.exists() and \
                not as_folder:
            raise UserError(f"{output}: unsupported output format {output.suffix!r} "
                            f"(use {', '.join(SUFFIXES)}, or a directory)")
        if output.exists() and not output.is_dir():
            raise UserError(_not_a_folder(output, inputs))
        folder, files = output, [(s.stem, fmt or DEFAULT_SUFFIX) for s in scenes]
    check_folder(folder)
    targets = []
    for scene, (stem, ext) in zip(scenes, files, strict=True):
        if scene.animation is None:
            targets.append([(1, folder / f"{stem}{ext}")])
        else:
            n = scene.frame_count
            chosen = range(1, n + 1) if frames is None else frames.of(n)
            targets.append([(f, folder / f"{stem}{frame_suffix(f, n)}{ext}") for f in chosen])
    # Compared by real path: a folder reached through a symlink is the same folder.
    planned = {Path(os.path.realpath(p)): what for p, what in (reserved or {}).items()}
    for scene, frames_of in zip(scenes, targets, strict=True):
        for index, (frame, path) in enumerate(frames_of):
            what = f"{scene.source}" + (f" frame {frame}" if scene.animation is not None else "")
            frames_of[index] = (frame, check_output_file(path))
            key = Path(os.path.realpath(path))
            if key in planned:
                raise UserError(f"{path}: written twice, by {planned[key]} and by {what}")
            planned[key] = what
    return targets


def _process_file(path: Path) -> bool:
    """Whether `path` is a link to a process's open file (/dev/stdout,
    /dev/fd/1, /proc/self/fd/1): a rename there would replace the link."""
    return path.is_symlink() and (os.readlink(path).startswith(("/proc/", "/dev/fd/")) or
                                  os.path.realpath(path.parent).startswith("/proc/"))


def _not_a_folder(output: Path, inputs: int) -> str:
    """Why `output`, which exists and is not a directory, cannot be -o."""
    if _process_file(output):
        return (f"{output}: a link to a process's open file (stdout, ...), not an image file "
                f"or a directory to write into")
    if not output.is_file():
        return (f"{output}: not a regular file or a directory (a device, pipe or socket): -o "
                f"names an image file ({', '.join(SUFFIXES)}) or a directory to write into; to "
                f"render without keeping the images, use pycl-render bench")
    if inputs > 1:
        return f"{output}: -o must be a directory when rendering several scenes"
    return (f"{output}: an existing file without an image extension: -o names an image file "
            f"({', '.join(SUFFIXES)}) or a directory")


def check_folder(folder: Path) -> None:
    """UserError unless `folder` is, or can be made, a directory to write in:
    its nearest existing part a directory this process may write in."""
    for existing in (folder, *folder.parents):
        if existing.exists():
            if not existing.is_dir():
                raise UserError(f"{folder}: {existing} is not a directory")
            if not os.access(existing, os.W_OK | os.X_OK):
                raise UserError(f"{folder}: no permission to write in {existing}")
            return
        if existing.is_symlink():  # a dangling one: mkdir would fail on it
            raise UserError(f"{folder}: {existing} is a broken symbolic link")


def check_output_file(path: Path) -> Path:
    """The file to write for an output at `path`: `path`, or the file a
    symlink there names (the rename replaces that file, and the link
    stays). UserError if the file system refuses its name, if something
    other than a regular file is there (a directory, a device: a rename
    would replace it), or if it is a link to a process's open file
    (/dev/stdout: a rename would replace the link itself)."""
    why = name_too_long(path)
    if why:
        raise UserError(f"{display(str(path), 80)}: {why}")
    if path.is_symlink():
        if _process_file(path):
            raise UserError(f"{path}: a link to a process's open file, not a file to write "
                            f"(images and timings are written to files)")
        target = Path(os.path.realpath(path))
        if not target.parent.is_dir():
            raise UserError(f"{path}: a symbolic link to {target}, whose directory does not "
                            f"exist")
        path = target
    if path.exists() and not path.is_file():
        raise UserError(f"{path}: exists and is not a regular file")
    return path


def plan_batch(paths: Iterable[str | Path], output: str | Path, changes: dict | None = None,
               warn: Callable[[str], None] | None = None, policy: ReadPolicy | None = None,
               reserved: dict[Path, str] | None = None, *, fmt: str | None = None,
               frames: FrameRanges | None = None, strict: bool = True,
               exr_half: bool = False) -> Plan:
    """Load and check every scene, then plan one job per frame; raises
    SceneError or UserError before anything renders (`reserved`: other
    outputs of the run, as for output_paths). `fmt` is the image format of
    a directory output (formats.SUFFIXES), `frames` the animation frames
    to render (all by default; a static scene renders regardless),
    `exr_half` writes .exr channels as half floats. When not `strict`, a
    scene that does not load is left out and listed in the plan's
    `broken`, and the rest is planned; the output path's own errors (a
    format whose library is missing among them) are raised either way."""
    if not str(output).strip():  # Path("") would be the current directory
        raise UserError(f"-o: needs a file or directory name, got {quoted(str(output))}")
    if str(output) == "-":
        raise UserError("-o -: images are not written to stdout; give a file or a directory")
    paths = list(paths)
    loaded, broken = [], []
    for path in paths:
        try:
            loaded += load_scenes([path], changes, warn, policy)
        except (SceneError, UserError) as exc:
            if strict:
                raise
            broken.append(Broken(str(path), exc))
    scenes = [scene for scene, _ in loaded]
    targets = output_paths(scenes, output, reserved, fmt, frames, inputs=len(paths))
    jobs = []
    for (scene, load_s), frames_of in zip(loaded, targets, strict=True):
        if not frames_of and warn is not None:
            warn(f"{scene.source}: --frames selects none of its {scene.frame_count} frames")
        for index, (frame, path) in enumerate(frames_of):
            jobs.append(Job(scene, frame, path, load_s if index == 0 else 0.0,
                            exr_half=exr_half))
    suffixes = {job.output.suffix.lower(): job.output for job in jobs}
    for output_file in suffixes.values():
        require_format(output_file)
    for job in jobs:
        if job.scene.render.passes and job.output.suffix.lower() not in PASS_SUFFIXES:
            raise UserError(f"{job.output}: {job.output.suffix} holds one colour image: write "
                            f"the passes {', '.join(job.scene.render.passes)} with "
                            f"{', '.join(f[1:] for f in PASS_SUFFIXES)} (-o NAME.exr, or --format)")
    _check_beside(jobs, reserved)
    if exr_half and set(suffixes) - set(HALF_SUFFIXES):
        kinds = ", ".join(HALF_SUFFIXES)
        raise UserError(f"--exr-half: applies to {kinds} outputs only (-o NAME.exr, or --format "
                        "exr)")
    return Plan(jobs, broken)


def beside(job: Job) -> list[Path]:
    """The files written with the image of `job`
    (output.sidecars.sidecar_paths): its passes' files and its camera
    metadata."""
    return sidecar_paths(job.output, job.scene.render.passes, camera=True)


def _check_beside(jobs: list[Job], reserved: dict[Path, str] | None) -> None:
    """UserError if a file written beside an image is another output (an
    image, the --timings file, another's pass) or cannot be written there
    (see check_output_file)."""
    planned = {Path(os.path.realpath(p)): what for p, what in (reserved or {}).items()}
    planned.update((Path(os.path.realpath(job.output)), str(job.output)) for job in jobs)
    for job in jobs:
        for path in beside(job):
            check_output_file(path)
            key = Path(os.path.realpath(path))
            if key in planned:
                raise UserError(f"{path}: written twice, by {planned[key]} and beside "
                                f"{job.output}")
            planned[key] = f"beside {job.output}"


def timings_entry(job: Job, renderer: FrameRenderer, result: RenderResult, write_s: float
                  ) -> dict[str, Any]:
    """The --timings JSON object of a rendered job."""
    entry = {"scene": job.scene.source, "renderer": renderer.kind, "device": renderer.label,
             "load_s": job.load_s, "build_s": result.build_s, "render_s": result.render_s,
             "write_s": write_s}
    # Where render_s went on the device (profiling events): kernels, and
    # copies between host and device; the rest is the host's (packing, BVH).
    timeline = result.timeline
    if timeline:
        entry["kernel_s"] = sum(result.stage_s.values())
        entry["copy_s"] = sum(op.seconds for op in timeline if op.kind != "kernel")
    if job.scene.animation is not None:
        entry["frame"] = job.frame
    return entry


def run_job(job: Job, renderer: FrameRenderer,
            on_rows: Callable[[int], None] | None = None) -> JobResult:
    """Render one job, writing its image, its passes and its camera
    metadata band by band as they are made (see output.writer.ImageWriter:
    the files appear complete, or not at all); `on_rows(pixels)` follows each
    band written; any error
    becomes the result's."""
    try:
        scene = job.static_scene()
        settings = scene.render
        with ImageWriter(job.output, settings.width, settings.height, settings.gamma,
                         half=job.exr_half, passes=settings.passes,
                         camera=camera_json(scene, job.frame)) as out:

            def write(rows: np.ndarray, passes_band: dict[str, np.ndarray]) -> None:
                out.write_rows(rows, passes_band)
                if on_rows is not None:
                    on_rows(rows.shape[0] * rows.shape[1])

            result = renderer.render(scene, rows=write)
        write_s = out.seconds
    except Exception as exc:  # the job's own failure: reported, the loop decides
        return JobResult(job, error=exc)
    # The timeline as plain data: OpenCL events do not outlive the render.
    timeline = tuple(dataclasses.replace(op, event=None) for op in result.timeline)
    return JobResult(job, timings_entry(job, renderer, result, write_s), timeline=timeline)


class ResultLog:
    """A run's JobResults in the order they come, each handed on to
    `progress(done, total, result)`."""

    def __init__(self, total: int,
                 progress: Callable[[int, int, JobResult], None] | None = None):
        self.total, self.progress = total, progress
        self.results: list[JobResult] = []

    def add(self, result: JobResult) -> None:
        self.results.append(result)
        if self.progress is not None:
            self.progress(len(self.results), self.total, result)

    def unless_existing(self, jobs: list[Job], skip_existing: bool) -> list[Job]:
        """`jobs` less, with `skip_existing`, those whose output is there
        already, a whole image of the frame's size (not a stub, an empty
        file or a folder) with every file beside it (its passes', its
        camera's): each of those is added as a skipped result."""
        todo = []
        for job in jobs:
            if skip_existing and _already_there(job):
                self.add(JobResult(job, skipped=True))
            else:
                todo.append(job)
        return todo


def memory_refusals(jobs: list[Job], renderer: FrameRenderer,
                    limit: int | None = None) -> dict[int, str]:
    """Per scene (by id) of `jobs` that would need more memory than is
    available, than the renderer's device has, or than `limit` bytes: why,
    in one line."""
    device = renderer.device_memory()
    available = available_host_bytes()
    refused, seen = {}, set()
    for job in jobs:
        if id(job.scene) in seen:  # an animation's frames all hold the same
            continue
        seen.add(id(job.scene))
        estimate = renderer.memory_estimate(job.static_scene(), streamed=True)
        why = memory.refusal(job.scene.source, estimate, device, available, limit)
        if why:
            refused[id(job.scene)] = why
    return refused


def _already_there(job: Job) -> bool:
    settings = job.scene.render
    return is_complete_output(job.output, settings.width, settings.height, settings.passes,
                              camera=True)


def make_folders(jobs: Iterable[Job]) -> None:
    """The output folders of `jobs`, created (only once a run can start: a
    run that cannot creates nothing), less the temporary files that killed
    runs left in them (atomic.remove_stale_temporaries)."""
    for folder in dict.fromkeys(job.output.parent for job in jobs):
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(f"{folder}: cannot create the directory: {exc.strerror}") from None
        remove_stale_temporaries(folder)


def runnable(jobs: list[Job], log: ResultLog,
             refusals: Callable[[list[Job]], dict[int, str]], keep_going: bool,
             skip_existing: bool) -> list[Job]:
    """What of `jobs` renders, in the one order every front end (run_jobs,
    the cluster's run_on_cluster) takes its steps: the jobs whose outputs
    are there already skipped (`skip_existing`), then those of the scenes
    `refusals(jobs)` refuses for memory (scene id -> why) failed, or
    without `keep_going` the run ended with UserError, then the output
    folders of the rest made. Each job left out is logged as it goes."""
    todo = log.unless_existing(jobs, skip_existing)
    refused = refusals(todo) if todo else {}
    if refused and not keep_going:
        raise UserError(next(iter(refused.values())))
    for job in todo:  # reported before anything renders
        if id(job.scene) in refused:
            log.add(JobResult(job, error=UserError(refused[id(job.scene)])))
    todo = [job for job in todo if id(job.scene) not in refused]
    make_folders(todo)  # a run that cannot start, or a refused scene, creates nothing
    return todo


def run_jobs(jobs: list[Job], renderer_factory: Callable[[], FrameRenderer],
             progress: Callable[[int, int, JobResult], None] | None = None,
             keep_going: bool = False, max_memory: int | None = None,
             skip_existing: bool = False,
             bands: Callable[[Job, int], None] | None = None) -> list[JobResult]:
    """Run `jobs` in order with one renderer from `renderer_factory()` (made
    before the first job: a renderer that cannot be made is an error of the
    whole run, raised). `progress(done, total, result)` follows each job,
    `bands(job, pixels)` each band of its image written (0 as it starts).

    A job that would not fit in memory, or in `max_memory` bytes (see
    memory_refusals), is refused before anything renders: the run raises
    UserError, or with `keep_going` those jobs fail first and the rest
    runs. Without `keep_going`, the first failed job ends the run: its
    result is the last one returned. With `skip_existing`, a job whose
    output file exists is not rendered (its result is `skipped`). The
    steps before rendering are `runnable`'s."""
    log = ResultLog(len(jobs), progress)
    if not jobs:
        return log.results
    renderer = renderer_factory()
    todo = runnable(jobs, log, lambda todo: memory_refusals(todo, renderer, max_memory),
                    keep_going, skip_existing)
    for job in todo:
        if bands is not None:
            bands(job, 0)
        log.add(run_job(job, renderer,
                        on_rows=None if bands is None else functools.partial(bands, job)))
        if not log.results[-1].ok and not keep_going:
            break
    return log.results
