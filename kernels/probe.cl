/* Reports sizeof and field offsets of the shared structs as the device
 * compiles them; tests/test_layout.py compares with pycl_render/layout.py.
 * The order of entries is the order of layout.STRUCTS. */
#include "common.h"

#define PR_SIZE(type) out[n++] = (int)sizeof(type)
#define PR_FIELD(type, field) \
    out[n++] = (int)((__global const char *)&((__global const type *)base)->field - base)

__kernel void pr_probe_layout(__global int *out, __global const char *base)
{
    int n = 0;
    PR_SIZE(pr_material);
    PR_FIELD(pr_material, diffuse); PR_FIELD(pr_material, ambient);
    PR_FIELD(pr_material, specular); PR_FIELD(pr_material, emission_shininess);
    PR_SIZE(pr_sphere);
    PR_FIELD(pr_sphere, center_radius); PR_FIELD(pr_sphere, material);
    PR_SIZE(pr_plane);
    PR_FIELD(pr_plane, point); PR_FIELD(pr_plane, normal); PR_FIELD(pr_plane, material);
    PR_SIZE(pr_triangle);
    PR_FIELD(pr_triangle, v0); PR_FIELD(pr_triangle, v1); PR_FIELD(pr_triangle, v2);
    PR_SIZE(pr_node8);
    PR_FIELD(pr_node8, lo_x); PR_FIELD(pr_node8, hi_x); PR_FIELD(pr_node8, lo_y);
    PR_FIELD(pr_node8, hi_y); PR_FIELD(pr_node8, lo_z); PR_FIELD(pr_node8, hi_z);
    PR_FIELD(pr_node8, child);
    PR_SIZE(pr_vertex_normals);
    PR_FIELD(pr_vertex_normals, n0); PR_FIELD(pr_vertex_normals, n1); PR_FIELD(pr_vertex_normals, n2);
    PR_SIZE(pr_light);
    PR_FIELD(pr_light, position); PR_FIELD(pr_light, direction); PR_FIELD(pr_light, intensity);
    PR_FIELD(pr_light, attenuation); PR_FIELD(pr_light, spot); PR_FIELD(pr_light, kind);
    PR_SIZE(pr_frame);
    PR_FIELD(pr_frame, eye); PR_FIELD(pr_frame, forward); PR_FIELD(pr_frame, right);
    PR_FIELD(pr_frame, up); PR_FIELD(pr_frame, background); PR_FIELD(pr_frame, ambient);
    PR_FIELD(pr_frame, width); PR_FIELD(pr_frame, height);
    PR_FIELD(pr_frame, n_spheres); PR_FIELD(pr_frame, n_planes); PR_FIELD(pr_frame, n_triangles);
    PR_FIELD(pr_frame, n_lights);
    PR_SIZE(pr_hit);
    PR_FIELD(pr_hit, t); PR_FIELD(pr_hit, u); PR_FIELD(pr_hit, v); PR_FIELD(pr_hit, prim);
    out[n++] = -1;  /* end marker: a host list longer than this is caught */
}
