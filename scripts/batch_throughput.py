"""Frames per second of a batch: on one process, on 1 Dask worker and on 2
local workers, and the time Dask adds per task (issue 10, item 4).

    python scripts/batch_throughput.py [SCENE] [--frames N] [--repeat R] [--device SPEC]
                                       [--width W] [--height H] [--samples N]

The animation's frames are rendered to a temporary directory; each
configuration's wall time runs from the first task sent to the last file
written (cluster start-up is timed apart). The overhead per task is what a
1x1-pixel frame costs on one worker beyond its cost in one process.
"""

from __future__ import annotations

import argparse
import re
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from pycl_render.jobs.cluster import connect, run_on_cluster  # noqa: E402
from pycl_render.jobs.loop import plan_batch, run_jobs  # noqa: E402
from pycl_render.opencl.renderer import Renderer  # noqa: E402


def plan(scene: Path, out: Path, frames: int, changes: dict | None = None):
    """The jobs of `scene` with `frames` frames (its animation stretched), writing .npy."""
    copy = out / scene.name
    copy.write_text(re.sub(r"frames = \d+", f"frames = {frames}", scene.read_text()))
    return plan_batch([copy], out / "frames", changes, fmt=".npy").jobs


def timed_local(jobs, device: str) -> float:
    renderer = Renderer(device)
    run_jobs(jobs[:1], lambda: renderer)  # programs built, as the workers' are below
    start = time.perf_counter()
    results = run_jobs(jobs, lambda: renderer)
    assert all(r.ok for r in results)
    return time.perf_counter() - start


def timed_cluster(jobs, client, device: str) -> float:
    run_on_cluster(jobs[:len(client.scheduler_info()["workers"])], client, device)  # warm
    start = time.perf_counter()
    results = run_on_cluster(jobs, client, device)
    assert all(r.ok for r in results), [r.error for r in results if not r.ok]
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("scene", nargs="?", default=str(REPO / "scenes" / "animated.toml"))
    parser.add_argument("--frames", type=int, default=48)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--device", default=None)
    parser.add_argument("--width", type=int)
    parser.add_argument("--height", type=int)
    parser.add_argument("--samples", type=int)
    args = parser.parse_args()
    size = {k: getattr(args, k) for k in ("width", "height", "samples") if getattr(args, k)}
    scene = Path(args.scene)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        jobs = plan(scene, out, args.frames, size)
        tiny = plan(scene, out, args.frames, {"width": 1, "height": 1})
        size = jobs[0].static_scene().render
        print(f"{scene.name}: {len(jobs)} frames of {size.width}x{size.height}, "
              f"{size.samples} spp; median of {args.repeat} runs")
        local = [timed_local(jobs, args.device) for _ in range(args.repeat)]
        local_tiny = [timed_local(tiny, args.device) for _ in range(args.repeat)]
        rows = [("one process", statistics.median(local), statistics.median(local_tiny), 0.0)]
        for workers in (1, 2):
            start = time.perf_counter()
            with connect(workers=workers) as client:
                startup = time.perf_counter() - start
                walls = [timed_cluster(jobs, client, args.device) for _ in range(args.repeat)]
                tinies = [timed_cluster(tiny, client, args.device) for _ in range(args.repeat)]
            rows.append((f"{workers} Dask worker{'s' * (workers > 1)}", statistics.median(walls),
                         statistics.median(tinies), startup))
        print(f"{'':<16} {'frames/s':>9} {'s/frame':>9} {'1x1 s/task':>11} {'start s':>8}")
        for name, wall, tiny_wall, startup in rows:
            print(f"{name:<16} {len(jobs) / wall:>9.1f} {wall / len(jobs):>9.4f} "
                  f"{tiny_wall / len(tiny):>11.4f} {startup:>8.1f}")
        one = rows[1][2] / len(tiny) - rows[0][2] / len(tiny)
        print(f"Dask's overhead per task (1 worker, 1x1 frames): {one * 1e3:.1f} ms")


if __name__ == "__main__":
    main()
