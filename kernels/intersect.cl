/* Ray/primitive tests for packets of PR_LANES rays (one ray in the rays
 * path, where realN is a scalar: the same arithmetic). Each test returns,
 * per lane, the ray parameter of the nearest hit in (0, tmax), or -1 for a
 * miss. The primitive is the same for every lane (uniform); the rays differ. */
#ifndef PR_INTERSECT_CL
#define PR_INTERSECT_CL

#include "common.h"

/* The scene's device buffers, gathered so helpers take one argument. */
typedef struct {
    __global const pr_sphere* spheres;
    __global const pr_plane* planes;
    __global const pr_triangle* triangles;   /* in the BVH's leaf order when there is one */
    __global const pr_vertex_normals* vertex_normals;
    __global const pr_vertex_colours* vertex_colours;  /* per triangle (PR_VERTEX_COLOURS) */
    __global const pr_material* materials;
    __global const pr_light* lights;
    __global const pr_bvh_node* bvh_nodes;  /* see bvh.cl and bvh_ray.cl */
    __global const int* bvh_items;       /* sphere ids in the BVH's leaf order */
    __global const pr_texcoords* texcoords;  /* of textured triangles (PR_HAS_MAPS) */
    __global const pr_texcoords* texcoords1; /* their second set (PR_TEXCOORD_1) */
    __global const pr_tangents* tangents;    /* their tangent frames (PR_MAP_NORMAL) */
    __global const pr_texture* textures;
    __global const pr_texmap* texmaps;   /* the materials' maps of the textures */
    __global const uchar4* texels;
    __global const real* srgb;           /* 256 entries: an 8-bit sRGB value, linear */
    int n_spheres, n_planes, n_triangles, n_lights;
    int n_coloured;                      /* vertex_colours' triangles: all, or none */
    int n_texcoords1;                    /* texcoords1's entries: texcoords', or none */
    int n_tangents;                      /* tangents' entries: texcoords', or none */
} pr_scene;

#include "texture.cl"

/* A 3-vector per lane, stored by component (SoA). */
typedef struct {
    realN x, y, z;
} pr_vec;

typedef struct {
    pr_vec o;   /* origins */
    pr_vec d;   /* unit directions */
} pr_rays;

/* Per-ray constants of the triangle test, computed once per packet. */
typedef struct {
    pr_vec o, d;
#if !PR_TRIANGLE_MOLLER
    pr_vec shear_x, shear_y, shear_z;  /* rows of the watertight ray-space transform */
#endif
} pr_tri_rays;

/* Every lane's hit: t (PR_FAR on a miss), barycentrics, primitive (-1). */
typedef struct {
    realN t, u, v;
    maskN prim;
} pr_hits;

PR_INLINE realN pr_vdot(pr_vec a, pr_vec b)
{
    return a.x * b.x + a.y * b.y + a.z * b.z;
}

/* Uniform point minus per-lane point. */
PR_INLINE pr_vec pr_vfrom(real3 a, pr_vec b)
{
    pr_vec r = {a.x - b.x, a.y - b.y, a.z - b.z};
    return r;
}

PR_INLINE realN pr_vdot_u(pr_vec a, real3 b)
{
    return a.x * b.x + a.y * b.y + a.z * b.z;
}

PR_INLINE realN pr_vabs(realN a)
{
    return pr_select(a, -a, a < (realN)0);
}

PR_INLINE realN pr_vmin(realN a, realN b)
{
    return pr_select(b, a, a < b);
}

PR_INLINE realN pr_vmax(realN a, realN b)
{
    return pr_select(b, a, a > b);
}

/* 1.0 where the mask is set, else 0.0. */
PR_INLINE realN pr_vone(maskN m)
{
    return pr_select((realN)0, (realN)1, m);
}

PR_INLINE pr_tri_rays pr_triangle_setup(const pr_rays* rays)
{
    pr_tri_rays tr;
    tr.o = rays->o;
    tr.d = rays->d;
#if !PR_TRIANGLE_MOLLER
    /* Woop, Benthin, Wald 2013: per lane, permute so z is the largest
     * direction axis (keeping the winding), then shear the ray onto +z. A
     * row like (1, 0, -Sx) applied as a dot product is exactly
     * A[kx] - Sx*A[kz]: the zero products add nothing, so the test stays
     * bit-for-bit the paper's while every lane has its own permutation. */
    const realN ax = pr_vabs(rays->d.x), ay = pr_vabs(rays->d.y), az = pr_vabs(rays->d.z);
    const maskN x_gt_y = ax > ay;
    const maskN k0 = x_gt_y & (ax > az);          /* kz = 0 */
    const maskN k1 = pr_not(x_gt_y) & (ay > az);         /* kz = 1 */
    const maskN k2 = pr_not(k0 | k1);                  /* kz = 2 */
    const realN dz = pr_select(pr_select(rays->d.z, rays->d.y, k1), rays->d.x, k0);
    /* kx = kz + 1 and ky = kz + 2 (mod 3), swapped where dz < 0. */
    const maskN flip = dz < (realN)0;
    const maskN kx0 = pr_select(k2, k1, flip), kx1 = pr_select(k0, k2, flip), kx2 = pr_select(k1, k0, flip);
    const maskN ky0 = pr_select(k1, k2, flip), ky1 = pr_select(k2, k0, flip), ky2 = pr_select(k0, k1, flip);
    const realN dx = pr_select(pr_select(rays->d.z, rays->d.y, kx1), rays->d.x, kx0);
    const realN dy = pr_select(pr_select(rays->d.z, rays->d.y, ky1), rays->d.x, ky0);
    /* One division per ray; every triangle sees the same constants, so a
     * shared edge still gives the same edge function in both triangles. */
    const realN sz = (realN)1 / dz;
    const realN sx = dx * sz, sy = dy * sz;
    const pr_vec ez = {pr_vone(k0), pr_vone(k1), pr_vone(k2)};
    tr.shear_x.x = pr_vone(kx0) - sx * ez.x;
    tr.shear_x.y = pr_vone(kx1) - sx * ez.y;
    tr.shear_x.z = pr_vone(kx2) - sx * ez.z;
    tr.shear_y.x = pr_vone(ky0) - sy * ez.x;
    tr.shear_y.y = pr_vone(ky1) - sy * ez.y;
    tr.shear_y.z = pr_vone(ky2) - sy * ez.z;
    tr.shear_z.x = sz * ez.x;
    tr.shear_z.y = sz * ez.y;
    tr.shear_z.z = sz * ez.z;
#endif
    return tr;
}

PR_INLINE realN pr_intersect_sphere(real4 center_radius, const pr_rays* rays, realN tmax)
{
    /* Ray Tracing Gems ch. 7: the discriminant from the perpendicular
     * distance, and the smaller root from the larger one, avoid the
     * cancellation of the textbook formula. */
    const pr_vec f = {rays->o.x - center_radius.x, rays->o.y - center_radius.y,
                      rays->o.z - center_radius.z};
    const real r2 = center_radius.w * center_radius.w;
    const realN b = -pr_vdot(f, rays->d);
    const pr_vec perp = {f.x + b * rays->d.x, f.y + b * rays->d.y, f.z + b * rays->d.z};
    const realN disc = (realN)r2 - pr_vdot(perp, perp);
    const maskN real_roots = disc >= (realN)0;
    if (!pr_any(real_roots))
        return (realN)-1;
    const realN root = sqrt(pr_vmax(disc, (realN)0));
    realN q = b + pr_select(root, -root, b < (realN)0);
    const maskN ok = real_roots & (q != (realN)0);
    q = pr_select((realN)1, q, ok);  /* no division by zero in masked lanes */
    const realN t_near = (pr_vdot(f, f) - (realN)r2) / q;
    const realN t0 = pr_vmin(t_near, q), t1 = pr_vmax(t_near, q);
    const realN t = pr_select(t1, t0, t0 > (realN)0);
    return pr_select((realN)-1, t, ok & (t > (realN)0) & (t < tmax));
}

PR_INLINE realN pr_intersect_plane(real4 point, real4 normal, const pr_rays* rays, realN tmax)
{
    const realN denom = pr_vdot_u(rays->d, normal.xyz);
    const maskN ok = denom != (realN)0;
    const realN t = pr_vdot_u(pr_vfrom(point.xyz, rays->o), normal.xyz) / pr_select((realN)1, denom, ok);
    return pr_select((realN)-1, t, ok & (t > (realN)0) & (t < tmax));
}

/* Triangles the linear any-hit loop tests between all-blocked checks (a
 * BVH leaf's most). */
#define PR_ANY_GROUP 8

#if !PR_TRIANGLE_MOLLER
/* The watertight test's edge functions (Woop, Benthin, Wald 2013): the
 * vertices relative to the origin, sheared into ray space. */
typedef struct {
    pr_vec a, b, c;      /* v0, v1, v2 minus the origins */
    realN eu, ev, ew;    /* U is the weight of v0, V of v1, W of v2 */
    realN det;           /* eu + ev + ew */
    maskN inside;        /* within all three edges (either side), det != 0 */
} pr_edges;

PR_INLINE pr_edges pr_triangle_edges(real3 v0, real3 v1, real3 v2, const pr_tri_rays* tr)
{
    pr_edges e;
    e.a = pr_vfrom(v0, tr->o);
    e.b = pr_vfrom(v1, tr->o);
    e.c = pr_vfrom(v2, tr->o);
    const realN ax = pr_vdot(e.a, tr->shear_x), ay = pr_vdot(e.a, tr->shear_y);
    const realN bx = pr_vdot(e.b, tr->shear_x), by = pr_vdot(e.b, tr->shear_y);
    const realN cx = pr_vdot(e.c, tr->shear_x), cy = pr_vdot(e.c, tr->shear_y);
    e.eu = cx * by - cy * bx;
    e.ev = ax * cy - ay * cx;
    e.ew = bx * ay - by * ax;
    const maskN negative = (e.eu < (realN)0) | (e.ev < (realN)0) | (e.ew < (realN)0);
    const maskN positive = (e.eu > (realN)0) | (e.ev > (realN)0) | (e.ew > (realN)0);
    e.det = e.eu + e.ev + e.ew;
    e.inside = pr_not(negative & positive) & (e.det != (realN)0);
    return e;
}

/* t * det: the hit distance before the division by the determinant. */
PR_INLINE realN pr_scaled_distance(const pr_edges* e, const pr_tri_rays* tr)
{
    return e->eu * pr_vdot(e->a, tr->shear_z) + e->ev * pr_vdot(e->b, tr->shear_z) +
           e->ew * pr_vdot(e->c, tr->shear_z);
}
#endif

/* Both sides. *u and *v receive the barycentric weights of v1 and v2. The
 * watertight form returns as soon as the edge functions put every lane
 * outside (the nearest-hit loops' form: primary rays measured faster with
 * that branch, docs/performance.md, "Kernel ideas measured against the
 * frame"). */
PR_INLINE realN pr_intersect_triangle(real3 v0, real3 v1, real3 v2, const pr_tri_rays* tr,
                                      realN tmax, realN* u, realN* v)
{
#if PR_TRIANGLE_MOLLER
    const real3 e1 = v1 - v0;
    const real3 e2 = v2 - v0;
    const pr_vec p = {tr->d.y * e2.z - tr->d.z * e2.y, tr->d.z * e2.x - tr->d.x * e2.z,
                      tr->d.x * e2.y - tr->d.y * e2.x};
    const realN det = pr_vdot_u(p, e1);
    const maskN nonzero = det != (realN)0;
    const realN inv = (realN)1 / pr_select((realN)1, det, nonzero);
    const pr_vec s = {tr->o.x - v0.x, tr->o.y - v0.y, tr->o.z - v0.z};
    const realN bu = pr_vdot(s, p) * inv;
    const pr_vec q = {s.y * e1.z - s.z * e1.y, s.z * e1.x - s.x * e1.z, s.x * e1.y - s.y * e1.x};
    const realN bv = pr_vdot(tr->d, q) * inv;
    const realN t = pr_vdot_u(q, e2) * inv;
    const maskN hit = nonzero & (bu >= (realN)0) & (bu <= (realN)1) & (bv >= (realN)0) &
                      (bu + bv <= (realN)1) & (t > (realN)0) & (t < tmax);
    *u = bu;
    *v = bv;
    return pr_select((realN)-1, t, hit);
#else
    const pr_edges e = pr_triangle_edges(v0, v1, v2, tr);
    if (!pr_any(e.inside))
        return (realN)-1;
    const realN inv_det = (realN)1 / pr_select((realN)1, e.det, e.inside);
    const realN t = pr_scaled_distance(&e, tr) * inv_det;
    *u = e.ev * inv_det;
    *v = e.ew * inv_det;
    return pr_select((realN)-1, t, e.inside & (t > (realN)0) & (t < tmax));
#endif
}

/* The any-hit question alone: whether each lane's ray meets the triangle
 * within (0, tmax). The watertight form has no early branch, so that
 * consecutive triangles' tests overlap in the CPU instead of waiting on a
 * mispredicted branch each, and no division: t = T / det is in (0, tmax)
 * where T and det have one sign and |T| < tmax |det| (both measured faster
 * in shading: docs/performance.md, "Kernel ideas measured against the
 * frame"; the answer differs from the divided one's only for t within an
 * ulp or two of tmax). Every triangle lies within PR_TRIANGLE_REACH of the
 * origin, so a farther tmax (a directional light's PR_FAR, which would
 * overflow the product) is cut to it: the product then stays of the order
 * of T itself. */
PR_INLINE maskN pr_triangle_blocks(real3 v0, real3 v1, real3 v2, const pr_tri_rays* tr, realN tmax)
{
#if PR_TRIANGLE_MOLLER
    realN u, v;
    return pr_intersect_triangle(v0, v1, v2, tr, tmax, &u, &v) > (realN)0;
#else
    const pr_edges e = pr_triangle_edges(v0, v1, v2, tr);
    const realN scaled = pr_scaled_distance(&e, tr);
    const maskN flip = e.det < (realN)0;
    const realN t_det = pr_select(scaled, -scaled, flip), abs_det = pr_select(e.det, -e.det, flip);
    const realN reach = pr_vmin(tmax, (realN)PR_TRIANGLE_REACH);
    return e.inside & (t_det > (realN)0) & (t_det < reach * abs_det);
#endif
}

/* Triangles [first, end) of the scene against the packet: merged into
 * *hit (kernel ids: first_triangle + index), nearest-hit form ... */
PR_INLINE void pr_triangles_nearest(const pr_scene* scene, const pr_tri_rays* tr, int first, int end,
                                    pr_hits* hit PR_COUNTERS_PARAM)
{
    const int first_triangle = scene->n_spheres + scene->n_planes;
    for (int i = first; i < end; ++i) {
        PR_COUNT(triangles, counters->want);
        __global const pr_triangle* tri = scene->triangles + i;
        realN u, v;
        const realN t = pr_intersect_triangle(tri->v0.xyz, tri->v1.xyz, tri->v2.xyz, tr, hit->t, &u,
                                              &v);
#if PR_ALPHA
        const maskN closer = pr_alpha_kept(scene, tri, i, t > (realN)0, u, v);
#else
        const maskN closer = t > (realN)0;
#endif
        hit->t = pr_select(hit->t, t, closer);
        hit->u = pr_select(hit->u, u, closer);
        hit->v = pr_select(hit->v, v, closer);
        hit->prim = pr_select(hit->prim, (maskN)(first_triangle + i), closer);
    }
}

/* ... and any-hit form: lanes blocked within (0, tmax) by a triangle other
 * than their `skip`. Callers stop once every lane is blocked, checking after
 * each BVH leaf or group of PR_ANY_GROUP triangles, not after each one. */
PR_INLINE maskN pr_triangles_any(const pr_scene* scene, const pr_tri_rays* tr, int first, int end,
                                 realN tmax, maskN skip, maskN blocked PR_COUNTERS_PARAM)
{
    const int first_triangle = scene->n_spheres + scene->n_planes;
    for (int i = first; i < end; ++i) {
        PR_COUNT(triangles, counters->want & pr_not(blocked));
        __global const pr_triangle* tri = scene->triangles + i;
#if PR_ALPHA
        /* A cutout's texels let light through: its test needs the hit's (u, v). */
        if (scene->materials[pr_triangle_material(tri)].alpha_cutoff > (real)0) {
            realN u, v;
            const maskN hit = pr_intersect_triangle(tri->v0.xyz, tri->v1.xyz, tri->v2.xyz, tr,
                                                    tmax, &u, &v) > (realN)0;
            blocked |= pr_alpha_kept(scene, tri, i, hit & (skip != (maskN)(first_triangle + i)),
                                     u, v);
            continue;
        }
#endif
        blocked |= pr_triangle_blocks(tri->v0.xyz, tri->v1.xyz, tri->v2.xyz, tr, tmax) &
                   (skip != (maskN)(first_triangle + i));
    }
    return blocked;
}

#endif
