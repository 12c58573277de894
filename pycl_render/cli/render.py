"""`pycl-render render`: scenes to images, through the job loop
(jobs/loop.py), on this machine or on a Dask cluster (jobs/cluster.py)."""

from __future__ import annotations

import argparse
import json
import signal
import sys
import time

from ..errors import SceneError, UserError
from ..jobs.batch import (
    Progress,
    expand_inputs,
    parse_frames,
    second_interrupt_kills,
    summary,
    write_line,
)
from ..jobs.loop import JobResult, plan_batch, run_jobs
from ..output.atomic import atomic_write, remove_stale_temporaries
from ..output.formats import SUFFIXES
from ..scene.passes import PASSES, normalise
from . import options


def add_parser(sub) -> None:
    p = sub.add_parser(
        "render", help="render scenes to images",
        description="Render each scene (every frame of an animation). Every scene is loaded and "
                    "checked first: the broken ones are reported, the rest render, and the run "
                    "ends with a summary (exit 1 if anything failed; 2 if nothing could render). "
                    "Every file is written under a temporary name and renamed, so a failed or "
                    "interrupted render leaves nothing behind (and what a killed one left, the "
                    "next run into the folder removes). Ctrl-C, SIGTERM and SIGHUP stop after the "
                    "band being rendered; a second one kills at once.")
    p.add_argument("scenes", nargs="+", metavar="SCENE",
                   help=".toml or .json scene files, folders (their .toml and .json files) or "
                        "glob patterns ('shots/*.toml', 'shots/**/*.json')")
    p.add_argument("-o", "--output", required=True, metavar="OUT",
                   help="an image file for one scene, its extension the format (.png 8-bit, "
                        "sRGB-encoded unless render.gamma says otherwise; .npy, .pfm, .exr "
                        "linear float32; .exr needs pip install 'pycl-render[exr]'); an "
                        "animation then writes "
                        "<OUT stem>_0001<ext> ... beside it. Otherwise, or ending in '/', a "
                        "directory (created if missing) receiving <scene stem>.<--format> and "
                        "<stem>_0001.<--format> ...")
    p.add_argument("--format", choices=[f[1:] for f in SUFFIXES],
                   help="the image format of a directory -o (default png)")
    p.add_argument("--exr-half", action="store_true",
                   help=".exr outputs in 16-bit half floats (half the size; values up to 65504, "
                        "about 3 significant digits) instead of float32")
    p.add_argument("--passes", metavar="LIST",
                   help=f"render.passes: per-pixel passes written with each image, comma "
                        f"separated, of {', '.join(PASSES)}; an .exr holds them as layers "
                        f"(depth.Z, normal.X ...), beside a .png or .npy each is "
                        f"<stem>.<pass>.npy ('' for none)")
    p.add_argument("--frames", metavar="LIST",
                   help="render only these frames of each animation, e.g. 1-10,20,30-40 (from 1; "
                        "static scenes render regardless), to split an animation between machines")
    p.add_argument("--skip-existing", action="store_true",
                   help="leave outputs alone that are already whole images of the frame's size "
                        "(not a stub or an empty file), with every file written beside them "
                        "(passes, camera metadata): resumes an interrupted batch")
    p.add_argument("--strict", action="store_true",
                   help="refuse the whole batch, rendering nothing, if any scene is broken")
    p.add_argument("-q", "--quiet", action="store_true",
                   help="no line per output on stdout and no progress bars (errors and the "
                        "summary still go to stderr)")
    options.add_overrides(p)
    p.add_argument("--reference", action="store_true",
                   help="render with the NumPy float64 reference instead of OpenCL (slow)")
    options.add_device(p)
    options.add_allow_path(p)
    options.add_max_memory(p)
    p.add_argument("--timings", metavar="PATH",
                   help="write a JSON list, one object per output (per frame of an animation): "
                        "scene, renderer, device, load_s, build_s, render_s, write_s, and "
                        "kernel_s and copy_s (OpenCL), frame (an animation's), worker (Dask)")
    cluster = p.add_argument_group(
        "on a Dask cluster (pip install 'pycl-render[distributed]'): one task per frame, each "
        "worker rendering on one OpenCL device (--device, on the worker's machine)")
    cluster.add_argument("--scheduler", metavar="ADDRESS",
                         help="the scheduler of a running cluster, e.g. tcp://10.0.0.1:8786")
    cluster.add_argument("--workers", type=int, metavar="N",
                         help="start a local cluster of N worker processes and render on it")
    cluster.add_argument("--shared-output", action="store_true",
                         help="the workers write the images into -o, a directory they all see "
                              "(default: they send them back and this process writes them)")


def _renderer_factory(args: argparse.Namespace):
    if args.reference:
        from ..reference.renderer import ReferenceRenderer

        return ReferenceRenderer
    from ..opencl.renderer import Renderer  # importing pyopencl is only needed here

    return lambda: Renderer(args.device)


def _check_cluster_options(args: argparse.Namespace) -> None:
    if args.scheduler and args.workers is not None:
        raise UserError("--scheduler and --workers: give one (a running cluster, or a local one)")
    if args.workers is not None and not 1 <= args.workers <= 1024:
        raise UserError(f"--workers: must be in [1, 1024], got {args.workers}")
    clustered = args.scheduler or args.workers is not None
    if args.shared_output and not clustered:
        raise UserError("--shared-output: needs --scheduler or --workers")
    if clustered and args.reference:
        raise UserError("--reference: renders on this machine only (no --scheduler, --workers)")


def run(args: argparse.Namespace) -> int:
    _check_cluster_options(args)
    changes = options.overrides(args)
    if args.passes is not None:
        changes["passes"] = pass_list(args.passes)
    if args.reference:  # float64 NumPy: the scene is checked against fp64's range of scales
        changes["precision"] = "fp64"
    if not args.reference and not (args.scheduler or args.workers is not None):
        # The device probe of a first run overlaps the scenes' loading.
        from ..opencl.choice import probe_ahead

        probe_ahead(args.device)
    frames = parse_frames(args.frames) if args.frames is not None else None
    timings_path = options.output_file(args.timings, "--timings")
    limit = options.max_memory(args)
    paths, nothing = expand_inputs(args.scenes)
    if nothing and args.strict:
        item, why = nothing[0]
        raise UserError(f"{item}: {why}")

    def warn(warning: str) -> None:
        write_line(f"warning: {warning}", sys.stderr)

    plan = plan_batch(paths, args.output, changes, warn=warn,
                      policy=options.read_policy(args),
                      reserved={timings_path: "--timings"} if timings_path else None,
                      fmt=f".{args.format}" if args.format else None, frames=frames,
                      strict=args.strict, exr_half=args.exr_half)
    errors: list[Exception] = [UserError(f"{item}: {why}") for item, why in nothing]
    errors += [b.error for b in plan.broken]
    for error in errors:
        write_line(f"pycl-render: {error}", sys.stderr)
    if not plan.jobs:
        if not errors:
            write_line("pycl-render: nothing to render (--frames selects no frame)", sys.stderr)
        return _exit_status(errors, rendered_any=False)
    if timings_path:
        remove_stale_temporaries(timings_path.parent)

    results: list[JobResult] = []
    progress = Progress(len(plan.jobs), enabled=False if args.quiet else None)
    started = time.perf_counter()

    def follow(done: int, total: int, result: JobResult) -> None:
        results.append(result)
        job = result.job
        if not result.ok:
            progress.line(options.error_text(result.error, getattr(args, "verbose", False)),
                          sys.stderr)
        elif not result.skipped and not args.quiet:
            s = job.scene.render  # animation never changes the render settings
            t = result.timings
            seconds = t["load_s"] + t["build_s"] + t["render_s"] + t["write_s"]
            progress.line(f"{job.output}  {s.width}x{s.height}  {seconds:.2f} s")
        progress.advance()

    try:
        with second_interrupt_kills():
            if args.scheduler or args.workers is not None:
                _run_on_cluster(args, plan.jobs, follow, limit)
            else:
                run_jobs(plan.jobs, _renderer_factory(args), follow, keep_going=not args.strict,
                         max_memory=limit, skip_existing=args.skip_existing,
                         bands=progress.band)
    except KeyboardInterrupt as exc:
        progress.close()
        signum = getattr(exc, "signum", signal.SIGINT)
        written = sum(1 for r in results if r.ok and not r.skipped)
        by = "" if signum == signal.SIGINT else f" by {signal.Signals(signum).name}"
        write_line(f"pycl-render: interrupted{by} after {time.perf_counter() - started:.1f} s: "
                   f"{written} of {len(plan.jobs)} outputs written, none partial; "
                   "--skip-existing resumes", sys.stderr)
        return 128 + signum
    finally:
        progress.close()
    rendered = sum(1 for r in results if r.ok and not r.skipped)
    skipped = sum(1 for r in results if r.skipped)
    errors += [r.error for r in results if not r.ok]
    if timings_path:
        entries = [r.timings for r in results if r.ok and not r.skipped]
        text = json.dumps(entries, indent=2) + "\n"
        atomic_write(timings_path, lambda f: f.write(text.encode()))
    if len(plan.jobs) + len(plan.broken) + len(nothing) > 1 or skipped:
        write_line(f"pycl-render: {summary(rendered, skipped, len(errors))}", sys.stderr)
    return _exit_status(errors, rendered_any=rendered + skipped > 0)


def pass_list(text: str) -> tuple[str, ...]:
    """--passes LIST as render.passes (checked: UserError naming the valid
    passes for an unknown one)."""
    names = [name.strip() for name in text.split(",") if name.strip()]
    try:
        return normalise(names)
    except ValueError as exc:
        raise UserError(f"--passes: {exc}") from None


def _exit_status(errors: list[Exception], rendered_any: bool) -> int:
    """0 when nothing failed; 2 when nothing rendered because of the input
    alone (a broken scene, a scene too big: the user's mistake, as for one
    scene); else 1 (some failed, or the device or the disk did)."""
    if not errors:
        return 0
    users = all(isinstance(e, (SceneError, UserError)) for e in errors)
    return 2 if users and not rendered_any else 1


def _run_on_cluster(args: argparse.Namespace, jobs, follow, max_memory: int | None) -> None:
    from ..jobs.cluster import connect, run_on_cluster

    with connect(args.scheduler, args.workers) as client:
        run_on_cluster(jobs, client, args.device, shared_output=args.shared_output,
                       skip_existing=args.skip_existing, progress=follow,
                       max_memory=max_memory, keep_going=not args.strict)
