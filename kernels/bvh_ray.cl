/* Traversal of the binary BVH for one ray per work-item (the rays path,
 * PR_RAYS), the layout GPU ray tracers use (Aila and Laine, "Understanding
 * the Efficiency of Ray Traversal on GPUs", HPG 2009; LuxCoreRender, Radeon
 * Rays, tinybvh): a 64-byte node holds both children's boxes, so one fetch
 * decides which of them the ray enters, and the nearer is taken first, the
 * other pushed. Leaves are tested as they are met. The box, triangle and
 * sphere tests are bvh.cl's and intersect.cl's, over a scalar realN.
 *
 * The stack: PR_RAY_STACK private entries. A ray pushes at most one entry
 * per level below the root, bvh.py builds no tree of more than 64 levels,
 * and packing.py refuses to send a tree deeper than the stack (a one-line
 * error: never a silent wrong answer); the bound checked here only keeps a
 * tree that got past that from writing outside the stack. */
#ifndef PR_BVH_RAY_CL
#define PR_BVH_RAY_CL

#include "common.h"
#include "intersect.cl"
#include "bvh.cl"

#if PR_HAS_BVH && PR_RAYS

/* Fetch node `node` and test the ray against each child's box within
 * (0, tmax), with the entry distances; an empty slot (code 0, a root that
 * is a leaf) is never met. Counted as the packet traversal counts: the
 * node, and each child box tested. */
PR_INLINE pr_node2 pr_node2_visit(const pr_scene* scene, int node, const pr_rays* rays,
                                  const pr_box_rays* br, realN tmax, bool* hit0, bool* hit1,
                                  realN* near0, realN* near1 PR_COUNTERS_PARAM)
{
    const pr_node2 n = scene->bvh_nodes[node];
    PR_COUNT(nodes, (maskN)1);
    PR_COUNT(boxes, (maskN)(n.child.x != 0));
    PR_COUNT(boxes, (maskN)(n.child.y != 0));
    *hit0 = n.child.x != 0 && pr_box_hit(n.c0_xy.x, n.c0_xy.y, n.c0_xy.z, n.c0_xy.w, n.z.x, n.z.y,
                                         rays, br, tmax, near0);
    *hit1 = n.child.y != 0 && pr_box_hit(n.c1_xy.x, n.c1_xy.y, n.c1_xy.z, n.c1_xy.w, n.z.z, n.z.w,
                                         rays, br, tmax, near1);
    return n;
}

/* The next node to visit, given which inner children the ray entered
 * (leaves already tested): both, the first (child 0 if `first0`) and the
 * other pushed; one, it; none, the top of the stack; 0 when the stack is
 * empty too (the root is no node's child). */
PR_INLINE int pr_node2_next(const pr_node2* n, bool hit0, bool hit1, bool first0, int* stack,
                            int* top)
{
    if (hit0 && hit1) {
        if (*top < PR_RAY_STACK)
            stack[(*top)++] = first0 ? n->child.y : n->child.x;
        return first0 ? n->child.x : n->child.y;
    }
    if (hit0 || hit1)
        return hit0 ? n->child.x : n->child.y;
    return *top > 0 ? stack[--*top] : 0;
}

/* The nearest hit of the ray over the tree, merged into *hit: the nearer
 * child first. The two children's leaf tests are written out, here and in
 * pr_bvh_any: as a loop over arrays of two they cost gfx90a 2-4 VGPRs more
 * (pr_trace_rays 94 -> 98, one wave per SIMD fewer; gpu_resources.py). */
PR_INLINE void pr_bvh_nearest(const pr_scene* scene, const pr_rays* rays, const pr_tri_rays* tr,
                              pr_hits* hit PR_COUNTERS_PARAM)
{
    const pr_box_rays br = pr_box_setup(rays);
    int stack[PR_RAY_STACK];
    int top = 0;
    int node = 0;
    PR_COUNT_WANT((maskN)1);
    do {
        bool hit0, hit1;
        realN near0, near1;
        const pr_node2 n = pr_node2_visit(scene, node, rays, &br, hit->t, &hit0, &hit1, &near0,
                                          &near1 PR_COUNTERS_ARG);
        if (hit0 && n.child.x < 0) {
            pr_leaf_nearest(scene, rays, tr, n.child.x, hit PR_COUNTERS_ARG);
            hit0 = false;
        }
        if (hit1 && n.child.y < 0) {
            pr_leaf_nearest(scene, rays, tr, n.child.y, hit PR_COUNTERS_ARG);
            hit1 = false;
        }
        node = pr_node2_next(&n, hit0, hit1, near0 <= near1, stack, &top);
    } while (node);
}

/* Whether the ray is blocked within (0, tmax) by a primitive of the tree
 * other than its `skip` (or already `blocked`): any order, the first
 * blocker ends it. */
PR_INLINE maskN pr_bvh_any(const pr_scene* scene, const pr_rays* rays, const pr_tri_rays* tr,
                           realN tmax, maskN skip, maskN blocked PR_COUNTERS_PARAM)
{
    if (blocked)
        return blocked;
    const pr_box_rays br = pr_box_setup(rays);
    int stack[PR_RAY_STACK];
    int top = 0;
    int node = 0;
    PR_COUNT_WANT((maskN)1);
    do {
        bool hit0, hit1;
        realN near0, near1;
        const pr_node2 n = pr_node2_visit(scene, node, rays, &br, tmax, &hit0, &hit1, &near0,
                                          &near1 PR_COUNTERS_ARG);
        if (hit0 && n.child.x < 0) {
            if (pr_leaf_any(scene, rays, tr, n.child.x, tmax, skip, (maskN)0 PR_COUNTERS_ARG))
                return (maskN)1;
            hit0 = false;
        }
        if (hit1 && n.child.y < 0) {
            if (pr_leaf_any(scene, rays, tr, n.child.y, tmax, skip, (maskN)0 PR_COUNTERS_ARG))
                return (maskN)1;
            hit1 = false;
        }
        node = pr_node2_next(&n, hit0, hit1, true, stack, &top);
    } while (node);
    return (maskN)0;
}

#endif /* PR_HAS_BVH && PR_RAYS */

#endif
