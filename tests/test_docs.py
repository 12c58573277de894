"""The documentation cannot drift from the code: every command-line option
is explained in the hand-written guide, every key of the [render] and
[camera] tables in the scene format, every environment variable the code
reads on the environment page, and the site builds strictly (as CI builds
it) with every option and every settings field in its pages."""

from __future__ import annotations

import dataclasses
import re
import subprocess
import sys

import pytest
from conftest import REPO

from pycl_render.cli import parser
from pycl_render.scene.model import Camera
from pycl_render.scene.settings import RenderSettings

DOCS = REPO / "docs"
GUIDE = [DOCS / "install.md", *sorted((DOCS / "guide").glob("*.md"))]


def options() -> dict[str, set[str]]:
    """Every option string of every command (and of the command itself)."""
    top = parser()
    out = {"pycl-render": {s for a in top._actions for s in a.option_strings} - {"-h", "--help"}}
    (sub,) = [a for a in top._actions if a.choices and isinstance(a.choices, dict)]
    for name, command in sub.choices.items():
        out[name] = {s for a in command._actions for s in a.option_strings} - {"-h", "--help"}
    return out


def test_every_option_of_every_command_is_in_the_guide():
    text = "\n".join(page.read_text() for page in GUIDE)
    missing = {name: sorted(o for o in opts if not re.search(rf"`[^`]*{re.escape(o)}\b", text))
               for name, opts in options().items()}
    assert not any(missing.values()), {k: v for k, v in missing.items() if v}


def test_every_render_and_camera_key_is_in_the_scene_format():
    text = (DOCS / "scene-format.md").read_text()
    render = text[text.index("[render]"):text.index("[camera]")]
    camera = text[text.index("[camera]"):text.index("[ambient]")]
    for name in (f.name for f in dataclasses.fields(RenderSettings)):
        assert re.search(rf"^{name}\s*=", render, re.M), f"render.{name}"
    for name in ("position", "look_at", "up", "fov", "fit", "fit_margin"):
        assert re.search(rf"^{name}\s*=", camera, re.M), f"camera.{name}"
    for name in (f.name for f in dataclasses.fields(Camera)):
        assert f"`{name}`" in text, f"Scene.camera.{name}"


def test_every_environment_variable_the_code_reads_is_documented():
    sources = "\n".join(p.read_text() for p in (REPO / "pycl_render").rglob("*.py"))
    sources += (REPO / "tests" / "conftest.py").read_text()
    named = set(re.findall(r"\"((?:PYCL_RENDER|PYOPENCL|POCL|OCL_ICD)_[A-Z_]+)\"", sources))
    assert {"PYCL_RENDER_ALLOW_PATHS", "PYCL_RENDER_MAX_MEMORY", "PYOPENCL_CTX"} <= named
    page = (DOCS / "reference" / "environment.md").read_text()
    documented = set(re.findall(r"^```\{envvar\} (\S+)$", page, re.M))
    assert named - documented == set()


@pytest.mark.slow
def test_the_site_builds_strictly_with_every_option_and_field(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "sphinx", "-q", "-W", "--keep-going", "-n",
                           "-b", "html", str(DOCS), str(tmp_path)], capture_output=True,
                          text=True)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    pages = "\n".join(p.read_text(errors="replace") for p in tmp_path.rglob("*.html"))
    text = re.sub(r"<[^>]+>", "", pages).replace("&#8212;", "--").replace("\u2011", "-")
    for name, opts in options().items():
        for option in opts:
            assert option in text, (name, option)
    for field in (*dataclasses.fields(RenderSettings), *dataclasses.fields(Camera)):
        assert field.name in text, field.name
