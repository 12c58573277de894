/* Per-pixel passes (spec, "Passes"), written by pr_shade beside the colour
 * from what the colour itself uses: the hit's t, the shading normal N as
 * lit, kd times the texture, the texture coordinates, the primitive and its
 * material. Float passes are summed over a pixel's samples with the count
 * of samples that hit (the host divides: misses add nothing); the ids are
 * those of the centre sample alone, never blended. Each pass compiles only
 * in a build that asks for it (PR_PASS_<NAME>); a build without passes has
 * none of this code, nor its kernel arguments. */
#ifndef PR_PASSES_CL
#define PR_PASSES_CL

#include "common.h"
#include "camera.cl"
#include "shade.cl"

#if PR_PASS_SUMS || PR_PASS_IDS
typedef struct {
    real depth;       /* along the unit primary ray */
    real z;           /* along the camera's axis */
    real3 n;          /* shading normal, on the viewer's side */
    real3 albedo;     /* kd times the texture */
    real2 uv;
    int prim;         /* the kernels' primitive number; -1: a miss */
    int material;
    int hit;
} pr_pass_values;

PR_INLINE pr_pass_values pr_pass_miss(void)
{
    pr_pass_values v;
    v.depth = v.z = (real)0;
    v.n = v.albedo = (real3)((real)0);
    v.uv = (real2)((real)0);
    v.prim = v.material = -1;
    v.hit = 0;
    return v;
}

PR_INLINE pr_pass_values pr_pass_hit(__global const pr_frame* frame, pr_ray ray, pr_hit hit,
                                     const pr_surface* s, real3 albedo)
{
    pr_pass_values v;
    v.depth = hit.t;
    v.z = hit.t * pr_dot(ray.d, frame->forward.xyz);
    v.n = s->n;
    v.albedo = albedo;
#if PR_PASS_UV
    v.uv = s->uv + s->uv_shift;
#elif PR_HAS_UV
    v.uv = s->uv;
#else
    v.uv = (real2)((real)0);
#endif
    v.prim = hit.prim;
    v.material = s->material;
    v.hit = 1;
    return v;
}

/* Where position `at` of the tile whose corner is `corner` lies in the
 * band whose top image row is `top`: row-major over the image's width, as
 * the host hands the rows on; -1 for a padding position past the image's
 * edge (pr_tile_pixel gives it a real pixel's ray, which is not its own). */
PR_INLINE int pr_band_pixel(__global const pr_frame* frame, int top, int2 corner, int at)
{
    const int x = corner.x + at % PR_TILE_W, y = corner.y + at / PR_TILE_W;
    return x < frame->width && y < frame->height ? (y - top) * frame->width + x : -1;
}
#endif

#if PR_PASS_SUMS
/* The first sample pass of a band writes, the others add. */
PR_INLINE void pr_pass_add(__global real* at, real value, int fresh)
{
    *at = fresh ? value : *at + value;
}

/* One sample's float passes added into pixel `at`'s sums (see
 * pr_band_pixel). Each pass is a block of the band's `count` pixels, its
 * channels interleaved ((count, C) at PR_PASS_AT_<NAME> * count), then the
 * hit counts: the host reads each pass as the image rows it is, with no
 * reordering. */
#define PR_PASS_SUM(k, c, channels) (sums + (size_t)(k) * count + (size_t)at * (channels) + (c))

PR_INLINE void pr_store_pass_sums(const pr_pass_values* v, __global real* sums, int count,
                                  int at, int fresh)
{
#if PR_PASS_DEPTH
    pr_pass_add(PR_PASS_SUM(PR_PASS_AT_DEPTH, 0, 1), v->depth, fresh);
#endif
#if PR_PASS_Z
    pr_pass_add(PR_PASS_SUM(PR_PASS_AT_Z, 0, 1), v->z, fresh);
#endif
#if PR_PASS_NORMAL
    pr_pass_add(PR_PASS_SUM(PR_PASS_AT_NORMAL, 0, 3), v->n.x, fresh);
    pr_pass_add(PR_PASS_SUM(PR_PASS_AT_NORMAL, 1, 3), v->n.y, fresh);
    pr_pass_add(PR_PASS_SUM(PR_PASS_AT_NORMAL, 2, 3), v->n.z, fresh);
#endif
#if PR_PASS_ALBEDO
    pr_pass_add(PR_PASS_SUM(PR_PASS_AT_ALBEDO, 0, 3), v->albedo.x, fresh);
    pr_pass_add(PR_PASS_SUM(PR_PASS_AT_ALBEDO, 1, 3), v->albedo.y, fresh);
    pr_pass_add(PR_PASS_SUM(PR_PASS_AT_ALBEDO, 2, 3), v->albedo.z, fresh);
#endif
#if PR_PASS_UV
    pr_pass_add(PR_PASS_SUM(PR_PASS_AT_UV, 0, 2), v->uv.x, fresh);
    pr_pass_add(PR_PASS_SUM(PR_PASS_AT_UV, 1, 2), v->uv.y, fresh);
#endif
    pr_pass_add(PR_PASS_SUM(PR_PASS_AT_COUNT, 0, 1), (real)v->hit, fresh);
}
#define PR_PASS_SUMS_PARAM , __global real *restrict pass_sums
#else
#define PR_PASS_SUMS_PARAM
#endif

#if PR_PASS_IDS
/* The centre sample of k x k: i = j = k / 2, row-major (pr_primary_ray). */
PR_INLINE int pr_centre_sample(int k)
{
    return (k / 2) * k + k / 2;
}

/* Pixel `at`'s ids: the primitives, then the materials, each a block of
 * the band's `count` pixels. */
PR_INLINE void pr_store_pass_ids(const pr_pass_values* v, __global int* ids, int count, int at)
{
    ids[at] = v->prim;
    ids[(size_t)count + at] = v->material;
}
#define PR_PASS_IDS_PARAM , __global int *restrict pass_ids
#else
#define PR_PASS_IDS_PARAM
#endif

#endif
