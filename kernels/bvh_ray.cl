/* Traversal of the binary BVH for one ray per work-item (the rays path,
 * PR_RAYS), the layout GPU ray tracers use (Aila and Laine, "Understanding
 * the Efficiency of Ray Traversal on GPUs", HPG 2009; LuxCoreRender, Radeon
 * Rays, tinybvh): a 64-byte node holds both children's boxes, so one fetch
 * decides which of them the ray enters, and the nearer is taken first, the
 * other left for later. Leaves are tested as they are met. The box,
 * triangle and sphere tests are bvh.cl's and intersect.cl's, over a scalar
 * realN.
 *
 * What is left for later is kept in one bit per level of the path (see
 * pr_ray_walk), PR_RAY_LEVELS levels at most: pycl_render/kernel/bvh.py
 * builds no tree of more than 64 levels, and pycl_render/kernel/packing.py
 * refuses to send a tree deeper than that (a one-line error: never a silent
 * wrong answer); the bound checked here only keeps a tree that got past
 * that from shifting past its bits. */
#ifndef PR_BVH_RAY_CL
#define PR_BVH_RAY_CL

#include "common.h"
#include "intersect.cl"
#include "bvh.cl"

#if PR_HAS_BVH && PR_RAYS && !PR_RAY_WIDE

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

/* Where the walk stands. The default keeps no stack: a trail of one bit
 * per level says which nodes on the path down from the root still have
 * their farther child to visit (Laine 2010's restart trail, resumed from
 * the path's own node through parent links instead of from the root, as
 * in Afra and Szirmay-Kalos 2014); each inner node's spare fields hold
 * its parent and its sibling (bvh.binary_nodes). A ray thus needs three
 * registers where a stack needs PR_RAY_LEVELS entries, which a GPU's
 * compiler puts in scratch memory (docs/design/kernel-paths.md, "GPU
 * resources"), at the cost of one 16-byte fetch of links per level walked
 * back up past the first (slower on a CPU: docs/performance.md, "The trail
 * against the stack build"). It visits the nodes a stack would, in the same
 * order, so images and counts are the stack's. PR_RAY_STACKED = 1 builds
 * the stack instead, kept so that a GPU can time one against the other
 * (scripts/gpu_check.sh); no build option of the host sets it. */
#ifndef PR_RAY_STACKED
#define PR_RAY_STACKED 0
#endif
#if !PR_RAY_STACKED && PR_RAY_LEVELS > 64
#error "the trail holds one level a bit: PR_RAY_LEVELS must be at most 64"
#endif

typedef struct {
#if PR_RAY_STACKED
    int stack[PR_RAY_LEVELS];
    int top;
#else
    ulong trail;  /* bit d: the path's node at depth d has its farther child to visit */
    int depth;    /* of the node being visited, the root 0 */
#endif
} pr_ray_walk;

PR_INLINE pr_ray_walk pr_ray_walk_start(void)
{
    pr_ray_walk w;
#if PR_RAY_STACKED
    w.top = 0;
#else
    w.trail = 0;
    w.depth = 0;
#endif
    return w;
}

/* The next node to visit after `n`, given which inner children
 * the ray entered (leaves already tested): both, the first (child 0 if
 * `first0`), the other left for later; one, it; none, the last one left
 * for later; 0 when none is (the root is no node's child). Past
 * PR_RAY_LEVELS levels nothing more is left for later
 * (pycl_render/kernel/packing.py sends no tree that deep: this only bounds
 * the walk's state). */
PR_INLINE int pr_node2_next(const pr_scene* scene, const pr_node2* n, bool hit0, bool hit1,
                            bool first0, pr_ray_walk* w)
{
#if PR_RAY_STACKED
    (void)scene;
    if (hit0 && hit1) {
        if (w->top < PR_RAY_LEVELS)
            w->stack[w->top++] = first0 ? n->child.y : n->child.x;
        return first0 ? n->child.x : n->child.y;
    }
    if (hit0 || hit1)
        return hit0 ? n->child.x : n->child.y;
    return w->top > 0 ? w->stack[--w->top] : 0;
#else
    /* this level's bit, none past the trail's levels; here - 1: those above */
    const ulong here = w->depth < PR_RAY_LEVELS ? (ulong)1 << w->depth : 0;
    if (hit0 || hit1) {
        const bool both = hit0 && hit1;
        w->trail = (w->trail & (here - 1)) | (both ? here : 0);
        ++w->depth;
        return (both ? first0 : hit0) ? n->child.x : n->child.y;
    }
    const ulong left = w->trail & (here - 1);
    if (!left)
        return 0;
    const int level = 63 - (int)clz(left);  /* the deepest node with a child left */
    w->trail = left ^ ((ulong)1 << level);
    int4 links = n->child;  /* this node's parent (z) and sibling (w) */
    for (; w->depth > level + 1; --w->depth)  /* up to that node's child on the path */
        links = scene->bvh_nodes[links.z].child;
    return links.w;  /* whose sibling is the child left */
#endif
}

/* The nearest hit of the ray over the tree, merged into *hit: the nearer
 * child first. The two children's leaf tests are written out, here and in
 * pr_bvh_any: as a loop over arrays of two they cost gfx90a VGPRs and waves
 * per SIMD (docs/performance.md, "GPU resources, checked without a GPU";
 * scripts/gpu_resources.py). */
PR_INLINE void pr_bvh_nearest(const pr_scene* scene, const pr_rays* rays, const pr_tri_rays* tr,
                              pr_hits* hit PR_COUNTERS_PARAM)
{
    const pr_box_rays br = pr_box_setup(rays);
    pr_ray_walk walk = pr_ray_walk_start();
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
        node = pr_node2_next(scene, &n, hit0, hit1, near0 <= near1, &walk);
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
    pr_ray_walk walk = pr_ray_walk_start();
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
        node = pr_node2_next(scene, &n, hit0, hit1, true, &walk);
    } while (node);
    return (maskN)0;
}

#endif /* PR_HAS_BVH && PR_RAYS && !PR_RAY_WIDE */

#endif
