"""Sphinx configuration: Markdown pages (MyST), the furo theme, the Python
API from the package's docstrings, the CLI from its parser. Built strictly
in CI (python -m sphinx -W --keep-going -n -b html docs OUT), with no
network: no intersphinx, so references to other projects' types are plain
text (nitpick_ignore_regex)."""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # the checkout's package, installed or not
sys.path.insert(0, str(ROOT / "docs" / "_ext"))  # cli_parser, for the CLI page

import pycl_render  # noqa: E402

project = "pycl-render"
author = "the pycl-render developers"
copyright = "2026, the pycl-render developers"  # noqa: A001 - Sphinx's name
version = release = pycl_render.__version__

extensions = ["myst_parser", "sphinx.ext.autodoc", "sphinxarg.ext"]
source_suffix = {".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "_ext", "**/.*"]
myst_enable_extensions = ["colon_fence", "deflist"]
myst_heading_anchors = 3  # [text](page.md#a-heading) links to headings

html_theme = "furo"
html_title = f"pycl-render {release}"
html_static_path: list[str] = []

autodoc_default_options = {"members": True, "member-order": "bysource"}
autodoc_typehints = "description"
autodoc_class_signature = "separated"
# Types of NumPy, pyopencl and the standard library, and names the API's
# annotations use without exporting them, are not documented here.
nitpick_ignore_regex = [
    (r"py:(class|obj|data|exc)", r"(numpy|np|pyopencl|cl|pathlib|collections|typing|enum|"
                                 r"concurrent|threading|argparse|os)(\..*)?"),
    (r"py:(class|obj|data)", r"(Path|Callable|Any|Iterable|Vec3|Rows|StrEnum|ndarray|"
                             r"Device|Program|Buffer|Event|Context)"),
]
