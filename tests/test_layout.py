"""The C structs of kernels/common.h and the dtypes of layout.py agree on the device."""

import numpy as np
import pyopencl as cl
import pytest

from pycl_render.device import has_fp64
from pycl_render.features import Features
from pycl_render.layout import STRUCTS, struct_dtype
from pycl_render.program import build_program


def expected(precision: str) -> list[int]:
    out = []
    for name, fields in STRUCTS.items():
        dt = struct_dtype(name, precision)
        out.append(dt.itemsize)
        out.extend(dt.fields[f][1] for f, _ in fields)
    return out + [-1]


@pytest.mark.parametrize("precision", ["fp32", "fp64"])
def test_probe_matches_dtypes(renderer, precision):
    if precision == "fp64" and not has_fp64(renderer.device):
        pytest.fail("the test device lacks fp64; PoCL always has it")
    program = build_program(renderer.context, "probe.cl",
                            [*Features(precision=precision).build_options(), "-DPR_LANES=8"])
    want = expected(precision)
    out = np.full(len(want) + 8, -7, np.int32)
    mf = cl.mem_flags
    out_buf = cl.Buffer(renderer.context, mf.WRITE_ONLY, out.nbytes)
    base = cl.Buffer(renderer.context, mf.READ_ONLY, 4096)
    program.pr_probe_layout(renderer.queue, (1,), (1,), out_buf, base)
    cl.enqueue_copy(renderer.queue, out, out_buf)
    assert out[: len(want)].tolist() == want


def test_no_float3_sized_fields():
    # Every vector field is a real4: a 12-byte float3 dtype would silently
    # disagree with the device's 16-byte float3.
    kinds = {kind for fields in STRUCTS.values() for _, kind in fields}
    assert kinds <= {"real4", "real", "int", "float8", "int8"}
