"""The kernels are OpenCL C 1.2 only: no vendor
extension but cl_khr_fp64, no OpenCL 2.x feature, no work-group memory or
barriers (none measured to help), and fp64 code only where a build asks
for it (PR_FP64), so that an fp32 build runs on devices without fp64."""

from __future__ import annotations

import re

from pycl_render.opencl.program import kernel_dir

SOURCES = sorted(p for p in kernel_dir().iterdir() if p.suffix in (".cl", ".h"))
# OpenCL 2.x and beyond, and what a 1.2 device need not have.
LATER = ["__generic", "generic", "pipe", "enqueue_kernel", "get_default_queue", "ndrange_1D",
         "atomic_fetch_add", "atomic_load", "atomic_store", "atomic_int", "memory_order",
         "work_group_reduce", "work_group_broadcast", "sub_group", "get_sub_group_id",
         "__local", "local", "barrier", "mem_fence", "printf", "half"]


def code_lines(text: str) -> list[tuple[int, str]]:
    """(line number, code) with comments removed."""
    text = re.sub(r"/\*.*?\*/", lambda m: "\n" * m.group().count("\n"), text, flags=re.S)
    return [(n, re.sub(r"//.*", "", line)) for n, line in enumerate(text.splitlines(), 1)]


def fp64_regions(lines: list[tuple[int, str]]) -> list[tuple[int, str, bool]]:
    """(line, code, inside a branch that only a PR_FP64 build compiles)."""
    stack: list[bool] = []  # per open #if: whether this branch needs PR_FP64
    out = []
    for n, line in lines:
        directive = line.strip()
        if directive.startswith("#if"):
            stack.append(bool(re.fullmatch(r"#if\s+(defined\(__clang__\)\s*&&\s*)?PR_FP64\s*",
                                           directive)))
        elif directive.startswith("#else") or directive.startswith("#elif"):
            stack[-1] = False
        elif directive.startswith("#endif"):
            stack.pop()
        out.append((n, line, any(stack)))
    assert not stack
    return out


def test_fp64_only_where_a_build_asks_for_it():
    seen = 0
    for path in SOURCES:
        for n, line, fp64 in fp64_regions(code_lines(path.read_text())):
            if re.search(r"\bdouble\d*\b|cl_khr_fp64|__builtin_sqrt\b", line):
                seen += 1
                assert fp64, f"{path.name}:{n}: fp64 code outside #if PR_FP64: {line.strip()}"
    assert seen >= 5  # the check sees the typedefs and the pragma


def test_only_opencl_c_1_2():
    for path in SOURCES:
        for n, line in code_lines(path.read_text()):
            for word in LATER:
                assert not re.search(rf"\b{word}\b", line), f"{path.name}:{n}: {word}: {line}"
            pragma = re.search(r"#pragma\s+OPENCL\s+EXTENSION\s+(\w+)", line)
            assert pragma is None or pragma.group(1) == "cl_khr_fp64", f"{path.name}:{n}"


def test_the_checks_catch_what_they_look_for():
    bad = code_lines("#if PR_HAS_SPHERES\ndouble x;\n#else\n#endif\n")
    assert [fp64 for _, line, fp64 in fp64_regions(bad) if "double" in line] == [False]
    good = code_lines("#if PR_FP64\ndouble x;\n#else\nfloat x;\n#endif\n")
    assert [fp64 for _, line, fp64 in fp64_regions(good) if "double" in line] == [True]
    assert code_lines("a /* __local */ b // barrier")[0][1].split() == ["a", "b"]
