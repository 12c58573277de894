"""The C structs of kernels/common.h and the dtypes of layout.py agree on the device."""

import numpy as np
import pyopencl as cl
import pytest

from pycl_render.kernel.features import Features
from pycl_render.kernel.layout import STRUCTS, probe_expected, probe_fields, struct_dtype
from pycl_render.opencl.devices import has_fp64
from pycl_render.opencl.program import build_program


@pytest.mark.parametrize("precision", ["fp32", "fp64"])
def test_probe_matches_dtypes(renderer, precision):
    if precision == "fp64" and not has_fp64(renderer.device):
        pytest.fail("the test device lacks fp64; PoCL always has it")
    # The probe's field list is generated from STRUCTS: a field the C struct
    # lacks fails the build, one at another offset fails the comparison.
    options = [*Features(precision=precision, lanes=8).build_options(),
               f"-DPR_PROBE_FIELDS={probe_fields()}"]
    program = build_program(renderer.context, "probe.cl", options)
    want = [*probe_expected(precision), -1]
    out = np.full(len(want) + 8, -7, np.int32)
    mf = cl.mem_flags
    out_buf = cl.Buffer(renderer.context, mf.WRITE_ONLY, out.nbytes)
    base = cl.Buffer(renderer.context, mf.READ_ONLY, 4096)
    program.pr_probe_layout(renderer.queue, (1,), (1,), out_buf, base)
    cl.enqueue_copy(renderer.queue, out, out_buf)
    assert out[: len(want)].tolist() == want


def test_probe_fields_cover_every_struct_field():
    fields = probe_fields()
    assert " " not in fields  # it travels as one build option
    for name, members in STRUCTS.items():
        assert f"PR_SIZE({name});" in fields
        for member, _ in members:
            assert f"PR_FIELD({name},{member});" in fields
    assert len(probe_expected("fp32")) == fields.count(";")


def test_no_float3_sized_fields():
    # Every vector field is a real4: a 12-byte float3 dtype would silently
    # disagree with the device's 16-byte float3.
    kinds = {kind for fields in STRUCTS.values() for _, kind in fields}
    assert kinds <= {"real4", "real", "int", "float", "float4", "float8", "int4", "int8",
                     "uchar8"}


def test_triangle_is_48_bytes_in_fp32():
    assert struct_dtype("pr_triangle", "fp32").itemsize == 48
    assert struct_dtype("pr_node8", "fp32").itemsize == struct_dtype("pr_node8", "fp64").itemsize
