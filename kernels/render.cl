/* Kernel entry points. A render runs, for each pass (one sample index per
 * pixel, k*k passes) and each band of pixels:
 *   pr_trace_primary  primary ray -> nearest hit     (hits[])
 *   pr_shade          hit -> colour with shadow rays (accum[] += colour)
 * Two kernels, so profiling events time intersection and shading apart. */
#include "common.h"
#include "camera.cl"
#include "intersect.cl"
#include "shade.cl"

#define PR_SCENE_PARAMS                                                              \
    __global const pr_frame *restrict frame, __global const pr_sphere *restrict spheres, \
    __global const pr_plane *restrict planes, __global const pr_triangle *restrict triangles, \
    __global const pr_vertex_normals *restrict vertex_normals,                      \
    __global const pr_material *restrict materials, __global const pr_light *restrict lights

PR_INLINE pr_scene pr_make_scene(PR_SCENE_PARAMS)
{
    pr_scene s;
    s.spheres = spheres;
    s.planes = planes;
    s.triangles = triangles;
    s.vertex_normals = vertex_normals;
    s.materials = materials;
    s.lights = lights;
    s.n_spheres = frame->n_spheres;
    s.n_planes = frame->n_planes;
    s.n_triangles = frame->n_triangles;
    s.n_lights = frame->n_lights;
    return s;
}

#define PR_MAKE_SCENE pr_make_scene(frame, spheres, planes, triangles, vertex_normals, materials, lights)

__kernel void pr_trace_primary(PR_SCENE_PARAMS, int first_pixel, int count, int sample,
                               __global pr_hit *restrict hits)
{
    const int i = get_global_id(0);
    if (i >= count)
        return;
    const int pixel = first_pixel + i;
    const pr_scene scene = PR_MAKE_SCENE;
    const pr_ray ray = pr_primary_ray(frame, pixel % frame->width, pixel / frame->width, sample);
    hits[i] = pr_nearest_hit(&scene, ray);
}

__kernel void pr_shade(PR_SCENE_PARAMS, int first_pixel, int count, int sample,
                       __global const pr_hit *restrict hits, __global real4 *restrict accum)
{
    const int i = get_global_id(0);
    if (i >= count)
        return;
    const int pixel = first_pixel + i;
    const pr_scene scene = PR_MAKE_SCENE;
    const pr_hit hit = hits[i];
    real3 color;
    if (hit.prim < 0) {
        color = frame->background.xyz;  /* no ambient, no emission */
    } else {
        const pr_ray ray = pr_primary_ray(frame, pixel % frame->width, pixel / frame->width, sample);
        color = pr_shade_hit(&scene, frame, ray, hit);
    }
    const real4 previous = sample == 0 ? (real4)((real)0) : accum[i];
    accum[i] = previous + (real4)(color, (real)0);
}
