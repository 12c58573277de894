/* Reports sizeof and field offsets of the shared structs as the device
 * compiles them; tests/kernel/test_layout.py compares with
 * pycl_render/kernel/layout.py. The host passes the list of entries as
 * PR_PROBE_FIELDS, generated from layout.STRUCTS (layout.probe_fields), so
 * the fields are written once in Python and once in common.h. */
#include "common.h"

#ifndef PR_PROBE_FIELDS
#error "PR_PROBE_FIELDS (layout.probe_fields()) must be set by the host"
#endif

#define PR_SIZE(type) out[n++] = (int)sizeof(type)
#define PR_FIELD(type, field) \
    out[n++] = (int)((__global const char *)&((__global const type *)base)->field - base)

__kernel void pr_probe_layout(__global int *out, __global const char *base)
{
    int n = 0;
    PR_PROBE_FIELDS
    out[n++] = -1;  /* end marker: a host list longer than this is caught */
}
