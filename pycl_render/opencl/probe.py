"""Whether each OpenCL device can render: probed once, remembered, said.

One broken device must not take the others down (the wheel's PoCL 3.0 on
a CPU its LLVM 14 does not know fails every build with "unknown target CPU
'generic'"). So every device is probed before anything uses it: a child
process builds kernels/device_probe.cl (the kernels' own header and
intersection code, the render's build options) and launches it on one
packet whose answers are known. In a child, so that a driver that aborts,
crashes or hangs takes only the child with it. The answer is remembered in
~/.cache/pycl-render/devices.json per device, driver and kernel sources:
a machine probes each device once, and again after an upgrade of either.

PYCL_RENDER_FAIL_PROBE (a comma-separated list of `P:D` specs or
substrings of the device's signature) makes those devices fail their probe
on purpose, with a compile error, so that the path of an unusable device
is tested where every device works (tests/opencl/test_device_probe.py).
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pyopencl as cl

from ..errors import BuildError
from ..kernel.features import Features
from .devices import all_devices, build_options, packet_lanes, signature
from .program import build_program, failure_reason, source_hash

FAIL_ENV = "PYCL_RENDER_FAIL_PROBE"
PROBE_VERSION = 1       # bumped when the probe changes: older answers are probed anew
PROBE_TIMEOUT_S = 180   # a child that has not answered by then: the driver hangs
LOG_LIMIT = 20_000      # characters of a failed build's log kept for --verbose

INSTALL_HINT = ("another OpenCL runtime: pip install 'pycl-render[intel]' (Intel's CPU "
                "runtime, x86-64 Linux) or apt-get install pocl-opencl-icd (Debian's PoCL 3.1)")


@dataclasses.dataclass(frozen=True)
class Health:
    usable: bool
    reason: str = ""   # one line, for an unusable device
    log: str = ""      # the compiler's log or the child's stderr, for --verbose


def fails_on_purpose(spec: str, device: cl.Device, environ=os.environ) -> bool:
    """Whether PYCL_RENDER_FAIL_PROBE names this device."""
    wanted = [w.strip() for w in environ.get(FAIL_ENV, "").split(",") if w.strip()]
    return any(w == spec or w.lower() in signature(device).lower() for w in wanted)


def probe_key(spec: str, device: cl.Device) -> str:
    failing = " | failing on purpose" if fails_on_purpose(spec, device) else ""
    return f"{signature(device)} | sources {source_hash()} | probe {PROBE_VERSION}{failing}"


def probe_here(device: cl.Device, fail: bool = False) -> Health:
    """Build and run the probe on `device` in this process."""
    lanes = packet_lanes(device, "fp32")
    features = Features(spheres=True, planes=False, triangles=False, smooth=False,
                        spot=False, directional=False, shadows=False,
                        bvh=False).for_device("packets", lanes)
    options = (features.build_options() + build_options(device)
               + (["-DPR_PROBE_FAIL=1"] if fail else []))
    try:
        context = cl.Context([device])
        queue = cl.CommandQueue(context)
    except cl.Error as exc:
        return Health(False, f"cannot create a context ({exc})")
    try:
        program = build_program(context, "device_probe.cl", options)
    except BuildError as exc:
        return Health(False, failure_reason(device, exc.detail), exc.detail[-LOG_LIMIT:])
    try:
        out = np.full(lanes + 1, np.nan, np.float32)
        buffer = cl.Buffer(context, cl.mem_flags.WRITE_ONLY, out.nbytes)
        program.pr_probe_device(queue, (1,), (1,), buffer)
        cl.enqueue_copy(queue, out, buffer)
        queue.finish()
    except cl.Error as exc:
        return Health(False, f"cannot run a kernel ({exc})")
    expected = np.array([i + 2.0 if i % 2 == 0 else -1.0 for i in range(lanes)] + [lanes // 2])
    if not np.array_equal(out, expected.astype(np.float32)):
        return Health(False, f"computes wrong answers (a probe packet gave {out.tolist()}, "
                             f"expected {expected.tolist()})")
    return Health(True)


def cache_file() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "pycl-render" / "devices.json"


def _read_cache() -> dict:
    try:
        cached = json.loads(cache_file().read_text())
    except (OSError, ValueError, RecursionError):
        return {}
    return cached if isinstance(cached, dict) else {}


def _from_json(entry) -> Health | None:
    if not (isinstance(entry, dict) and isinstance(entry.get("usable"), bool)):
        return None
    return Health(entry["usable"], str(entry.get("reason", "")), str(entry.get("log", "")))


def _write_cache(answers: dict[str, Health]) -> None:
    from ..output.atomic import atomic_write

    cached = _read_cache()
    cached.update({key: dataclasses.asdict(h) for key, h in answers.items()})
    text = json.dumps(cached, indent=2)
    try:  # atomically: a process starting meanwhile reads the old file or the new one
        path = cache_file()
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(path, lambda f: f.write(text.encode()))
    except OSError:
        pass  # a read-only home costs a probe per process


def _probe_in_child(spec: str, device: cl.Device) -> subprocess.Popen:
    command = [sys.executable, "-m", "pycl_render.opencl.probe", spec, signature(device)]
    if fails_on_purpose(spec, device):
        command.append("--fail")
    return subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            stdin=subprocess.DEVNULL)


def _answer(child: subprocess.Popen) -> Health:
    try:
        out, err = child.communicate(timeout=PROBE_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        child.kill()
        child.communicate()
        return Health(False, f"the driver did not answer the probe within {PROBE_TIMEOUT_S} s")
    try:
        return Health(**json.loads(out.strip().splitlines()[-1]))
    except (ValueError, IndexError, TypeError):
        last = next((line for line in reversed(err.splitlines()) if line.strip()), "")
        how = f"signal {-child.returncode}" if child.returncode < 0 else \
            f"exit status {child.returncode}"
        return Health(False, f"the driver crashed while probing ({how}"
                             + (f": {last.strip()[:160]}" if last else "") + ")",
                      err[-LOG_LIMIT:])


_answers: dict[str, Health] = {}   # this process's, by probe key
_lock = threading.Lock()


def health_of(devices: list[tuple[str, cl.Device]], fresh: bool = False) -> list[Health]:
    """The Health of each (spec, device): from this process's memory or
    the cache file, else probed (the devices not known yet in parallel
    children, then remembered). `fresh`: probe every one again."""
    keys = [probe_key(spec, device) for spec, device in devices]
    with _lock:
        if fresh:
            for key in keys:
                _answers.pop(key, None)
        elif any(key not in _answers for key in keys):
            cached = _read_cache()
            for key in keys:
                health = _answers.get(key) or _from_json(cached.get(key))
                if health is not None:
                    _answers[key] = health
        missing = [(key, spec, device) for key, (spec, device) in zip(keys, devices, strict=True)
                   if key not in _answers]
        if missing:
            children = [(key, _probe_in_child(spec, device)) for key, spec, device in missing]
            found = {key: _answer(child) for key, child in children}
            _answers.update(found)
            _write_cache(found)
        return [_answers[key] for key in keys]


def _main(argv: list[str]) -> int:
    """The child: probe device `P:D` (whose signature must be `argv[1]`:
    the parent's and the child's platforms must agree) and print its
    Health as one line of JSON."""
    spec, expected = argv[0], argv[1]
    fail = "--fail" in argv[2:]
    found = [d for p, i, d in all_devices() if f"{p}:{i}" == spec]
    if not found or signature(found[0]) != expected:
        health = Health(False, f"the probe's process found another device at {spec}")
    else:
        health = probe_here(found[0], fail)
    print(json.dumps(dataclasses.asdict(health)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
