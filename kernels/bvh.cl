/* Traversal of the 8-wide BVH for ray packets (compiled in when
 * PR_HAS_BVH; also the rays path's walk of its quantised 8-wide tree, one
 * ray a packet, PR_RAY_WIDE): spheres and triangles sit in the tree
 * (pycl_render/kernel/bvh.py builds it and documents the layout); planes are
 * unbounded and stay in trace.cl's linear loop.
 *
 * A node holds the boxes of up to eight children. Each child is tested
 * against every lane of the packet (realN arithmetic), so one node fetch
 * serves PR_LANES rays; the packet takes a child when any lane meets it,
 * nearest first by the least entry distance of its lanes. A leaf is up to
 * eight consecutive triangles (or spheres), each tested against the whole
 * packet. This measured faster on PoCL than tracing one ray at a time
 * through the same tree (all eight boxes in one real8 test, two rays in
 * flight; docs/performance.md, "What was measured on the way").
 *
 * Slab tests follow Ize, "Robust BVH Ray Traversal" (JCGT 2013): the far
 * distance is enlarged by 1 + 2 gamma(3) so rounding never loses a hit.
 * Inverse directions stay finite (fast math assumes no inf): a zero
 * component becomes a tiny one, and packets with such a lane take the
 * exact rule for it, inside the slab: the whole line, outside: nothing (a
 * tiny direction would decide a ray lying on a box face by its sign). */
#ifndef PR_BVH_CL
#define PR_BVH_CL

#include "common.h"
#include "intersect.cl"

#if PR_HAS_BVH

/* PR_BVH_STACK entries of traversal stack: pycl_render/kernel/bvh.py never
 * builds a tree that could need more. */
#if PR_FP64
#define PR_BOX_GROW 1.0000000000000007  /* 1 + 2 gamma(3), double */
#else
#define PR_BOX_GROW 1.0000004f         /* 1 + 2 gamma(3), float, rounded up */
#endif

/* A leaf's child code c < 0 holds, in L = -1 - c: bit 0 the kind, the next
 * PR_LEAF_COUNT_BITS bits the number of primitives minus one, the rest the
 * first one's index (in triangles[], or bvh_items[] for spheres). */
#define PR_LEAF_SPHERES(L) ((L) & 1)
#define PR_LEAF_COUNT(L) ((((L) >> 1) & ((1 << PR_LEAF_COUNT_BITS) - 1)) + 1)
#define PR_LEAF_FIRST(L) ((L) >> (1 + PR_LEAF_COUNT_BITS))

/* A leaf's primitives [*first, *end); true for spheres, false for triangles. */
PR_INLINE bool pr_leaf_range(int code, int* first, int* end)
{
    const int leaf = -1 - code;
    *first = PR_LEAF_FIRST(leaf);
    *end = *first + PR_LEAF_COUNT(leaf);
    return PR_LEAF_SPHERES(leaf);
}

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

/* Lanes whose rays meet the box [lo, hi] within (0, tmax); *near gets their
 * entry distance. The one box test of both paths (a packet's lanes, or the
 * rays path's one ray). */
PR_INLINE maskN pr_box_hit(float lo_x, float hi_x, float lo_y, float hi_y, float lo_z, float hi_z,
                           const pr_rays* rays, const pr_box_rays* br, realN tmax, realN* near)
{
    realN x0, x1, y0, y1, z0, z1;
    pr_slab(lo_x, hi_x, rays->o.x, br->inv.x, br->flat_x, br->any_flat, &x0, &x1);
    pr_slab(lo_y, hi_y, rays->o.y, br->inv.y, br->flat_y, br->any_flat, &y0, &y1);
    pr_slab(lo_z, hi_z, rays->o.z, br->inv.z, br->flat_z, br->any_flat, &z0, &z1);
    const realN t_in = pr_vmax(pr_vmax(x0, y0), pr_vmax(z0, (realN)0));
    const realN t_out = pr_vmin(pr_vmin(x1, y1), pr_vmin(z1, tmax)) * (realN)PR_BOX_GROW;
    *near = t_in;
    return t_in <= t_out;
}

PR_INLINE void pr_leaf_nearest(const pr_scene* scene, const pr_rays* rays, const pr_tri_rays* tr,
                               int code, pr_hits* hit PR_COUNTERS_PARAM)
{
    int first, end;
    if (!pr_leaf_range(code, &first, &end))
        pr_triangles_nearest(scene, tr, first, end, hit PR_COUNTERS_ARG);
#if PR_HAS_SPHERES
    else {
        for (int k = first; k < end; ++k) {
            PR_COUNT(spheres, counters->want);
            const int sphere = scene->bvh_items[k];
            const realN t = pr_intersect_sphere(scene->spheres[sphere].center_radius, rays, hit->t);
            const maskN closer = t > (realN)0;
            hit->t = pr_select(hit->t, t, closer);
            hit->u = pr_select(hit->u, (realN)0, closer);
            hit->v = pr_select(hit->v, (realN)0, closer);
            hit->prim = pr_select(hit->prim, (maskN)sphere, closer);
        }
    }
#endif
}

/* Lanes blocked by a primitive of a leaf other than their own `skip`. */
PR_INLINE maskN pr_leaf_any(const pr_scene* scene, const pr_rays* rays, const pr_tri_rays* tr, int code,
                            realN tmax, maskN skip, maskN blocked PR_COUNTERS_PARAM)
{
    int first, end;
    if (!pr_leaf_range(code, &first, &end))
        return pr_triangles_any(scene, tr, first, end, tmax, skip, blocked PR_COUNTERS_ARG);
#if PR_HAS_SPHERES
    for (int k = first; k < end; ++k) {
        PR_COUNT(spheres, counters->want & pr_not(blocked));
        const int sphere = scene->bvh_items[k];
        const realN t = pr_intersect_sphere(scene->spheres[sphere].center_radius, rays, tmax);
        blocked |= (t > (realN)0) & (skip != (maskN)sphere);
    }
#endif
    return blocked;
}

#if !PR_RAYS || PR_RAY_WIDE
/* The traversal of the 8-wide tree: by packets, or by one ray through the
 * quantised nodes of the rays path's "wide8" tree (PR_RAY_WIDE; the
 * binary tree's walk is bvh_ray.cl's). */

#if PR_RAY_WIDE
/* A quantised bound, origin + q * 2^e (bvh.quantised_nodes): q * 2^e is
 * exact, so the sum's one rounding is the one the host checked. */
#define pr_node_bound(node, field, origin, step, k) \
    ((node)->origin + (float)((__global const uchar*)&(node)->field)[k] * (step))

/* 2^(b - 127) from the biased exponent byte b at `shift` of `exponents`. */
PR_INLINE float pr_grid_step(uint exponents, int shift)
{
    return as_float(((exponents >> shift) & 255u) << 23);
}

/* Lanes whose rays meet child k's box within (0, tmax); *near gets their entry distance. */
PR_INLINE maskN pr_child_hit(__global const pr_node8q* node, int k, const pr_rays* rays,
                             const pr_box_rays* br, realN tmax, realN* near)
{
    const uint e = node->exponents;
    const float sx = pr_grid_step(e, 0), sy = pr_grid_step(e, 8), sz = pr_grid_step(e, 16);
    return pr_box_hit(pr_node_bound(node, lo_x, origin_x, sx, k),
                      pr_node_bound(node, hi_x, origin_x, sx, k),
                      pr_node_bound(node, lo_y, origin_y, sy, k),
                      pr_node_bound(node, hi_y, origin_y, sy, k),
                      pr_node_bound(node, lo_z, origin_z, sz, k),
                      pr_node_bound(node, hi_z, origin_z, sz, k), rays, br, tmax, near);
}
#else
#define pr_node_float(node, field, k) (((__global const float*)&(node)->field)[k])

/* Lanes whose rays meet child k's box within (0, tmax); *near gets their entry distance. */
PR_INLINE maskN pr_child_hit(__global const pr_node8* node, int k, const pr_rays* rays,
                             const pr_box_rays* br, realN tmax, realN* near)
{
    return pr_box_hit(pr_node_float(node, lo_x, k), pr_node_float(node, hi_x, k),
                      pr_node_float(node, lo_y, k), pr_node_float(node, hi_y, k),
                      pr_node_float(node, lo_z, k), pr_node_float(node, hi_z, k), rays, br,
                      tmax, near);
}
#endif

/* The least of a packet value's lanes. */
PR_INLINE real pr_hmin(realN v)
{
#if PR_LANES == 1
    return v;
#else
#if PR_LANES == 16
    const PR_VEC(PR_REAL_T, 8) v8 = pr_select(v.lo, v.hi, v.hi < v.lo);
#else
    const PR_VEC(PR_REAL_T, 8) v8 = v;
#endif
    const PR_VEC(PR_REAL_T, 4) v4 = pr_select(v8.lo, v8.hi, v8.hi < v8.lo);
    const PR_VEC(PR_REAL_T, 2) v2 = pr_select(v4.lo, v4.hi, v4.hi < v4.lo);
    return pr_min(v2.x, v2.y);
#endif
}

#if !PR_RAYS
/* The greatest of a packet value's lanes. */
PR_INLINE real pr_hmax(realN v)
{
#if PR_LANES == 16
    const PR_VEC(PR_REAL_T, 8) v8 = pr_select(v.lo, v.hi, v.hi > v.lo);
#else
    const PR_VEC(PR_REAL_T, 8) v8 = v;
#endif
    const PR_VEC(PR_REAL_T, 4) v4 = pr_select(v8.lo, v8.hi, v8.hi > v8.lo);
    const PR_VEC(PR_REAL_T, 2) v2 = pr_select(v4.lo, v4.hi, v4.hi > v4.lo);
    return pr_max(v2.x, v2.y);
}

/* The bound of a packet's or a tile's rays, and its test against a node's
 * eight boxes at once (one real8 test: interval arithmetic on the rays'
 * origins and finite inverse directions). It never culls a box that some
 * lane's own test (pr_box_hit) accepts: along an axis where every lane's
 * inverse direction has one sign, a lane's slab distances are
 * fl(fl(plane - o) * inv), monotone in o and in inv, so the same operations
 * on the extreme origin and inverse bound every lane's computed values, not
 * only the exact ones; an axis of mixed signs, or with a lane moving
 * parallel to it, is not bounded at all. The final compare still widens by
 * PR_TILE_SLACK, so that a compiler that contracts or reorders one side's
 * arithmetic (fast math) cannot turn the last ulp against a lane. */
#if PR_FP64
#define PR_TILE_SLACK 1.0000000000000018
#else
#define PR_TILE_SLACK 1.000001f
#endif

typedef PR_VEC(PR_REAL_T, 8) real8_t;
#define convert_real8_t PR_CAT(convert_, PR_VEC(PR_REAL_T, 8))

/* Lane by lane, as pr_vmin and pr_vmax (no library call on any target). */
PR_INLINE real8_t pr_min8(real8_t a, real8_t b)
{
    return pr_select(b, a, a < b);
}

PR_INLINE real8_t pr_max8(real8_t a, real8_t b)
{
    return pr_select(b, a, a > b);
}

/* One axis of a tile's bound: the sign its lanes' inverse directions share
 * (0: none, the axis bounds nothing), their range, and the origins' range. */
typedef struct {
    int sign;
    real inv_lo, inv_hi, o_lo, o_hi;
} pr_tile_axis;

PR_INLINE pr_tile_axis pr_tile_axis_of(const realN* o, const realN* inv, const maskN* flat,
                                       int packets)
{
    pr_tile_axis a;
    a.inv_lo = a.o_lo = (real)PR_FAR;
    a.inv_hi = a.o_hi = (real)-PR_FAR;
    bool any_flat = false;
    for (int p = 0; p < packets; ++p) {
        a.inv_lo = pr_min(a.inv_lo, pr_hmin(inv[p]));
        a.inv_hi = pr_max(a.inv_hi, pr_hmax(inv[p]));
        a.o_lo = pr_min(a.o_lo, pr_hmin(o[p]));
        a.o_hi = pr_max(a.o_hi, pr_hmax(o[p]));
        any_flat |= pr_any(flat[p]);
    }
    a.sign = any_flat ? 0 : a.inv_lo > (real)0 ? 1 : a.inv_hi < (real)0 ? -1 : 0;
    return a;
}

/* The bound of one packet's rays, per axis (the packet walks'). */
PR_INLINE void pr_packet_bound(const pr_rays* rays, const pr_box_rays* br, pr_tile_axis* axes)
{
    axes[0] = pr_tile_axis_of(&rays->o.x, &br->inv.x, &br->flat_x, 1);
    axes[1] = pr_tile_axis_of(&rays->o.y, &br->inv.y, &br->flat_y, 1);
    axes[2] = pr_tile_axis_of(&rays->o.z, &br->inv.z, &br->flat_z, 1);
}

/* Lower bounds of the lanes' entry distances and upper bounds of their exit
 * distances through the eight slabs [lo, hi] of one axis. For a positive
 * axis a lane enters at (lo - o) inv, least at the greatest o, and at the
 * least inv where lo - o >= 0, else the greatest; it leaves at (hi - o) inv,
 * greatest at the least o. A negative axis swaps the planes and the
 * origin's ends. */
PR_INLINE void pr_tile_slab(float8 lo, float8 hi, pr_tile_axis a,
                            real8_t* t_in, real8_t* t_out)
{
    if (a.sign == 0) {
        *t_in = (real8_t)-PR_FAR;
        *t_out = (real8_t)PR_FAR;
        return;
    }
    const real8_t l = convert_real8_t(lo), h = convert_real8_t(hi);
    const real8_t d_in = (a.sign > 0 ? l : h) - (real8_t)(a.sign > 0 ? a.o_hi : a.o_lo);
    const real8_t d_out = (a.sign > 0 ? h : l) - (real8_t)(a.sign > 0 ? a.o_lo : a.o_hi);
    *t_in = d_in * pr_select((real8_t)a.inv_hi, (real8_t)a.inv_lo, d_in >= (real8_t)0);
    *t_out = d_out * pr_select((real8_t)a.inv_lo, (real8_t)a.inv_hi, d_out >= (real8_t)0);
}

/* Per child of the node, whether some ray of the tile may meet its box
 * within (0, tmax) (tmax: the tile's greatest). */
PR_INLINE mask8_t pr_tile_children(__global const pr_node8* n, const pr_tile_axis* axes, real tmax)
{
    real8_t x0, x1, y0, y1, z0, z1;
    pr_tile_slab(n->lo_x, n->hi_x, axes[0], &x0, &x1);
    pr_tile_slab(n->lo_y, n->hi_y, axes[1], &y0, &y1);
    pr_tile_slab(n->lo_z, n->hi_z, axes[2], &z0, &z1);
    const real8_t t_in = pr_max8(pr_max8(x0, y0), pr_max8(z0, (real8_t)0));
    const real8_t t_out = pr_min8(pr_min8(x1, y1), pr_min8(z1, (real8_t)tmax)) * (real)PR_BOX_GROW;
    return t_in <= t_out * (real)PR_TILE_SLACK;
}

#endif

/* Nearest hits of the packet over the tree, merged into *hit. */
PR_INLINE void pr_bvh_nearest(const pr_scene* scene, const pr_rays* rays, const pr_tri_rays* tr,
                              pr_hits* hit PR_COUNTERS_PARAM)
{
    const pr_box_rays br = pr_box_setup(rays);
#if PR_PACKET_BOUND
    pr_tile_axis axes[3];
    pr_packet_bound(rays, &br, axes);
#endif
    int stack_node[PR_BVH_STACK];
    real stack_t[PR_BVH_STACK];
#if PR_COUNTERS
    maskN stack_want[PR_BVH_STACK];  /* the lanes whose rays met each pushed node's box */
    maskN want = (maskN)-1;
#endif
    int top = 0;
    int node = 0;
    for (;;) {
        __global const pr_bvh_node* n = scene->bvh_nodes + node;
        const int base = top;
        PR_COUNT(nodes, want);
#if PR_PACKET_BOUND
        union { mask8_t v; mask_t s[8]; } survive = {pr_tile_children(n, axes, pr_hmax(hit->t))};
#endif
        for (int k = 0; k < 8; ++k) {
            const int c = ((__global const int*)&n->child)[k];
            if (c == 0)
                break;  /* slots are filled from the front */
#if PR_PACKET_BOUND
            if (!survive.s[k])
                continue;
#endif
            realN near;
            PR_COUNT(boxes, want);
            const maskN m = pr_child_hit(n, k, rays, &br, hit->t, &near);
            if (!pr_any(m))
                continue;
            if (c < 0) {  /* leaves at once (measured faster than ordering them too) */
                PR_COUNT_WANT(m & want);
                pr_leaf_nearest(scene, rays, tr, c, hit PR_COUNTERS_ARG);
                continue;
            }
            const real t = pr_hmin(pr_select((realN)PR_FAR, near, m));
            int j = top++;
            for (; j > base && stack_t[j - 1] < t; --j) {
                stack_t[j] = stack_t[j - 1];
                stack_node[j] = stack_node[j - 1];
#if PR_COUNTERS
                stack_want[j] = stack_want[j - 1];
#endif
            }
            stack_t[j] = t;
            stack_node[j] = c;
#if PR_COUNTERS
            stack_want[j] = m & want;
#endif
        }
        if (top == 0)
            return;
        node = stack_node[--top];
#if PR_COUNTERS
        want = stack_want[top];
#endif
    }
}

/* Lanes blocked by a primitive of the tree other than their own `skip`. */
PR_INLINE maskN pr_bvh_any(const pr_scene* scene, const pr_rays* rays, const pr_tri_rays* tr,
                           realN tmax, maskN skip, maskN blocked PR_COUNTERS_PARAM)
{
    const pr_box_rays br = pr_box_setup(rays);
#if PR_PACKET_BOUND
    pr_tile_axis axes[3];
    pr_packet_bound(rays, &br, axes);
    const real bound_tmax = pr_hmax(tmax);
#endif
    int stack_node[PR_BVH_STACK];
#if PR_COUNTERS
    maskN stack_want[PR_BVH_STACK];
    maskN want = pr_not(blocked);
#endif
    int top = 0;
    int node = 0;
    for (;;) {
        __global const pr_bvh_node* n = scene->bvh_nodes + node;
        PR_COUNT(nodes, want & pr_not(blocked));
#if PR_PACKET_BOUND
        union { mask8_t v; mask_t s[8]; } survive = {pr_tile_children(n, axes, bound_tmax)};
#endif
        for (int k = 0; k < 8; ++k) {
            const int c = ((__global const int*)&n->child)[k];
            if (c == 0)
                break;
#if PR_PACKET_BOUND
            if (!survive.s[k])
                continue;
#endif
            realN near;
            PR_COUNT(boxes, want & pr_not(blocked));
            /* blocked == 0 rather than ~blocked: a comparison, so the mask
             * and its test stay in mask registers (measured faster, the same
             * lanes: docs/performance.md, "Kernel ideas measured against the
             * frame"). */
            const maskN m = pr_child_hit(n, k, rays, &br, tmax, &near) & (blocked == (maskN)0);
            if (!pr_any(m))
                continue;
            if (c > 0) {
#if PR_COUNTERS
                stack_want[top] = m & want;
#endif
                stack_node[top++] = c;
                continue;
            }
            PR_COUNT_WANT(m & want);
            blocked = pr_leaf_any(scene, rays, tr, c, tmax, skip, blocked PR_COUNTERS_ARG);
            if (pr_all(blocked))
                return blocked;
        }
        if (top == 0)
            return blocked;
        node = stack_node[--top];
#if PR_COUNTERS
        want = stack_want[top];
#endif
    }
}

#endif /* !PR_RAYS || PR_RAY_WIDE */

#if !PR_RAYS && PR_TILE_PACKETS > 1
/* Tiles of primary rays: PR_TILE_PACKETS packets of one work-item walk the
 * tree together. Each node's eight boxes are first tested against the bound
 * of all the tile's rays; only the children that survive are tested per
 * packet, and only for the packets that reached the node. A leaf is
 * intersected only for the packets some lane of which meets its box, and
 * every packet reaches every leaf its lanes meet, so each packet's hits are
 * the packet walk's (the same distances; a tie between two primitives at
 * one distance may go to the other). The stack holds, as the packet walk's
 * does, the pending children of the nodes on one path: the tree's bound on
 * that (kernel/bvh.py) holds here too. */
#if PR_COUNTERS
#error "tiles of primary rays do not count traversal steps (the host builds counting programs with one packet a tile)"
#endif

/* Nearest hits of the tile's packets over the tree, merged into hits[]. */
PR_INLINE void pr_bvh_tile_nearest(const pr_scene* scene, const pr_rays* rays,
                                   const pr_tri_rays* tr, pr_hits* hits)
{
    pr_box_rays br[PR_TILE_PACKETS];
    real packet_tmax[PR_TILE_PACKETS];
    realN ox[PR_TILE_PACKETS], oy[PR_TILE_PACKETS], oz[PR_TILE_PACKETS];
    realN ix[PR_TILE_PACKETS], iy[PR_TILE_PACKETS], iz[PR_TILE_PACKETS];
    maskN fx[PR_TILE_PACKETS], fy[PR_TILE_PACKETS], fz[PR_TILE_PACKETS];
    real tmax = (real)0;
    for (int p = 0; p < PR_TILE_PACKETS; ++p) {
        br[p] = pr_box_setup(rays + p);
        packet_tmax[p] = pr_hmax(hits[p].t);
        tmax = pr_max(tmax, packet_tmax[p]);
        ox[p] = rays[p].o.x; oy[p] = rays[p].o.y; oz[p] = rays[p].o.z;
        ix[p] = br[p].inv.x; iy[p] = br[p].inv.y; iz[p] = br[p].inv.z;
        fx[p] = br[p].flat_x; fy[p] = br[p].flat_y; fz[p] = br[p].flat_z;
    }
    const pr_tile_axis axes[3] = {pr_tile_axis_of(ox, ix, fx, PR_TILE_PACKETS),
                                  pr_tile_axis_of(oy, iy, fy, PR_TILE_PACKETS),
                                  pr_tile_axis_of(oz, iz, fz, PR_TILE_PACKETS)};
    int stack_node[PR_BVH_STACK];
    uint stack_packets[PR_BVH_STACK];
    real stack_t[PR_BVH_STACK];
    int top = 0;
    int node = 0;
    uint active = (1u << PR_TILE_PACKETS) - 1u;  /* the packets that reached the node */
    for (;;) {
        __global const pr_bvh_node* n = scene->bvh_nodes + node;
        union { mask8_t v; mask_t s[8]; } survive = {pr_tile_children(n, axes, tmax)};
        const int base = top;
        for (int k = 0; k < 8; ++k) {
            const int c = ((__global const int*)&n->child)[k];
            if (c == 0)
                break;
            if (!survive.s[k])
                continue;
            /* The packets that go on: for a leaf, those some lane of which
             * meets its box; for an inner node, the first active packet
             * that meets it and every active one after (they are tested at
             * its children: Wald, Boulos and Shirley's first active ray, a
             * packet at a time, which spares each inner child's tests per
             * packet; docs/performance.md, perf-tiles). */
            uint reach = 0u;
            real t = (real)PR_FAR;
            for (int p = 0; p < PR_TILE_PACKETS; ++p) {
                if (!((active >> p) & 1u))
                    continue;
                realN near;
                const maskN m = pr_child_hit(n, k, rays + p, br + p, hits[p].t, &near);
                if (!pr_any(m))
                    continue;
                t = pr_hmin(pr_select((realN)PR_FAR, near, m));
                if (c > 0) {
                    reach = active & ~((1u << p) - 1u);
                    break;
                }
                reach |= 1u << p;
            }
            if (!reach)
                continue;
            if (c < 0) {
                tmax = (real)0;
                for (int p = 0; p < PR_TILE_PACKETS; ++p) {
                    if ((reach >> p) & 1u) {
                        pr_leaf_nearest(scene, rays + p, tr + p, c, hits + p);
                        packet_tmax[p] = pr_hmax(hits[p].t);
                    }
                    tmax = pr_max(tmax, packet_tmax[p]);
                }
                continue;
            }
            int j = top++;
            for (; j > base && stack_t[j - 1] < t; --j) {
                stack_t[j] = stack_t[j - 1];
                stack_node[j] = stack_node[j - 1];
                stack_packets[j] = stack_packets[j - 1];
            }
            stack_t[j] = t;
            stack_node[j] = c;
            stack_packets[j] = reach;
        }
        if (top == 0)
            return;
        --top;
        node = stack_node[top];
        active = stack_packets[top];
    }
}
#endif /* !PR_RAYS && PR_TILE_PACKETS > 1 */

#endif /* PR_HAS_BVH */

#endif
