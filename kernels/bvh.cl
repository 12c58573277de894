/* BVH traversal for ray packets (compiled in when PR_HAS_BVH): spheres and
 * triangles sit in the tree (pycl_render/bvh.py documents the layout);
 * planes are unbounded and stay in the linear loop.
 *
 * The packet descends into a node when any lane's ray meets its box. Both
 * children are tested at the parent, so a missed child is never fetched;
 * the nearer one (by the first lane's direction on the split axis) is taken
 * first and the other is pushed. Slab tests follow Ize, "Robust BVH Ray
 * Traversal" (JCGT 2013): the far distance is enlarged by 1 + 2 gamma(3) so
 * rounding never loses a hit. Inverse directions stay finite (fast math
 * assumes no inf): a zero component becomes a tiny one, and packets with
 * such a lane take the exact rule for it, inside the slab: the whole line,
 * outside: nothing (a tiny direction would decide a ray lying on a box
 * face by its sign). */
#ifndef PR_BVH_CL
#define PR_BVH_CL

#include "common.h"
#include "intersect.cl"

#if PR_HAS_BVH

#define PR_BVH_STACK 64  /* bvh.py refuses deeper trees */
#if PR_FP64
#define PR_BOX_GROW 1.0000000000000007  /* 1 + 2 gamma(3), double */
#else
#define PR_BOX_GROW 1.0000004f         /* 1 + 2 gamma(3), float, rounded up */
#endif

PR_INLINE realN pr_safe_inverse(realN d)
{
    const realN tiny = (realN)1e-30;
    return (realN)1 / pr_select(d, tiny, pr_vabs(d) < tiny);
}

/* Per-packet constants of the box test. */
typedef struct {
    pr_vec inv;                /* finite inverse directions */
    maskN flat_x, flat_y, flat_z;  /* lanes whose direction component is zero */
    bool any_flat;             /* uniform: whether any lane needs the exact rule */
} pr_box_rays;

PR_INLINE pr_box_rays pr_box_setup(const pr_rays* rays)
{
    pr_box_rays b;
    b.inv.x = pr_safe_inverse(rays->d.x);
    b.inv.y = pr_safe_inverse(rays->d.y);
    b.inv.z = pr_safe_inverse(rays->d.z);
    b.flat_x = rays->d.x == (realN)0;
    b.flat_y = rays->d.y == (realN)0;
    b.flat_z = rays->d.z == (realN)0;
    b.any_flat = pr_any(b.flat_x | b.flat_y | b.flat_z);
    return b;
}

/* The slab [t0, t1] of one axis; for a lane moving parallel to it, all or nothing. */
PR_INLINE void pr_slab(real lo, real hi, realN o, realN inv, maskN flat, bool any_flat,
                       realN* t0, realN* t1)
{
    const realN a = ((realN)lo - o) * inv, b = ((realN)hi - o) * inv;
    *t0 = pr_vmin(a, b);
    *t1 = pr_vmax(a, b);
    if (any_flat) {
        const maskN inside = ((realN)lo <= o) & (o <= (realN)hi);
        *t0 = pr_select(*t0, pr_select((realN)PR_FAR, (realN)-PR_FAR, inside), flat);
        *t1 = pr_select(*t1, pr_select((realN)-PR_FAR, (realN)PR_FAR, inside), flat);
    }
}

/* Lanes whose rays meet the box within (0, tmax); *near gets their entry distance. */
PR_INLINE maskN pr_box_hit(float4 lo, float4 hi, const pr_rays* rays, const pr_box_rays* br,
                           realN tmax, realN* near)
{
    realN x0, x1, y0, y1, z0, z1;
    pr_slab(lo.x, hi.x, rays->o.x, br->inv.x, br->flat_x, br->any_flat, &x0, &x1);
    pr_slab(lo.y, hi.y, rays->o.y, br->inv.y, br->flat_y, br->any_flat, &y0, &y1);
    pr_slab(lo.z, hi.z, rays->o.z, br->inv.z, br->flat_z, br->any_flat, &z0, &z1);
    const realN t_in = pr_vmax(pr_vmax(x0, y0), pr_vmax(z0, (realN)0));
    const realN t_out = pr_vmin(pr_vmin(x1, y1), pr_vmin(z1, tmax)) * (realN)PR_BOX_GROW;
    *near = t_in;
    return t_in <= t_out;
}

/* The packet against one item of a leaf: a sphere or a triangle. */
PR_INLINE realN pr_intersect_item(const pr_scene* scene, const pr_rays* rays, const pr_tri_rays* tr,
                                  int prim, realN tmax, realN* u, realN* v)
{
    *u = *v = (realN)0;
#if PR_HAS_SPHERES
    if (prim < scene->n_spheres)
        return pr_intersect_sphere(scene->spheres[prim].center_radius, rays, tmax);
#endif
    const int first_triangle = scene->n_spheres + scene->n_planes;
    return pr_intersect_triangle(scene->triangles + (prim - first_triangle), tr, tmax, u, v);
}

PR_INLINE real pr_lane0(realN v)
{
    return v.s0;
}

/* Nearest hits of the packet over the tree, merged into *hit. */
PR_INLINE void pr_bvh_nearest(const pr_scene* scene, const pr_rays* rays, const pr_tri_rays* tr,
                              pr_hits* hit)
{
    const pr_box_rays inv = pr_box_setup(rays);
    realN near;
    if (!pr_any(pr_box_hit(scene->bvh_nodes[0], scene->bvh_nodes[1], rays, &inv, hit->t, &near)))
        return;
    int stack[PR_BVH_STACK];
    int top = 0;
    int node = 0;
    for (;;) {
        const float4 lo = scene->bvh_nodes[2 * node], hi = scene->bvh_nodes[2 * node + 1];
        const int count = as_int(hi.w), child = as_int(lo.w);
        if (count > 0) {
            for (int k = child; k < child + count; ++k) {
                const int prim = scene->bvh_items[k];
                realN u, v;
                const realN t = pr_intersect_item(scene, rays, tr, prim, hit->t, &u, &v);
                const maskN closer = t > (realN)0;
                hit->t = pr_select(hit->t, t, closer);
                hit->u = pr_select(hit->u, u, closer);
                hit->v = pr_select(hit->v, v, closer);
                hit->prim = pr_select(hit->prim, (maskN)prim, closer);
            }
        } else {
            realN near_a, near_b;
            const maskN a = pr_box_hit(scene->bvh_nodes[2 * child], scene->bvh_nodes[2 * child + 1],
                                       rays, &inv, hit->t, &near_a);
            const maskN b = pr_box_hit(scene->bvh_nodes[2 * child + 2], scene->bvh_nodes[2 * child + 3],
                                       rays, &inv, hit->t, &near_b);
            const bool any_a = pr_any(a), any_b = pr_any(b);
            if (any_a && any_b) {
                const int axis = -1 - count;
                const real d = axis == 0 ? pr_lane0(rays->d.x) : (axis == 1 ? pr_lane0(rays->d.y)
                                                                              : pr_lane0(rays->d.z));
                stack[top++] = d < (real)0 ? child : child + 1;
                node = d < (real)0 ? child + 1 : child;
                continue;
            }
            if (any_a || any_b) {
                node = any_a ? child : child + 1;
                continue;
            }
        }
        if (top == 0)
            return;
        node = stack[--top];
    }
}

/* Lanes blocked by a primitive of the tree other than their own `skip`. */
PR_INLINE maskN pr_bvh_any(const pr_scene* scene, const pr_rays* rays, const pr_tri_rays* tr,
                           realN tmax, maskN skip, maskN blocked)
{
    const pr_box_rays inv = pr_box_setup(rays);
    realN near;
    if (!pr_any(pr_box_hit(scene->bvh_nodes[0], scene->bvh_nodes[1], rays, &inv, tmax, &near) & ~blocked))
        return blocked;
    int stack[PR_BVH_STACK];
    int top = 0;
    int node = 0;
    for (;;) {
        const float4 lo = scene->bvh_nodes[2 * node], hi = scene->bvh_nodes[2 * node + 1];
        const int count = as_int(hi.w), child = as_int(lo.w);
        if (count > 0) {
            for (int k = child; k < child + count; ++k) {
                const int prim = scene->bvh_items[k];
                realN u, v;
                const realN t = pr_intersect_item(scene, rays, tr, prim, tmax, &u, &v);
                blocked |= (t > (realN)0) & (skip != (maskN)prim);
            }
            if (pr_all(blocked))
                return blocked;
        } else {
            realN near_a, near_b;
            const maskN a = pr_box_hit(scene->bvh_nodes[2 * child], scene->bvh_nodes[2 * child + 1],
                                       rays, &inv, tmax, &near_a) & ~blocked;
            const maskN b = pr_box_hit(scene->bvh_nodes[2 * child + 2], scene->bvh_nodes[2 * child + 3],
                                       rays, &inv, tmax, &near_b) & ~blocked;
            const bool any_a = pr_any(a), any_b = pr_any(b);
            if (any_a && any_b) {
                stack[top++] = child + 1;
                node = child;
                continue;
            }
            if (any_a || any_b) {
                node = any_a ? child : child + 1;
                continue;
            }
        }
        if (top == 0)
            return blocked;
        node = stack[--top];
    }
}

#endif /* PR_HAS_BVH */

#endif
