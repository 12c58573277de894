"""Intel's pip-installed CPU runtime registered with the ICD loader
(runtimes.py): added through OCL_ICD_FILENAMES, never hiding a vendor the
system or the user registered."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from pycl_render.opencl import runtimes


@pytest.fixture
def installed(monkeypatch, tmp_path):
    """A fake installed runtime library, and no vendors folder."""
    library = tmp_path / "lib" / "libintelocl.so"
    library.parent.mkdir()
    library.write_bytes(b"")
    monkeypatch.setattr(runtimes, "installed_library",
                        lambda distribution, name: library if name == library.name else None)
    return library


def test_the_library_is_added_beside_what_the_user_set(installed, tmp_path):
    vendors = tmp_path / "vendors"
    vendors.mkdir()
    env = {runtimes.FILENAMES_ENV: "/opt/other/libOther.so", runtimes.VENDORS_ENV: str(vendors)}
    assert runtimes.register(env) == [installed]
    assert env[runtimes.FILENAMES_ENV] == f"/opt/other/libOther.so:{installed}"
    assert env[runtimes.VENDORS_ENV] == str(vendors)  # the user's vendors stay theirs
    assert runtimes.register(env) == []  # once: it is there now
    assert env[runtimes.FILENAMES_ENV].count("libintelocl.so") == 1


def test_a_runtime_the_vendors_folder_names_is_not_added_twice(installed, tmp_path):
    vendors = tmp_path / "vendors"
    vendors.mkdir()
    (vendors / "intel.icd").write_text("/opt/intel/oneapi/lib/libintelocl.so\n")
    env = {runtimes.VENDORS_ENV: str(vendors)}
    assert runtimes.register(env) == [] and runtimes.FILENAMES_ENV not in env


def test_opting_out_leaves_the_loader_alone(installed):
    env = {runtimes.OPT_OUT_ENV: "1"}
    assert runtimes.register(env) == [] and runtimes.FILENAMES_ENV not in env


def test_a_runtime_not_installed_is_not_registered():
    assert runtimes.installed_library("no-such-distribution-here", "libnothing.so") is None


INTEL = runtimes.installed_library("intel-opencl-rt", "libintelocl.so")


@pytest.mark.skipif(INTEL is None,
                    reason="intel-opencl-rt is not installed (pip install '.[intel]')")
def test_intels_runtime_is_listed_with_the_users_vendors_hidden(tmp_path):
    """What a user with OCL_ICD_VENDORS gets: that folder's vendors (none
    here, so not Debian's PoCL), the wheel's PoCL, and Intel's runtime,
    with its pip version in the devices list."""
    empty = tmp_path / "vendors"
    empty.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in (runtimes.FILENAMES_ENV,
                                                            "PYOPENCL_CTX")}
    env[runtimes.VENDORS_ENV] = str(empty)
    proc = subprocess.run([sys.executable, "-m", "pycl_render", "devices"], capture_output=True,
                          text=True, env=env, timeout=300, cwd=Path(__file__).parent)
    assert proc.returncode == 0, proc.stderr
    platforms = [line for line in proc.stdout.splitlines() if line.startswith("platform ")]
    assert any("Intel(R) OpenCL" in line for line in platforms)
    assert any("PoCL 3.0" in line for line in platforms)  # the wheel's, always
    assert not any("debian" in line.lower() for line in platforms)  # hidden, as asked
    version = runtimes.runtime_version()
    assert f"Intel OpenCL runtime {version}" in proc.stdout
