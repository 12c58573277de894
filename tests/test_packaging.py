"""The wheel holds what the checkout has: every subpackage, every module
and every kernel source (setuptools is given the packages by name, so a new
subpackage left out of pyproject.toml would install without it)."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile

import pytest
from conftest import REPO

PACKAGE = REPO / "pycl_render"


@pytest.mark.slow
def test_the_wheel_holds_every_subpackage_and_the_kernels(tmp_path):
    source = tmp_path / "source"
    source.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(REPO / name, source / name)
    for folder in ("pycl_render", "kernels"):
        shutil.copytree(REPO / folder, source / folder,
                        ignore=shutil.ignore_patterns("__pycache__"))
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w",
                           str(tmp_path / "dist"), str(source)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    (wheel,) = (tmp_path / "dist").glob("pycl_render-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())

    modules = {p.relative_to(REPO).as_posix() for p in PACKAGE.rglob("*.py")}
    kernels = {f"pycl_render/kernels/{p.name}" for p in (REPO / "kernels").iterdir()
               if p.suffix in (".cl", ".h")}
    assert modules - names == set()
    assert kernels - names == set()
    packages = {n.rpartition("/")[0] for n in names if n.endswith("/__init__.py")}
    folders = {p.parent.relative_to(REPO).as_posix() for p in PACKAGE.rglob("__init__.py")}
    assert packages == folders
    assert {n for n in names if n.startswith("pycl_render/kernels/")} == kernels
