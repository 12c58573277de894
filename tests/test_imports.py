"""Dependencies inside the package point one way. The subpackages are
layers (LAYERS, bottom first): a module imports only from its own layer and
those below it, and no module imports one that (directly or not) imports it
back, at any level (function-level imports count too). The leaves import
nothing of the package, only opencl/ imports pyopencl, and `import
pycl_render` imports no OpenCL."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "pycl_render"


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def package_imports(path: Path) -> set[str]:
    """The package's modules that `path` imports, anywhere in it."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.startswith("pycl_render"))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if not target.startswith("pycl_render"):
                continue
            for alias in node.names:  # `from . import bvh`: the module pycl_render.kernel.bvh
                sub = f"{target}.{alias.name}"
                out.add(sub if (PACKAGE.parent / (sub.replace(".", "/") + ".py")).is_file()
                        or (PACKAGE.parent / sub.replace(".", "/")).is_dir() else target)
    out.discard(name)
    return out


def imports_of(path: Path, top: str) -> bool:
    """Whether `path` imports the top-level package `top`, anywhere in it."""
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import) and any(a.name.split(".")[0] == top for a in node.names):
            return True
        if isinstance(node, ast.ImportFrom) and not node.level and \
                (node.module or "").split(".")[0] == top:
            return True
    return False


def graph() -> dict[str, set[str]]:
    modules = {module_name(p): p for p in PACKAGE.rglob("*.py")}
    return {name: {t for t in package_imports(path) if t in modules}
            for name, path in modules.items()}


def test_no_import_cycles():
    edges = graph()
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node):
        state[node] = 1
        stack.append(node)
        for nxt in sorted(edges[node]):
            if state.get(nxt) == 1:
                cycle = stack[stack.index(nxt):] + [nxt]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if nxt not in state:
                visit(nxt)
        stack.pop()
        state[node] = 2

    for node in sorted(edges):
        if node not in state:
            visit(node)


def test_leaf_modules_import_nothing_of_the_package():
    edges = graph()
    for leaf in ("pycl_render.errors", "pycl_render.constants", "pycl_render.geometry",
                 "pycl_render.operations", "pycl_render.resources", "pycl_render.limits",
                 "pycl_render.text", "pycl_render.scene.animation",
                 "pycl_render.kernel.layout"):
        assert edges[leaf] == set(), (leaf, edges[leaf])


def test_the_checker_sees_a_cycle(tmp_path, monkeypatch):
    # The test above must be able to fail: a module importing its importer.
    fake = tmp_path / "pycl_render"
    fake.mkdir()
    (fake / "__init__.py").write_text("")
    (fake / "a.py").write_text("from . import b\n")
    (fake / "b.py").write_text("def f():\n    from .a import g\n")
    monkeypatch.setattr(sys.modules[__name__], "PACKAGE", fake)
    with pytest.raises(AssertionError, match="import cycle"):
        test_no_import_cycles()


# The layers, bottom first: the modules at the package's top level (leaves
# and small shared helpers), then each subpackage. A layer may import from
# itself and the layers before it; "pycl_render" (its __init__ and
# __main__) sits on top of all.
LAYERS = ("base", "meshes", "scene", "kernel", "output", "reference", "opencl", "jobs", "tools",
          "cli", "pycl_render")


def layer_of(module: str) -> str:
    parts = module.split(".")
    if len(parts) == 1 or parts[1] in ("__main__",):
        return "pycl_render"
    if (PACKAGE / parts[1]).is_dir():
        return parts[1]
    return "base"


def test_every_subpackage_is_a_layer():
    folders = {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").is_file()}
    assert folders == set(LAYERS) - {"base", "pycl_render"}


def test_layers_import_only_from_below():
    rank = {name: i for i, name in enumerate(LAYERS)}
    wrong = [f"{module} ({layer_of(module)}) imports {target} ({layer_of(target)})"
             for module, targets in graph().items() for target in sorted(targets)
             if rank[layer_of(target)] > rank[layer_of(module)]]
    assert not wrong, "\n".join(wrong)


def test_the_layer_check_can_fail(monkeypatch):
    edges = graph()
    edges["pycl_render.meshes.load"] = {"pycl_render.scene.model"}
    monkeypatch.setattr(sys.modules[__name__], "graph", lambda: edges)
    with pytest.raises(AssertionError, match="meshes.load .meshes. imports pycl_render.scene"):
        test_layers_import_only_from_below()


def test_only_the_opencl_layer_imports_pyopencl():
    importers = {module_name(p) for p in PACKAGE.rglob("*.py") if imports_of(p, "pyopencl")}
    assert importers and all(layer_of(m) == "opencl" for m in importers), sorted(importers)


def test_importing_the_package_imports_no_opencl():
    # A fresh interpreter: the scene API and the reference load without a device.
    code = ("import sys, pycl_render\n"
            "from pycl_render import Scene, SceneError, UserError, load_scene, scene_from_dict\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] == 'pyopencl'"
            " or m.startswith('pycl_render.opencl')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=PACKAGE.parent).stdout
    assert out.strip() == "[]"
