"""The job loop on a Dask distributed cluster: one task per frame.

Each worker process renders with one OpenCL device, through a Renderer it
keeps between tasks (built programs, BVHs and the last scene's buffers stay
on it). A scene is sent to the workers once, not with every frame. The
client writes each image as its task returns it; with `shared_output` the
workers write into a directory they all see, and each file is created once
(image.atomic_file's exclusive mode), however often a task runs.

A worker that dies loses nothing: the scheduler runs its tasks again on
another worker (Dask's `distributed.scheduler.allowed-failures`, 3 by
default), and since the client writes a frame only when its result arrives,
every frame is written exactly once. Dask is imported here only: the plain
CLI neither needs nor loads it (`pip install 'pycl-render[distributed]'`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .errors import BuildError, DeviceError, OutputError, SceneError, UserError
from .image import write_image
from .jobs import Job, JobResult, ResultLog, make_folders, run_job, timings_entry

INSTALL_HINT = "--scheduler and --workers need Dask: pip install 'pycl-render[distributed]'"
CONNECT_TIMEOUT = "10s"  # for --scheduler: Dask retries a refused connection until then

_renderers: dict[str | None, Any] = {}  # per worker process: --device spec -> Renderer


def _renderer(device: str | None):
    renderer = _renderers.get(device)
    if renderer is None:
        from .render import Renderer

        renderer = _renderers[device] = Renderer(device)
    return renderer


def render_task(scene, frame: int, device: str | None, output: str | None) -> dict[str, Any]:
    """Runs on a worker: frame `frame` of `scene`, rendered; with `output`
    (a shared directory's file) written there by jobs.run_job, once, else
    the image returned. The job's own error is returned too, as the frame's
    failure: raised, it would end the client's wait for the other frames."""
    from distributed import get_worker

    worker = get_worker().address
    try:
        renderer = _renderer(device)
        job = Job(scene, frame, Path(output or "-"))
        if output is None:
            result = renderer.render(job.static_scene())
            return {"image": result.image, "worker": worker,
                    "timings": timings_entry(job, renderer, result, 0.0)}
        done = run_job(job, renderer, exclusive=True)
        if done.ok:
            return {"timings": done.timings, "worker": worker}
        error = done.error
    except Exception as exc:  # making the renderer, or rendering
        error = exc
    if not isinstance(error, (SceneError, UserError, OutputError, BuildError, DeviceError)):
        error = RuntimeError(f"{type(error).__name__}: {error}")  # a driver's may not pickle
    return {"error": error, "worker": worker}


def connect(scheduler: str | None = None, workers: int | None = None):
    """A Dask Client of the cluster at `scheduler`, or of a LocalCluster of
    `workers` processes (one thread each: each owns its device queue)."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise UserError(INSTALL_HINT) from None
    if scheduler is not None:
        try:
            return Client(scheduler, timeout=CONNECT_TIMEOUT)
        except OSError as exc:
            raise UserError(f"--scheduler {scheduler}: cannot connect: {exc}") from None
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           dashboard_address=":0")  # a free port: no clash with another
    return Client(cluster)


def run_on_cluster(jobs: list[Job], client, device: str | None = None, *,
                   shared_output: bool = False, skip_existing: bool = False,
                   progress: Callable[[int, int, JobResult], None] | None = None
                   ) -> list[JobResult]:
    """run_jobs (keep going) on the cluster of `client`: results in the
    order they finish. `device` is each worker's --device spec."""
    from distributed import as_completed

    log = ResultLog(len(jobs), progress)
    todo = log.unless_existing(jobs, skip_existing)
    make_folders(todo)
    if todo:
        try:
            client.wait_for_workers(1, timeout=60)
        except TimeoutError:
            raise UserError("the cluster has no worker (none joined in 60 s)") from None
    # Each scene once to every worker; tasks name it by its future.
    scenes = {id(job.scene): job.scene for job in todo}
    sent = {key: client.scatter(scene, broadcast=True, hash=False)
            for key, scene in scenes.items()}
    futures = {}
    for job in todo:
        output = str(job.output) if shared_output else None
        future = client.submit(render_task, sent[id(job.scene)], job.frame, device, output,
                               pure=False)
        futures[future] = job
    try:
        for future in as_completed(list(futures)):
            job = futures.pop(future)
            try:
                reply = future.result()
            except Exception as exc:  # KilledWorker past allowed-failures, a lost connection
                reply = {"error": RuntimeError(f"{job.output}: the cluster lost this frame: "
                                               f"{type(exc).__name__}: {exc}")}
            future.release()  # the image leaves the worker's memory
            log.add(_collect(job, reply))
    finally:
        for future in futures:
            future.cancel()
        if shared_output:
            remove_stale_temporaries(todo)
    return log.results


def _collect(job: Job, reply: dict[str, Any]) -> JobResult:
    """The JobResult of a task's reply; the client writes the image (once:
    each future's result arrives once)."""
    if "error" in reply:
        return JobResult(job, error=reply["error"])
    timings = dict(reply["timings"], load_s=job.load_s, worker=reply["worker"])
    if "image" in reply:
        start = time.perf_counter()
        try:
            write_image(job.output, reply["image"], job.scene.render.gamma)
        except Exception as exc:  # a write failure is this job's
            return JobResult(job, error=exc)
        timings["write_s"] = time.perf_counter() - start
    return JobResult(job, timings)


def remove_stale_temporaries(jobs: list[Job]) -> None:
    """A worker killed while writing to a shared directory leaves its
    temporary file (image.atomic_file's `.<name>.<hex>.tmp`): removed once
    the run is over."""
    for job in jobs:
        for stale in job.output.parent.glob(f".{job.output.name}.*.tmp"):
            stale.unlink(missing_ok=True)
