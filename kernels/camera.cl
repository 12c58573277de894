/* Primary rays: the pinhole camera of the spec ("Camera and pixels"). */
#ifndef PR_CAMERA_CL
#define PR_CAMERA_CL

#include "common.h"

typedef struct {
    real3 o;   /* origin */
    real3 d;   /* unit direction */
} pr_ray;

/* Sample `sample` (0 .. k*k-1, row-major within the pixel) of pixel (px, py):
 * u = (x + (i + 0.5)/k) / width, v = (y + (j + 0.5)/k) / height. */
PR_INLINE pr_ray pr_primary_ray(__global const pr_frame* frame, int px, int py, int sample)
{
    const int k = frame->samples_k;
    const int si = sample % k;
    const int sj = sample / k;
    const real u = ((real)px + ((real)si + (real)0.5) / (real)k) / (real)frame->width;
    const real v = ((real)py + ((real)sj + (real)0.5) / (real)k) / (real)frame->height;
    /* Image plane at distance 1; right and up already carry the half extents. */
    const real3 toward = frame->forward.xyz + ((real)2 * u - (real)1) * frame->right.xyz
                       + ((real)1 - (real)2 * v) * frame->up.xyz;
    pr_ray ray;
    ray.o = frame->eye.xyz;
    ray.d = pr_normalize(toward);
    return ray;
}

#endif
