/* Whether a device can render (pycl_render/opencl/probe.py): built with a
 * small feature set through the same header, build options and compiler
 * as the render kernels, and launched on one packet whose answers are
 * known in closed form. A compiler that cannot build for the CPU (the
 * wheel's PoCL 3.0 on a CPU its LLVM 14 does not know) fails here, once,
 * instead of in every command. */
#include "common.h"
#include "intersect.cl"

#ifdef PR_PROBE_FAIL
/* PYCL_RENDER_FAIL_PROBE: a device made to fail on purpose, so that the
 * unusable-device path is tested where every device works. */
#error "probe failed on purpose (PYCL_RENDER_FAIL_PROBE)"
#endif

/* Lane i: a ray from (x_i, 0, i) along -z against the unit sphere at
 * (0, 0, -3): t = i + 2 where x_i = 0 (even lanes), a miss (-1) where
 * x_i = 5 (odd lanes); out[PR_LANES] = how many lanes hit. */
__kernel void pr_probe_device(__global real* out)
{
    if (get_global_id(0) != 0)
        return;
    pr_lanes ox, oz, zero, minus;
    for (int lane = 0; lane < PR_LANES; ++lane) {
        ox.s[lane] = (lane & 1) ? (real)5 : (real)0;
        oz.s[lane] = (real)lane;
        zero.s[lane] = (real)0;
        minus.s[lane] = (real)-1;
    }
    /* the direction through pr_normalize, as primary rays' (its pr_sqrt) */
    const real3 d = pr_normalize((real3)((real)0, (real)0, (real)-2));
    for (int lane = 0; lane < PR_LANES; ++lane)
        minus.s[lane] = d.z;
    const pr_rays rays = {{ox.v, zero.v, oz.v}, {zero.v, zero.v, minus.v}};
    const pr_lanes t = {pr_intersect_sphere((real4)((real)0, (real)0, (real)-3, (real)1), &rays,
                                            (realN)PR_FAR)};
    for (int lane = 0; lane < PR_LANES; ++lane)
        out[lane] = t.s[lane];
    out[PR_LANES] = (real)pr_count(t.v > (realN)0);
}
