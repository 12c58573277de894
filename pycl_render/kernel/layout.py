"""NumPy dtypes mirroring the structs of kernels/common.h (NumPy only).

The field lists below are the single Python statement of the C structs; the
offsets follow C's rules (each field aligned to its own size, the struct padded
to its largest alignment), where a 4-vector of `real` aligns to 4 * sizeof(real)
in OpenCL C. kernels/probe.cl, given the field list `probe_fields` makes from
these, reports the device's sizes and offsets; tests/kernel/test_layout.py compares.
"""

from __future__ import annotations

import numpy as np

# (name, kind) in C declaration order; kind "real4", "real", "int", or
# "float" / "float4" / "float8" / "int4" / "int8" / "uchar8" (the same in
# every precision).
STRUCTS: dict[str, list[tuple[str, str]]] = {
    "pr_material": [("diffuse", "real4"), ("ambient", "real4"), ("specular", "real4"),
                    ("emission_shininess", "real4"), ("roughness", "real"),
                    ("diffuse_map", "int"), ("ambient_map", "int"), ("specular_map", "int"),
                    ("shininess_map", "int"), ("emission_map", "int"), ("alpha_map", "int"),
                    ("normal_map", "int"), ("bump_map", "int"), ("specular_weight_map", "int"),
                    ("alpha", "real"), ("alpha_cutoff", "real")],
    # u' = u_row.xyz . (u, v, 1), v' = v_row.xyz . (u, v, 1); u_row.w: a normal or
    # bump map's scale; channel: 0..3 r, g, b, a, 4 luminance
    "pr_texmap": [("u_row", "real4"), ("v_row", "real4"), ("texture", "int"),
                  ("channel", "int"), ("uv_set", "int")],
    "pr_sphere": [("center_radius", "real4"), ("material", "int")],
    "pr_plane": [("point", "real4"), ("normal", "real4"), ("material", "int")],
    # w of v0: material index, w of v1: vertex-normal index (-1 flat), w of v2:
    # texture-coordinate index (-1 none), as bits
    "pr_triangle": [("v0", "real4"), ("v1", "real4"), ("v2", "real4")],
    "pr_texcoords": [("uv01", "real4"), ("uv2", "real4")],  # (u0, v0, u1, v1), (u2, v2, -, -)
    "pr_texture": [("offset", "int"), ("width", "int"), ("height", "int"), ("unused", "int")],
    "pr_node8": [(f"{end}_{axis}", "float8") for axis in "xyz" for end in ("lo", "hi")] +
                [("child", "int8")],
    "pr_node2": [("c0_xy", "float4"), ("c1_xy", "float4"), ("z", "float4"), ("child", "int4")],
    "pr_node8q": [("origin_x", "float"), ("origin_y", "float"), ("origin_z", "float"),
                  ("exponents", "int")] +
                 [(f"{end}_{axis}", "uchar8") for axis in "xyz" for end in ("lo", "hi")] +
                 [("child", "int8")],
    "pr_vertex_normals": [("n0", "real4"), ("n1", "real4"), ("n2", "real4")],
    "pr_vertex_colours": [("c0", "real4"), ("c1", "real4"), ("c2", "real4")],  # RGBA
    # per corner: unit tangent (xyz), bitangent sign (w); as texcoords' entries
    "pr_tangents": [("t0", "real4"), ("t1", "real4"), ("t2", "real4")],
    "pr_light": [("position", "real4"), ("direction", "real4"), ("intensity", "real4"),
                 ("attenuation", "real4"), ("spot", "real4"), ("kind", "int")],
    "pr_frame": [("eye", "real4"), ("forward", "real4"), ("right", "real4"), ("up", "real4"),
                 ("background", "real4"), ("ambient", "real4"), ("width", "int"), ("height", "int"),
                 ("n_spheres", "int"), ("n_planes", "int"), ("n_triangles", "int"),
                 ("n_lights", "int"), ("samples_k", "int"), ("n_coloured", "int"),
                 ("n_texcoords1", "int"), ("n_tangents", "int")],
    "pr_hit": [("t", "real"), ("u", "real"), ("v", "real"), ("prim", "int")],
}

def real_dtype(precision: str) -> np.dtype:
    return np.dtype(np.float64 if precision == "fp64" else np.float32)


def int_bits(values: np.ndarray, precision: str) -> np.ndarray:
    """Integers as the reals with their bit pattern (as_int / as_long in C)."""
    if precision == "fp64":
        return np.asarray(values, np.int64).view(np.float64)
    return np.asarray(values, np.int32).view(np.float32)


def w_ints(values: np.ndarray) -> np.ndarray:
    """The integers stored by `int_bits`."""
    return values.view(np.int64 if values.dtype == np.float64 else np.int32)


def struct_dtype(name: str, precision: str) -> np.dtype:
    """The NumPy dtype of C struct `name` for `precision` ("fp32" | "fp64")."""
    real = real_dtype(precision)
    names, formats, offsets = [], [], []
    offset = 0
    max_align = 1
    for field, kind in STRUCTS[name]:
        if kind == "real4":
            fmt, size = (real, (4,)), 4 * real.itemsize
        elif kind == "real":
            fmt, size = real, real.itemsize
        elif kind in ("int4", "int8", "float4", "float8"):
            width = int(kind[-1])
            fmt, size = (np.int32 if kind.startswith("int") else np.float32, (width,)), 4 * width
        elif kind == "uchar8":
            fmt, size = (np.uint8, (8,)), 8
        elif kind == "float":
            fmt, size = np.float32, 4
        else:
            fmt, size = np.int32, 4
        align = size  # power-of-two sized, so its own alignment
        offset = (offset + align - 1) // align * align
        names.append(field)
        formats.append(fmt)
        offsets.append(offset)
        offset += size
        max_align = max(max_align, align)
    itemsize = (offset + max_align - 1) // max_align * max_align
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": itemsize})


def probe_fields() -> str:
    """The PR_PROBE_FIELDS define of kernels/probe.cl: for every struct, its
    size, then each field's offset, in the order of STRUCTS (no spaces: it
    travels as one build option)."""
    items = []
    for name, fields in STRUCTS.items():
        items.append(f"PR_SIZE({name});")
        items.extend(f"PR_FIELD({name},{field});" for field, _ in fields)
    return "".join(items)


def probe_expected(precision: str) -> list[int]:
    """What probe.cl must report for `precision`: the dtypes' sizes and offsets."""
    out = []
    for name, fields in STRUCTS.items():
        dt = struct_dtype(name, precision)
        out.append(dt.itemsize)
        out.extend(dt.fields[field][1] for field, _ in fields)
    return out
