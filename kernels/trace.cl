/* Nearest hit (primary rays) and any hit (shadow rays) of a packet over
 * the whole scene: planes in a linear loop; spheres and triangles through
 * the BVH when the build has one (PR_HAS_BVH), else in linear loops too. */
#ifndef PR_TRACE_CL
#define PR_TRACE_CL

#include "common.h"
#include "intersect.cl"
#include "bvh.cl"
#include "bvh_ray.cl"

/* The nearest hit of every lane over the primitives outside the tree. */
PR_INLINE pr_hits pr_nearest_untreed(const pr_scene* scene, const pr_rays* rays PR_COUNTERS_PARAM)
{
    pr_hits hit;
    hit.t = (realN)PR_FAR;
    hit.u = hit.v = (realN)0;
    hit.prim = (maskN)-1;
#if PR_HAS_SPHERES && !PR_HAS_BVH
    for (int i = 0; i < scene->n_spheres; ++i) {
        PR_COUNT(spheres, (maskN)-1);
        const realN t = pr_intersect_sphere(scene->spheres[i].center_radius, rays, hit.t);
        const maskN closer = t > (realN)0;
        hit.t = pr_select(hit.t, t, closer);
        hit.prim = pr_select(hit.prim, (maskN)i, closer);
    }
#endif
#if PR_HAS_PLANES
    for (int i = 0; i < scene->n_planes; ++i) {
        const realN t = pr_intersect_plane(scene->planes[i].point, scene->planes[i].normal, rays, hit.t);
        const maskN closer = t > (realN)0;
        hit.t = pr_select(hit.t, t, closer);
        hit.prim = pr_select(hit.prim, (maskN)(scene->n_spheres + i), closer);
    }
#endif
    return hit;
}

/* The nearest hit of every lane over every primitive. */
PR_INLINE pr_hits pr_nearest_hit(const pr_scene* scene, const pr_rays* rays PR_COUNTERS_PARAM)
{
    pr_hits hit = pr_nearest_untreed(scene, rays PR_COUNTERS_ARG);
#if PR_HAS_BVH
    const pr_tri_rays tr = pr_triangle_setup(rays);
    pr_bvh_nearest(scene, rays, &tr, &hit PR_COUNTERS_ARG);
#elif PR_HAS_TRIANGLES
    const pr_tri_rays tr = pr_triangle_setup(rays);
    PR_COUNT_WANT((maskN)-1);
    pr_triangles_nearest(scene, &tr, 0, scene->n_triangles, &hit PR_COUNTERS_ARG);
#endif
    return hit;
}

#if !PR_RAYS && PR_TILE_PACKETS > 1
/* The nearest hits of a tile's packets, rays[0 .. PR_TILE_PACKETS - 1],
 * over every primitive: the tree walked by the whole tile (bvh.cl). */
PR_INLINE void pr_nearest_hits_tile(const pr_scene* scene, const pr_rays* rays, pr_hits* hits)
{
    pr_tri_rays tr[PR_TILE_PACKETS];
    for (int p = 0; p < PR_TILE_PACKETS; ++p) {
        hits[p] = pr_nearest_untreed(scene, rays + p);
        tr[p] = pr_triangle_setup(rays + p);
    }
    pr_bvh_tile_nearest(scene, rays, tr, hits);
}
#endif

/* Per lane, whether anything lies on the ray within (0, tmax), ignoring
 * the lane's primitive `skip` (the surface the ray leaves: a plane or
 * triangle cannot shadow a point of itself, nor a sphere from outside; a
 * sphere seen from inside, which can, is decided by the caller). Lanes
 * outside `active` count as blocked; the search stops once every lane is. */
PR_INLINE maskN pr_any_hit(const pr_scene* scene, const pr_rays* rays, realN tmax, maskN skip,
                           maskN active PR_COUNTERS_PARAM)
{
    maskN blocked = pr_not(active);
#if PR_HAS_SPHERES && !PR_HAS_BVH
    for (int i = 0; i < scene->n_spheres; ++i) {
        PR_COUNT(spheres, pr_not(blocked));
        const realN t = pr_intersect_sphere(scene->spheres[i].center_radius, rays, tmax);
        blocked |= (t > (realN)0) & (skip != (maskN)i);
        if (pr_all(blocked))
            return blocked;
    }
#endif
#if PR_HAS_PLANES
    for (int i = 0; i < scene->n_planes; ++i) {
        const realN t = pr_intersect_plane(scene->planes[i].point, scene->planes[i].normal, rays, tmax);
        blocked |= (t > (realN)0) & (skip != (maskN)(scene->n_spheres + i));
        if (pr_all(blocked))
            return blocked;
    }
#endif
#if PR_HAS_BVH
    const pr_tri_rays tr = pr_triangle_setup(rays);
    blocked = pr_bvh_any(scene, rays, &tr, tmax, skip, blocked PR_COUNTERS_ARG);
#elif PR_HAS_TRIANGLES
    const pr_tri_rays tr = pr_triangle_setup(rays);
    PR_COUNT_WANT((maskN)-1);
    for (int first = 0; first < scene->n_triangles && !pr_all(blocked); first += PR_ANY_GROUP) {
        const int end = first + PR_ANY_GROUP < scene->n_triangles ? first + PR_ANY_GROUP
                                                                  : scene->n_triangles;
        blocked = pr_triangles_any(scene, &tr, first, end, tmax, skip, blocked PR_COUNTERS_ARG);
    }
#endif
    return blocked;
}

#endif
