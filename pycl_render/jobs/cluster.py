"""The job loop on a Dask distributed cluster: one task per frame.

Each worker process renders with one OpenCL device, through a Renderer it
keeps between tasks (built programs, BVHs and the last scene's buffers stay
on it). A scene is sent to the workers once, not with every frame. The
client writes each image as its task returns it; with `shared_output` the
workers write into a directory they all see, each file renamed into place
complete (a task run twice writes the same image twice; an image of an
earlier run is replaced, as on one machine).

A worker that dies loses nothing: the scheduler runs its tasks again on
another worker (Dask's `distributed.scheduler.allowed-failures`, 3 by
default), and a frame cancelled because its scene's data went with the last
worker holding it (`--workers 1`) is submitted again, the scene sent anew
(MAX_RESUBMITS); since the client writes a frame only when its result
arrives, every frame is written exactly once. Each scene is first checked
against a worker's memory and --max-memory, as on one machine. Dask is
imported here only: the plain CLI neither needs nor loads it
(`pip install 'pycl-render[distributed]'`).
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import BuildError, DeviceError, OutputError, SceneError, UserError
from ..output.atomic import remove_stale_temporaries
from ..output.camera import camera_json
from ..output.npy import pass_file_dtype
from ..output.writer import write_image
from ..text import is_count, quoted
from .loop import Job, JobResult, ResultLog, memory_refusals, run_job, runnable, timings_entry

INSTALL_HINT = "--scheduler and --workers need Dask: pip install 'pycl-render[distributed]'"
CONNECT_TIMEOUT = "10s"  # for --scheduler: Dask retries a refused connection until then
HANDSHAKE_S = 5.0  # and then, for its handshake: Dask itself would wait for it forever

_renderers: dict[str | None, Any] = {}  # per worker process: --device spec -> Renderer


def _renderer(device: str | None):
    renderer = _renderers.get(device)
    if renderer is None:
        from ..opencl.renderer import Renderer

        renderer = _renderers[device] = Renderer(device)
    return renderer


def render_task(scene, frame: int, device: str | None, output: str | None,
                exr_half: bool = False) -> dict[str, Any]:
    """Runs on a worker: frame `frame` of `scene`, rendered; with `output`
    (a shared directory's file) written there by jobs.loop.run_job with
    its passes and camera metadata, else the image returned with its
    passes (as their files hold them: float32 and int32,
    output.npy.pass_file_dtype, which halves an fp64 render's transfer).
    The job's own error is returned too, as the frame's failure: raised, it
    would end the client's wait for the other frames."""
    from distributed import get_worker

    worker = get_worker().address
    try:
        renderer = _renderer(device)
        job = Job(scene, frame, Path(output or "-"), exr_half=exr_half)
        if output is None:
            result = renderer.render(job.static_scene())
            with np.errstate(over="ignore"):  # a depth past float32's range is inf, as a miss
                passes = {name: values.astype(pass_file_dtype(name), copy=False)
                          for name, values in result.passes.items()}
            return {"image": result.image, "passes": passes, "worker": worker,
                    "timings": timings_entry(job, renderer, result, 0.0)}
        done = run_job(job, renderer)
        if done.ok:
            return {"timings": done.timings, "worker": worker}
        error = done.error
    except Exception as exc:  # making the renderer, or rendering
        error = exc
    if not isinstance(error, (SceneError, UserError, OutputError, BuildError, DeviceError)):
        error = RuntimeError(f"{type(error).__name__}: {error}")  # a driver's may not pickle
    return {"error": error, "worker": worker}


def memory_task(scene, device: str | None, limit: int | None) -> dict[str, Any]:
    """Runs on a worker, before any frame: why `scene` would not fit in
    memory there or in `limit` bytes (jobs.loop.memory_refusals), if it
    would not."""
    try:
        refused = memory_refusals([Job(scene, 1, Path("-"))], _renderer(device), limit)
    except Exception:  # the renderer cannot be made: each frame says so
        return {}
    return {"refused": next(iter(refused.values()))} if refused else {}


SCHEMES = ("tcp", "tls", "ws", "wss")


def check_address(address: str) -> str:
    """`address` as a scheduler address Dask can dial (SCHEME://HOST:PORT,
    tcp:// if no scheme is given), else UserError in one line. Dask's own
    checks end in tracebacks (ValueError, TypeError)."""
    text = address.strip()
    scheme, sep, location = text.rpartition("://")
    scheme = scheme.lower() if sep else "tcp"
    example = "e.g. tcp://10.0.0.1:8786"
    if not text:
        raise UserError(f"--scheduler: needs the scheduler's address, {example}")
    if scheme == "inproc":
        raise UserError(f"--scheduler {quoted(address)}: an inproc:// address exists only inside "
                        f"the process that made it; give the scheduler's network address, "
                        f"{example}")
    if scheme not in SCHEMES:
        raise UserError(f"--scheduler {quoted(address)}: unknown scheme {quoted(scheme)} (use "
                        f"{', '.join(s + '://' for s in SCHEMES)}), {example}")
    host, colon, port = location.rpartition(":")
    if host.startswith("[") and host.endswith("]"):  # IPv6, [::1]:8786
        host = host[1:-1]
    elif not colon or "[" in location or "]" in location or ":" in host:
        raise UserError(f"--scheduler {quoted(address)}: not HOST:PORT (an IPv6 host in "
                        f"brackets, [::1]:8786), {example}")
    if not host or any(c.isspace() for c in host) or "/" in host:
        raise UserError(f"--scheduler {quoted(address)}: no host name, {example}")
    if not is_count(port) or not 1 <= int(port) <= 65535:
        raise UserError(f"--scheduler {quoted(address)}: the port must be a number in "
                        f"[1, 65535], {example}")
    return f"{scheme}://{location}"


def _probe(address: str) -> None:
    """Connect to `address` and exchange Dask's handshake, within
    CONNECT_TIMEOUT and HANDSHAKE_S more (Dask bounds the connection, not
    the handshake: a listener that never answers would hold the client for
    good), and raise UserError in one line if that fails."""
    from dask.utils import parse_timedelta
    from distributed.comm import connect as dial
    from distributed.security import Security

    seconds = parse_timedelta(CONNECT_TIMEOUT)

    async def handshake():
        comm = await dial(address, timeout=seconds,
                          **Security().get_connection_args("client"))
        await comm.close()

    try:  # Dask gives up dialling after `seconds`: past that, it was waiting for an answer
        asyncio.run(asyncio.wait_for(handshake(), seconds + HANDSHAKE_S))
    except TimeoutError:
        why = (f"it accepts connections but sent no Dask handshake in {seconds + HANDSHAKE_S:g} "
               f"s (a scheduler answers at once)")
    except TypeError as exc:  # Dask's way of saying tls:// has no certificates configured
        why = (f"tls:// needs Dask's TLS settings (distributed.comm.tls.ca-file, .client.cert, "
               f".client.key in its configuration): {exc}") if "TLS" in str(exc) else \
            f"{type(exc).__name__}: {exc}"
    except OSError as exc:
        why = str(exc) or type(exc).__name__
    except Exception as exc:  # an answer Dask cannot parse: MemoryError for a huge size, ...
        why = f"it does not answer as a Dask scheduler does ({type(exc).__name__})"
    else:
        return
    raise UserError(f"--scheduler {address}: cannot connect: {why}")


def connect(scheduler: str | None = None, workers: int | None = None):
    """A Dask Client of the cluster at `scheduler`, or of a LocalCluster of
    `workers` processes (one thread each: each owns its device queue)."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise UserError(INSTALL_HINT) from None
    if scheduler is not None:
        address = check_address(scheduler)
        _probe(address)
        try:
            return Client(address, timeout=CONNECT_TIMEOUT)
        except Exception as exc:
            first = str(exc).splitlines()[0] if str(exc).strip() else type(exc).__name__
            if isinstance(exc, OSError):
                raise UserError(f"--scheduler {scheduler}: cannot connect: {first}") from None
            # it speaks Dask's protocol but not as a scheduler: a worker's address, ...
            raise UserError(f"--scheduler {scheduler}: not a Dask scheduler (a worker's "
                            f"address?): {first}") from None
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           dashboard_address=":0")  # a free port: no clash with another
    return Client(cluster)


# A frame whose task was lost with its worker (the scene's data went with the
# last worker holding it, so the scheduler cancels the task) is submitted
# again, at most this many times; a frame that kills its workers is Dask's
# to stop (KilledWorker, after distributed.scheduler.allowed-failures).
MAX_RESUBMITS = 3


class _Submitter:
    """Submits frames to the cluster, each scene sent once to every worker,
    and again when its data was lost with the workers that held it."""

    def __init__(self, client, device: str | None, shared_output: bool):
        self.client, self.device, self.shared_output = client, device, shared_output
        self.sent: dict[int, Any] = {}  # id(scene) -> its future on the workers

    def scene(self, scene):
        future = self.sent.get(id(scene))
        if future is None or future.status != "finished":
            self.client.wait_for_workers(1, timeout=60)
            future = self.sent[id(scene)] = self.client.scatter(scene, broadcast=True,
                                                                hash=False)
        return future

    def frame(self, job: Job):
        output = str(job.output) if self.shared_output else None
        return self.client.submit(render_task, self.scene(job.scene), job.frame, self.device,
                                  output, job.exr_half, pure=False)


def _lost(exc: BaseException) -> bool:
    """Whether a task's exception means the cluster lost it (its input went
    with a worker), not that it failed: Dask's FutureCancelledError is one."""
    return isinstance(exc, (concurrent.futures.CancelledError, asyncio.CancelledError))


def run_on_cluster(jobs: list[Job], client, device: str | None = None, *,
                   shared_output: bool = False, skip_existing: bool = False,
                   progress: Callable[[int, int, JobResult], None] | None = None,
                   max_memory: int | None = None, keep_going: bool = True
                   ) -> list[JobResult]:
    """run_jobs on the cluster of `client`: results in the order they
    finish. `device` is each worker's --device spec. Each scene is first
    checked against the memory of a worker and `max_memory` (as run_jobs
    does): refused, its frames fail before anything renders, or without
    `keep_going` the run raises UserError."""
    from distributed import as_completed

    log = ResultLog(len(jobs), progress)
    submitter = _Submitter(client, device, shared_output)

    def refusals(todo: list[Job]) -> dict[int, str]:
        try:
            client.wait_for_workers(1, timeout=60)
        except TimeoutError:
            raise UserError("the cluster has no worker (none joined in 60 s)") from None
        return _worker_refusals(todo, submitter, max_memory)

    todo = runnable(jobs, log, refusals, keep_going, skip_existing)  # as run_jobs takes them
    futures = {submitter.frame(job): job for job in todo}
    resubmits: dict[int, int] = {}
    try:
        waiting = as_completed(list(futures))
        for future in waiting:
            job = futures.pop(future)
            try:
                reply = future.result()
            except (Exception, asyncio.CancelledError) as exc:  # lost, KilledWorker, ...
                if _lost(exc) and resubmits.get(id(job), 0) < MAX_RESUBMITS:
                    resubmits[id(job)] = resubmits.get(id(job), 0) + 1
                    again = submitter.frame(job)
                    futures[again] = job
                    waiting.add(again)
                    continue
                reply = {"error": RuntimeError(f"{job.output}: the cluster lost this frame: "
                                               f"{type(exc).__name__}: {exc}")}
            future.release()  # the image leaves the worker's memory
            log.add(_collect(job, reply))
    finally:
        for future in futures:
            future.cancel()
        if shared_output:  # what workers killed during the run left (make_folders: before it)
            for folder in dict.fromkeys(job.output.parent for job in todo):
                remove_stale_temporaries(folder)
    return log.results


def _worker_refusals(todo: list[Job], submitter: _Submitter, limit: int | None
                     ) -> dict[int, str]:
    """Per scene (by id) of `todo` that a worker finds too big
    (memory_task, its renderer's memory_refusals): why."""
    scenes = {id(job.scene): job.scene for job in todo}
    checks = {key: submitter.client.submit(memory_task, submitter.scene(scene), submitter.device,
                                           limit, pure=False)
              for key, scene in scenes.items()}
    refused = {}
    for key, check in checks.items():
        try:
            reply = check.result()
        except (Exception, asyncio.CancelledError):  # lost with a worker: the frames will tell
            reply = {}
        if "refused" in reply:
            refused[key] = reply["refused"]
    return refused


def _collect(job: Job, reply: dict[str, Any]) -> JobResult:
    """The JobResult of a task's reply; the client writes the image with its
    passes and camera metadata (once: each future's result arrives once)."""
    if "error" in reply:
        return JobResult(job, error=reply["error"])
    timings = dict(reply["timings"], load_s=job.load_s, worker=reply["worker"])
    if "image" in reply:
        start = time.perf_counter()
        try:
            write_image(job.output, reply["image"], job.scene.render.gamma, half=job.exr_half,
                        passes=reply["passes"], camera=camera_json(job.static_scene(), job.frame))
        except Exception as exc:  # a write failure is this job's
            return JobResult(job, error=exc)
        timings["write_s"] = time.perf_counter() - start
    return JobResult(job, timings)
