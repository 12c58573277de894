"""A device that cannot render is found, said and left out (device_probe.py,
usable.py). Where every device works (the wheel's PoCL on a CPU its LLVM
knows), PYCL_RENDER_FAIL_PROBE breaks one on purpose: its probe then fails
to compile, as the wheel's PoCL 3.0 does on AMD Zen 4 and 5."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from types import SimpleNamespace

import pytest
from conftest import ALL_DEVICES, DEVICES, SCENES, requires_device

from pycl_render.errors import BuildError, UserError
from pycl_render.opencl import calibration
from pycl_render.opencl import probe as device_probe
from pycl_render.opencl.probe import Health
from pycl_render.opencl.program import failure_reason

# The log the wheel's PoCL 3.0 (LLVM 14) gives for every build on a Zen 5.
POCL_ZEN5_LOG = """Build on <pyopencl.Device 'pthread-AMD EPYC 9R45' on 'Portable Computing':

error: unknown target CPU 'generic'
note: valid target CPU values are: nocona, core2, penryn, bonnell, atom, silvermont, slm
(options: -I /root/.cache/pocl/kcache/tempfile_x.cl)
(source saved as /tmp/dummy.cl)"""


def fake_device(version="OpenCL 3.0 PoCL 3.0-rc2  Linux, Release, RELOC, LLVM 14.0.6, SLEEF"):
    return SimpleNamespace(platform=SimpleNamespace(name="Portable Computing Language",
                                                    version=version),
                           name="pthread-AMD EPYC", driver_version="3.0-rc2")


def test_the_unknown_cpu_failure_is_said_in_words():
    assert failure_reason(fake_device(), POCL_ZEN5_LOG) == (
        "PoCL 3.0 (LLVM 14) cannot compile for this CPU (\"unknown target CPU 'generic'\")")


def test_another_failure_gives_the_compilers_first_error_without_its_temporary_file():
    log = ("Build on <device>:\n/root/.cache/pocl/kcache/tempfile_V0VsG3.cl:13:2: error: "
           "use of undeclared identifier 'x'\n  x = 1;\n  ^\n")
    assert failure_reason(fake_device(), log) == (
        "its compiler fails: use of undeclared identifier 'x'")


def run_cli(*args, env=None, timeout=300):
    return subprocess.run([sys.executable, "-m", "pycl_render", *args], capture_output=True,
                          text=True, timeout=timeout, env={**os.environ, **(env or {})})


def broken_one():
    """The last usable device, to break on purpose (another may stay usable)."""
    return DEVICES[-1]


@requires_device
def test_a_broken_device_is_listed_with_its_reason_in_two_lines():
    spec = broken_one()
    proc = run_cli("devices", env={device_probe.FAIL_ENV: spec})
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    at = next(i for i, line in enumerate(lines) if line[2:].startswith(f"{spec} "))
    assert "compute units" in lines[at] and not lines[at].startswith("*")
    assert lines[at + 1].strip().startswith("unusable: its compiler fails: ")
    assert "probe failed on purpose" in lines[at + 1]
    assert "pip install 'pycl-render[intel]'" in lines[at + 1]  # and what fixes it
    # every other device renders: its one line, no "unusable"
    assert sum("unusable:" in line for line in lines) == 1
    assert "traceback" not in proc.stderr.lower()


@requires_device
def test_naming_a_broken_device_is_one_line_and_exit_2_with_no_output(tmp_path):
    spec = broken_one()
    out = tmp_path / "x.png"
    env = {device_probe.FAIL_ENV: spec}
    proc = run_cli("render", str(SCENES / "showcase.toml"), "-o", str(out), "--device", spec,
                   env=env)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1, proc.stderr
    assert f"--device {spec}: " in proc.stderr and "cannot render: its compiler fails" in \
        proc.stderr and "clBuildProgram" not in proc.stderr
    assert not out.exists()
    # PYOPENCL_CTX names it: the same, naming the variable
    proc = run_cli("render", str(SCENES / "showcase.toml"), "-o", str(out),
                   env={**env, "PYOPENCL_CTX": spec})
    assert proc.returncode == 2 and proc.stderr.startswith(f"pycl-render: PYOPENCL_CTX {spec}: ")
    # --verbose (or PYCL_RENDER_VERBOSE=1) adds the compiler's log and the options
    for extra_args, extra_env in ((["--verbose"], {}), ([], {"PYCL_RENDER_VERBOSE": "1"})):
        proc = run_cli("render", str(SCENES / "showcase.toml"), "-o", str(out), "--device",
                       spec, *extra_args, env={**env, **extra_env})
        assert proc.returncode == 2 and proc.stderr.count("\n") > 3
        assert "options: -cl-std=CL1.2" in proc.stderr and "PR_PROBE_FAIL" in proc.stderr
    assert not out.exists()


@requires_device
@pytest.mark.skipif(len(DEVICES) < 2, reason="needs two usable devices: one stays usable")
def test_the_default_choice_leaves_a_broken_device_out(tmp_path):
    spec = broken_one()
    proc = run_cli("render", str(SCENES / "showcase.toml"), "-o", str(tmp_path / "x.png"),
                   "--width", "32", "--height", "18", "--timings", str(tmp_path / "t.json"),
                   env={device_probe.FAIL_ENV: spec})
    assert proc.returncode == 0, proc.stderr
    proc = run_cli("devices", env={device_probe.FAIL_ENV: spec})
    assert f"* default {spec}:" not in proc.stdout and "* default " in proc.stdout


@requires_device
def test_no_usable_device_is_one_line_naming_what_was_found_and_what_to_install(tmp_path):
    out = tmp_path / "x.png"
    proc = run_cli("render", str(SCENES / "showcase.toml"), "-o", str(out),
                   env={device_probe.FAIL_ENV: ",".join(ALL_DEVICES)})
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert proc.stderr.startswith("pycl-render: no OpenCL device here can render (")
    assert all(f"{spec} " in proc.stderr for spec in ALL_DEVICES)
    assert "pip install 'pycl-render[intel]'" in proc.stderr and not out.exists()


@pytest.fixture
def probe_cache(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setattr(device_probe, "_answers", {})
    return tmp_path / "pycl-render" / "devices.json"


@requires_device
def test_a_probe_runs_once_per_device_and_driver_then_is_remembered(probe_cache, monkeypatch):
    from pycl_render.opencl.devices import all_devices

    p, d, device = next(e for e in all_devices() if f"{e[0]}:{e[1]}" == DEVICES[0])
    assert device_probe.health_of([(DEVICES[0], device)]) == [Health(True)]
    saved = json.loads(probe_cache.read_text())
    key = device_probe.probe_key(DEVICES[0], device)
    assert saved[key]["usable"] is True and device.driver_version.strip() in key
    # another process (a fresh memory) reads the file and probes nothing
    monkeypatch.setattr(device_probe, "_answers", {})
    monkeypatch.setattr(device_probe, "_probe_in_child",
                        lambda *a: pytest.fail("probed again though remembered"))
    assert device_probe.health_of([(DEVICES[0], device)]) == [Health(True)]
    # an answer remembered as unusable is believed too (it names its reason)
    saved[key] = {"usable": False, "reason": "remembered reason", "log": "the log"}
    probe_cache.write_text(json.dumps(saved))
    monkeypatch.setattr(device_probe, "_answers", {})
    assert device_probe.health_of([(DEVICES[0], device)])[0].reason == "remembered reason"


@requires_device
def test_a_probe_ahead_is_the_one_the_device_choice_then_uses(probe_cache, monkeypatch):
    # render starts the probe while it loads its scenes; choosing the device
    # afterwards waits for that probe, and probes nothing itself.
    from pycl_render.opencl import choice

    probed = []
    real_child = device_probe._probe_in_child
    monkeypatch.setattr(device_probe, "_probe_in_child",
                        lambda spec, device: probed.append(spec) or real_child(spec, device))
    choice.probe_ahead(DEVICES[0]).join(timeout=120)
    assert probed == [DEVICES[0]] and probe_cache.exists()
    assert choice.device_candidates(DEVICES[0])
    assert probed == [DEVICES[0]]
    # a spec that names no device is the later call's one-line error, not the thread's
    choice.probe_ahead("99:99").join(timeout=60)
    with pytest.raises(UserError, match="no OpenCL device 99:99"):
        choice.device_candidates("99:99")


def test_a_probe_that_crashes_or_hangs_is_unusable_not_fatal(monkeypatch):
    crash = subprocess.Popen([sys.executable, "-c", "import os, sys; "
                              "print('driver: something broke', file=sys.stderr); os.abort()"],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    health = device_probe._answer(crash)
    assert not health.usable and health.reason.startswith("the driver crashed while probing "
                                                          "(signal 6: driver: something broke")
    monkeypatch.setattr(device_probe, "PROBE_TIMEOUT_S", 0.5)
    hang = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    health = device_probe._answer(hang)
    assert not health.usable and "did not answer the probe within 0.5 s" in health.reason
    assert hang.poll() is not None  # killed, not left behind


def test_calibration_leaves_out_a_device_that_fails_its_first_render(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    broken, slow, fast = (SimpleNamespace(platform=SimpleNamespace(name="CL", version=v),
                                          name="cpu", driver_version=v) for v in "abc")
    seconds = {id(slow): 0.2, id(fast): 0.1}

    def make_timer(device):
        def timer():
            if device is broken:
                raise BuildError("broken: building render.cl failed: its compiler fails: x")
            return seconds[id(device)]
        return timer

    best, by_device = calibration.fastest_with_seconds([broken, slow, fast], make_timer)
    assert best is fast and by_device[calibration.signature(broken)] is None
    # remembered with the failure, and read back
    assert calibration.cached_calibration([broken, slow, fast])["fastest"] == \
        calibration.signature(fast)
    other = SimpleNamespace(platform=broken.platform, name="other", driver_version="d")
    with pytest.raises(BuildError):  # every device failing: the failure is raised
        calibration.fastest_with_seconds([broken, other], lambda device: make_timer(broken))


@requires_device
def test_the_suite_runs_and_skips_a_broken_device_with_its_reason(tmp_path):
    """The quick start's test command on a machine with a device that cannot
    render (the wheel's PoCL on a Zen 5): what needs a device runs on the
    usable ones and skips the broken one, saying why in the summary."""
    spec = broken_one()
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-n", "0",
         "tests/kernels_vs_reference/test_closed_form.py",
         "tests/cli/test_cli.py::test_devices_lists_every_device"],
        capture_output=True, text=True, timeout=600, cwd=SCENES.parent,
        env={**os.environ, device_probe.FAIL_ENV: spec})
    assert proc.returncode == 0, proc.stdout[-3000:]
    assert f"device {spec} cannot render: its compiler fails" in proc.stdout
    assert "SKIPPED" in proc.stdout and " passed" in proc.stdout
