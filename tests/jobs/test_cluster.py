"""Batches on a Dask cluster: a LocalCluster of 2 worker
processes renders an animation, one worker is killed mid-run, and every
frame still arrives exactly once, bit for bit the local render's."""

from __future__ import annotations

import collections
import os
import signal
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from conftest import DEVICES, SCENES, requires_device
from distributed import Client, LocalCluster

from pycl_render import UserError
from pycl_render.cli import main
from pycl_render.jobs import cluster
from pycl_render.jobs.loop import plan_batch

SMALL = ["--width", "48", "--height", "36"]


def local_frames(tmp_path, scene) -> dict[str, np.ndarray]:
    out = tmp_path / "local"
    assert main(["render", str(scene), "-o", str(out), "--format", "npy", "-q", "--device",
                 DEVICES[0], *SMALL]) == 0
    return {p.name: np.load(p) for p in out.glob("*.npy")}


@requires_device
def test_a_worker_killed_mid_run_loses_no_frame(tmp_path, monkeypatch):
    scene = tmp_path / "orbit.toml"  # 40 frames, 4 samples: tasks in flight when the kill comes
    scene.write_text((SCENES / "animated.toml").read_text().replace("frames = 12", "frames = 40"))
    cluster_write = cluster.write_image
    # A kill can land just after the worker's frame finished (no task is
    # then lost: nothing to retry); up to three runs, until one lands mid-frame.
    for attempt in range(3):
        out = tmp_path / f"out{attempt}"
        jobs = plan_batch([scene], out, {"width": 48, "height": 36, "samples": 4},
                          fmt=".npy").jobs
        written = collections.Counter()

        def counting_write(path, *args, written=written, **kwargs):
            written[path.name] += 1
            cluster_write(path, *args, **kwargs)

        monkeypatch.setattr(cluster, "write_image", counting_write)
        killed, retried = [], []
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                          dashboard_address=None) as local, Client(local) as client:
            pids = client.run(os.getpid)  # worker address -> its process

            def lost_tasks(dask_scheduler):  # tasks that were running on a worker that died
                return sum(1 for task in dask_scheduler.tasks.values() if task.suspicious)

            def progress(done, total, result, client=client, pids=pids, killed=killed,
                         retried=retried):
                if done >= 3 and not killed:
                    busy = [w for w, keys in client.processing().items() if keys and w in pids]
                    if busy:  # kill a worker in the middle of a frame
                        killed.append(busy[0])
                        os.kill(pids[busy[0]], signal.SIGKILL)
                elif killed:  # seen while the retried task is still held (it is released once done)
                    retried.append(client.run_on_scheduler(lost_tasks))

            results = cluster.run_on_cluster(jobs, client, DEVICES[0], progress=progress)
        assert killed and all(r.ok for r in results), [r.error for r in results if not r.ok]
        assert sorted(r.job.frame for r in results) == list(range(1, 41))
        assert set(written.values()) == {1} and len(written) == 40  # each frame written once
        if max(retried, default=0) >= 1:
            break
    assert max(retried, default=0) >= 1  # the frame it was rendering ran again elsewhere
    reference = tmp_path / "reference"
    assert main(["render", str(scene), "-o", str(reference), "--format", "npy", "-q",
                 "--device", DEVICES[0], *SMALL, "--samples", "4"]) == 0
    for path in reference.glob("*.npy"):
        np.testing.assert_array_equal(np.load(out / path.name), np.load(path))
    assert not [p for p in out.iterdir() if p.suffix == ".tmp"]


# Writes an output's temporary file as a run does, then holds it (a run
# still writing) or dies without removing it (a run killed).
WRITER = """
import os, sys, time
from pathlib import Path
from pycl_render.output.atomic import create_temporary
fd, tmp = create_temporary(Path(sys.argv[1]))
past = time.time() - 60
os.utime(tmp, (past, past))
print(tmp, flush=True)
if sys.argv[2] == "hold":
    time.sleep(120)
os._exit(0)
"""


@requires_device
def test_workers_write_to_a_shared_directory(tmp_path, capsys):
    out = tmp_path / "shared"
    out.mkdir()
    # Another run's file in progress, and what a killed run left: only the latter goes.
    other_run = subprocess.Popen([sys.executable, "-c", WRITER, str(out / "animated_0001.npy"),
                                  "hold"], stdout=subprocess.PIPE, text=True)
    in_progress = other_run.stdout.readline().strip()
    left = subprocess.run([sys.executable, "-c", WRITER, str(out / "animated_0002.npy"), "exit"],
                          capture_output=True, text=True, check=True).stdout.strip()
    try:
        assert main(["render", str(SCENES / "animated.toml"), "-o", str(out), "--format", "npy",
                     "--workers", "2", "--shared-output", "--device", DEVICES[0], *SMALL]) == 0
        assert os.path.exists(in_progress) and not os.path.exists(left)
    finally:
        other_run.kill()
        other_run.wait(timeout=30)
    os.unlink(in_progress)
    captured = capsys.readouterr()
    assert len(captured.out.splitlines()) == 12 and "12 rendered, 0 failed" in captured.err
    local = local_frames(tmp_path, SCENES / "animated.toml")
    assert sorted(p.name for p in out.glob("*.npy")) == sorted(local)
    for name, image in local.items():
        np.testing.assert_array_equal(np.load(out / name), image)
        camera = name.replace(".npy", ".camera.json")  # the workers wrote it beside the image
        assert (out / camera).read_text() == (tmp_path / "local" / camera).read_text()
    # A second run replaces the images, as on one machine (not keeps the old ones).
    assert main(["render", str(SCENES / "animated.toml"), "-o", str(out), "--format", "npy",
                 "--workers", "2", "--shared-output", "--device", DEVICES[0], "--width", "8",
                 "--height", "4", "-q"]) == 0
    assert {np.load(p).shape for p in out.glob("*.npy")} == {(4, 8, 3)}


@requires_device
def test_the_plain_cli_does_not_import_dask(tmp_path):
    script = ("import sys; from pycl_render.cli import main; "
              f"main(['render', {str(SCENES / 'showcase.toml')!r}, '-o', "
              f"{str(tmp_path / 'x.png')!r}, '--width', '8', '--height', '6', '-q']); "
              "print('distributed' in sys.modules, 'dask' in sys.modules)")
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=120, check=True)
    assert proc.stdout.split() == ["False", "False"]


def test_without_dask_the_cluster_options_say_how_to_install_it(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import fails
    assert main(["render", str(SCENES / "showcase.toml"), "-o", str(tmp_path / "x"),
                 "--workers", "2"]) == 2
    assert capsys.readouterr().err.strip().endswith(
        "--scheduler and --workers need Dask: pip install 'pycl-render[distributed]'")
    assert not (tmp_path / "x").exists()


@requires_device
def test_render_on_a_running_cluster_by_its_address(tmp_path, capsys, monkeypatch):
    passes = ["--passes", "depth,object"]
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                      dashboard_address=":0") as running:
        out = tmp_path / "frames"
        assert main(["render", str(SCENES / "animated.toml"), "-o", str(out), "--frames", "1-3",
                     "--scheduler", running.scheduler_address, "--device", DEVICES[0],
                     *SMALL, *passes]) == 0
    beside = (".camera.json", ".depth.npy", ".object.npy", ".png")  # sent back with the image
    assert sorted(p.name for p in out.iterdir()) == \
        [f"animated_000{i}{end}" for i in (1, 2, 3) for end in beside]
    assert "3 rendered, 0 failed" in capsys.readouterr().err
    local = tmp_path / "local"
    assert main(["render", str(SCENES / "animated.toml"), "-o", str(local), "--frames", "1-3",
                 "--device", DEVICES[0], "-q", *SMALL, *passes]) == 0
    for path in local.iterdir():
        assert path.read_bytes() == (out / path.name).read_bytes(), path.name
    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT", "1s")
    assert main(["render", str(SCENES / "animated.toml"), "-o", str(out),
                 "--scheduler", "tcp://127.0.0.1:9"]) == 2  # nobody listens there
    assert "--scheduler tcp://127.0.0.1:9: cannot connect" in capsys.readouterr().err


@pytest.mark.slow
@requires_device
def test_a_lone_worker_killed_mid_frame_loses_no_frame(tmp_path):
    # With one worker the scene's data dies with it and Dask cancels every
    # frame left: they are submitted again, to the worker its nanny restarts.
    jobs = plan_batch([SCENES / "animated.toml"], tmp_path / "out",
                      {"width": 48, "height": 36, "samples": 4}, fmt=".npy").jobs
    killed = []
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                      dashboard_address=None) as local, Client(local) as client:
        pids = client.run(os.getpid)

        def progress(done, total, result):
            if done >= 2 and not killed:
                busy = [w for w, keys in client.processing().items() if keys and w in pids]
                if busy:
                    killed.append(busy[0])
                    os.kill(pids[busy[0]], signal.SIGKILL)

        results = cluster.run_on_cluster(jobs, client, DEVICES[0], progress=progress)
    assert killed and all(r.ok for r in results), [r.error for r in results if not r.ok][:1]
    assert sorted(r.job.frame for r in results) == list(range(1, 13))
    assert len(list((tmp_path / "out").glob("*.npy"))) == 12


@requires_device
def test_max_memory_applies_on_the_workers_too(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["render", str(SCENES / "animated.toml"), "-o", str(out), "--workers", "1",
                 "--max-memory", "1K", "--device", DEVICES[0], *SMALL]) == 2
    err = capsys.readouterr().err
    assert err.count("more than --max-memory 0.0 MiB") == 12, err
    assert "0 rendered, 12 failed" in err and not out.exists()  # no folder for a refusal


@pytest.mark.parametrize("address, message", [
    ("garbage", "not HOST:PORT"), ("tcp://", "not HOST:PORT"), (" ", "needs the scheduler's"),
    ("inproc://x", "exists only inside the process that made it"),
    ("http://example.org:80", "unknown scheme 'http'"), ("tcp://[::1", "not HOST:PORT"),
    ("tcp://host:0", "the port must be a number in \\[1, 65535\\]"),
    ("tcp://host:99999", "the port must be"), ("tcp://host:8\u00b2", "the port must be"),
    ("tcp://a b:1", "no host name")])
def test_scheduler_addresses_dask_cannot_dial_are_one_line(address, message):
    with pytest.raises(UserError, match=message):
        cluster.check_address(address)


def test_tls_without_certificates_is_one_line(monkeypatch):
    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT", "1s")
    with pytest.raises(UserError, match="tls:// needs Dask's TLS settings"):
        cluster.connect("tls://127.0.0.1:1")


def listener(answer: bytes | None):
    """A local server that accepts connections and sends `answer` (None:
    nothing, ever), until the test ends."""
    server = socket.create_server(("127.0.0.1", 0))
    held = []

    def serve():
        while True:
            try:
                conn, _ = server.accept()
            except OSError:
                return
            held.append(conn)
            if answer is not None:
                conn.sendall(answer)

    threading.Thread(target=serve, daemon=True).start()
    return server, held


@pytest.mark.parametrize("answer, message", [
    (b"HTTP/1.1 200 OK\r\nContent-Length: 5\r\n\r\nhello" * 3,
     "does not answer as a Dask scheduler does"),
    (None, "accepts connections but sent no Dask handshake in 1.5 s")])
def test_a_server_that_is_no_scheduler_is_one_line_in_bounded_time(monkeypatch, answer, message):
    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT", "1s")
    monkeypatch.setattr(cluster, "HANDSHAKE_S", 0.5)
    server, held = listener(answer)
    address = f"tcp://127.0.0.1:{server.getsockname()[1]}"
    started = time.perf_counter()
    try:
        with pytest.raises(UserError, match=message):
            cluster.connect(address)
    finally:
        server.close()
        for conn in held:
            conn.close()
    assert time.perf_counter() - started < 5
