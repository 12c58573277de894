/* Kernel entry points. A render runs, for each pass (one sample index per
 * pixel, k*k passes) and each band of pixels:
 *   pr_trace_primary  primary rays -> nearest hits     (hits[])
 *   pr_shade          hits -> colour with shadow rays  (accum[] += colour)
 *                     and the passes asked for        (pass_sums[] +=, pass_ids[])
 * Two kernels, so profiling events time intersection and shading apart.
 * Each work-item handles PR_LANES consecutive pixels as one ray packet, or
 * in the rays path (PR_LANES = 1) one ray. */
#include "common.h"
#include "camera.cl"
#include "intersect.cl"
#include "trace.cl"
#include "shade.cl"
#include "passes.cl"

#define PR_SCENE_PARAMS                                                              \
    __global const pr_frame *restrict frame, __global const pr_sphere *restrict spheres, \
    __global const pr_plane *restrict planes, __global const pr_triangle *restrict triangles, \
    __global const pr_vertex_normals *restrict vertex_normals,                      \
    __global const pr_vertex_colours *restrict vertex_colours,                      \
    __global const pr_material *restrict materials, __global const pr_light *restrict lights, \
    __global const pr_bvh_node *restrict bvh_nodes, __global const int *restrict bvh_items, \
    __global const pr_texcoords *restrict texcoords,                                \
    __global const pr_texcoords *restrict texcoords1,                               \
    __global const pr_tangents *restrict tangents,                                  \
    __global const pr_texture *restrict textures,                                   \
    __global const pr_texmap *restrict texmaps, __global const uchar4 *restrict texels,      \
    __global const real *restrict srgb

PR_INLINE pr_scene pr_make_scene(PR_SCENE_PARAMS)
{
    pr_scene s;
    s.spheres = spheres;
    s.planes = planes;
    s.triangles = triangles;
    s.vertex_normals = vertex_normals;
    s.vertex_colours = vertex_colours;
    s.materials = materials;
    s.lights = lights;
    s.bvh_nodes = bvh_nodes;
    s.bvh_items = bvh_items;
    s.texcoords = texcoords;
    s.texcoords1 = texcoords1;
    s.tangents = tangents;
    s.textures = textures;
    s.texmaps = texmaps;
    s.texels = texels;
    s.srgb = srgb;
    s.n_spheres = frame->n_spheres;
    s.n_planes = frame->n_planes;
    s.n_triangles = frame->n_triangles;
    s.n_lights = frame->n_lights;
    s.n_coloured = frame->n_coloured;
    s.n_texcoords1 = frame->n_texcoords1;
    s.n_tangents = frame->n_tangents;
    return s;
}

/* Counting builds take one more argument: the counts of each ray, four
 * ints (nodes, boxes, triangles, spheres; see common.h). The host sets
 * those of shadow rays never traced to -1. */
#if PR_COUNTERS
#define PR_COUNTERS_OUT , __global int *restrict counters_out
#else
#define PR_COUNTERS_OUT
#endif

/* The packet kernels are vector code already (one work-item, PR_LANES
 * rays). Intel's CPU compiler would vectorise them across work-items on
 * top of that (every packet op then a gather or a scatter) unless told
 * their vector type: without the hint, Intel's runtime renders and builds
 * many times slower (docs/performance.md, "Intel's runtime against PoCL and
 * Mitsuba 3"). PoCL takes it as a hint: without it, no difference beyond
 * the noise. In the rays path realN is a scalar, and the hint says so. */
#define PR_PACKET_KERNEL __kernel __attribute__((vec_type_hint(realN)))

#define PR_MAKE_SCENE \
    pr_make_scene(frame, spheres, planes, triangles, vertex_normals, vertex_colours, materials, \
                  lights, bvh_nodes,                                                 \
                  bvh_items, texcoords, texcoords1, tangents, textures, texmaps, texels, srgb)

/* Primary rays run over the image in tiles of PR_TILE_W x PR_TILE_H pixels
 * (PR_TILE_W and PR_TILE_PIXELS from the host: pycl_render/kernel/tiles.py
 * maps pixels the same way): on the packets path a tile is PR_TILE_PACKETS
 * packets, each PR_LANES consecutive positions of it (a block of the
 * tile's rows: a block's rays stay closer together through the BVH than a
 * row's, docs/performance.md, "Constants and their figures"); in the rays
 * path a tile is 64 work-items, one work-group. Sample index i of a pass is position i % PR_TILE_PIXELS of
 * tile i / PR_TILE_PIXELS, tiles row by row over the image padded to whole
 * tiles; the host crops the padding. */
#define PR_TILE_H (PR_TILE_PIXELS / PR_TILE_W)

/* Top-left pixel of the tile of sample index `index`: one division per
 * work-item, not per lane. */
PR_INLINE int2 pr_tile_corner(__global const pr_frame* frame, int index)
{
    const int tiles_x = (frame->width + PR_TILE_W - 1) / PR_TILE_W;
    const int tile = index / PR_TILE_PIXELS;
    return (int2)((tile % tiles_x) * PR_TILE_W, (tile / tiles_x) * PR_TILE_H);
}

/* The pixel at position `at` of the tile whose corner is `corner`. */
PR_INLINE int2 pr_tile_pixel(__global const pr_frame* frame, int2 corner, int at)
{
    const int px = corner.x + at % PR_TILE_W, py = corner.y + at / PR_TILE_W;
    /* Padding lanes trace the nearest real pixel's ray; nobody reads them. */
    return (int2)(px < frame->width ? px : frame->width - 1, py < frame->height ? py : frame->height - 1);
}

/* Lane `lane` of the packet starting at `first`; lanes past the end repeat
 * the last ray, so every lane holds a valid ray, and are not written. */
PR_INLINE int pr_lane_pixel(int first, int lane, int count)
{
    return first + lane < count ? first + lane : count - 1;
}

/* Scatter a packet's hits to hits[first ...], lanes below `count` only. */
PR_INLINE void pr_store_hits(pr_hits packet, __global pr_hit* hits, int first, int count)
{
    const pr_lanes t = {packet.t}, u = {packet.u}, v = {packet.v};
    const pr_mask_lanes prim = {packet.prim};
    for (int lane = 0; lane < PR_LANES && first + lane < count; ++lane) {
        pr_hit h;
        h.t = t.s[lane];
        h.u = u.s[lane];
        h.v = v.s[lane];
        h.prim = (int)prim.s[lane];
        hits[first + lane] = h;
    }
}

/* The packet of primary rays at positions at ... at + PR_LANES - 1 of the
 * tile whose corner is `corner`. Unrolled, so lanes are assembled in
 * registers: a vector load after eight scalar stores would stall on store
 * forwarding. */
PR_INLINE pr_rays pr_primary_packet(__global const pr_frame* frame, int2 corner, int at, int sample)
{
    pr_lanes ox, oy, oz, dx, dy, dz;
#pragma unroll
    for (int lane = 0; lane < PR_LANES; ++lane) {
        const int2 pixel = pr_tile_pixel(frame, corner, at + lane);
        const pr_ray ray = pr_primary_ray(frame, pixel.x, pixel.y, sample);
        ox.s[lane] = ray.o.x; oy.s[lane] = ray.o.y; oz.s[lane] = ray.o.z;
        dx.s[lane] = ray.d.x; dy.s[lane] = ray.d.y; dz.s[lane] = ray.d.z;
    }
    const pr_rays rays = {{ox.v, oy.v, oz.v}, {dx.v, dy.v, dz.v}};
    return rays;
}

/* The packet of a caller's rays from `first` (lanes past `count` repeat the last). */
PR_INLINE pr_rays pr_given_packet(__global const real4* origins, __global const real4* directions,
                                  int first, int count)
{
    pr_lanes ox, oy, oz, dx, dy, dz;
#pragma unroll
    for (int lane = 0; lane < PR_LANES; ++lane) {
        const int i = pr_lane_pixel(first, lane, count);
        ox.s[lane] = origins[i].x; oy.s[lane] = origins[i].y; oz.s[lane] = origins[i].z;
        dx.s[lane] = directions[i].x; dy.s[lane] = directions[i].y; dz.s[lane] = directions[i].z;
    }
    const pr_rays rays = {{ox.v, oy.v, oz.v}, {dx.v, dy.v, dz.v}};
    return rays;
}

#if PR_TILE_PACKETS > 1
/* The nearest hits of a tile's packets, stored from hits[first] on (those
 * below `count`). */
PR_INLINE void pr_trace_tile(const pr_scene* scene, const pr_rays* rays, __global pr_hit* hits,
                             int first, int count)
{
    pr_hits tile_hits[PR_TILE_PACKETS];
    pr_nearest_hits_tile(scene, rays, tile_hits);
    for (int p = 0; p < PR_TILE_PACKETS; ++p)
        pr_store_hits(tile_hits[p], hits, first + p * PR_LANES, count);
}
#endif

/* With tiles (PR_TILE_PACKETS > 1), a work-item traces a whole tile, its
 * packets walking the tree together (bvh.cl, pr_bvh_tile_nearest): packet
 * p is positions p * PR_LANES ... of the tile, the packet pr_shade then
 * takes. Else a work-item traces one packet: bands and passes hold whole
 * tiles, so its first ray is position `at` of its tile. */
PR_PACKET_KERNEL void pr_trace_primary(PR_SCENE_PARAMS, int first_pixel, int count, int sample,
                               __global pr_hit *restrict hits PR_COUNTERS_OUT)
{
    const int first = get_global_id(0) * PR_LANES * PR_TILE_PACKETS;
    if (first >= count)
        return;
    const pr_scene scene = PR_MAKE_SCENE;
    const int2 corner = pr_tile_corner(frame, first_pixel + first);
#if PR_TILE_PACKETS > 1
    pr_rays rays[PR_TILE_PACKETS];
    for (int p = 0; p < PR_TILE_PACKETS; ++p)
        rays[p] = pr_primary_packet(frame, corner, p * PR_LANES, sample);
    pr_trace_tile(&scene, rays, hits, first, count);
#else
    const pr_rays rays = pr_primary_packet(frame, corner, (first_pixel + first) % PR_TILE_PIXELS,
                                           sample);
    PR_COUNTERS_BEGIN;
    pr_store_hits(pr_nearest_hit(&scene, &rays PR_COUNTERS_ARG), hits, first, count);
#if PR_COUNTERS
    /* per sample pass, the band's rays in order */
    pr_store_counters(counters, (maskN)-1, count - first,
                      counters_out + 4 * (sample * count + first), 1);
#endif
#endif
}

/* One lane's shading inputs, as pr_shade gathers them. */
typedef struct {
    real3 p, ps, n, ng, v, kd, ks, color, scale;
    real radius, shininess;
    int prim, active;
} pr_lane_input;

PR_PACKET_KERNEL void pr_shade(PR_SCENE_PARAMS, int first_pixel, int count, int sample,
                       __global const pr_hit *restrict hits, __global real4 *restrict accum,
                       __global int *restrict shadow_rays PR_PASS_SUMS_PARAM PR_PASS_IDS_PARAM
                       PR_COUNTERS_OUT)
{
    const int first = get_global_id(0) * PR_LANES;
    if (first >= count)
        return;
    const pr_scene scene = PR_MAKE_SCENE;

    /* Gather each lane's surface and material; lanes that hit nothing take
     * the background (no ambient, no emission) and a harmless dummy surface.
     * In two loops: the per-lane work in a rolled loop into private memory
     * (unrolled, PoCL's first-launch compile of pr_shade is far slower:
     * docs/performance.md, "Constants and their figures"), then an unrolled
     * one that assembles the packet's vectors in registers (a vector load
     * after scalar stores would stall on store forwarding). */
    pr_lane_input in[PR_LANES];
    const int2 corner = pr_tile_corner(frame, first_pixel + first);
    const int at = (first_pixel + first) % PR_TILE_PIXELS;
#if PR_PASS_SUMS || PR_PASS_IDS
    const int band_top = pr_tile_corner(frame, first_pixel).y;  /* bands are whole tile rows */
#endif
    for (int lane = 0; lane < PR_LANES; ++lane) {
        const int i = first + lane;  /* whole tiles: every lane is a sample of this pass */
        const pr_hit hit = hits[i];
        pr_lane_input* o = in + lane;
#if PR_PASS_SUMS || PR_PASS_IDS
        pr_pass_values pass = pr_pass_miss();
#endif
        if (hit.prim < 0) {
            o->color = frame->background.xyz;
            o->p = o->ps = (real3)((real)0);
            o->n = o->ng = o->v = (real3)((real)0, (real)0, (real)1);
            o->kd = o->ks = (real3)((real)0);
            o->scale = (real3)((real)1);
            o->shininess = (real)1;
            o->radius = (real)0;
            o->prim = -1;
            o->active = 0;
        } else {
            const int2 pixel = pr_tile_pixel(frame, corner, at + lane);
            const pr_ray ray = pr_primary_ray(frame, pixel.x, pixel.y, sample);
            const pr_surface s = pr_surface_at(&scene, ray, hit);
            const pr_material_values m = pr_material_at(&scene, scene.materials + s.material, &s);
            const real3 kd = m.kd;
            o->color = m.ke + frame->ambient.xyz * m.ka;
            o->p = s.p;
            o->ps = s.ps;
            o->n = s.n;
            o->ng = s.ng;
            o->v = -ray.d;
            o->scale = s.scale;
            o->radius = s.radius;
            o->shininess = m.n;
            o->kd = kd;
            o->ks = m.ks;
            o->prim = hit.prim;
            o->active = -1;
#if PR_PASS_SUMS || PR_PASS_IDS
            pass = pr_pass_hit(frame, ray, hit, &s, kd);
#endif
        }
#if PR_PASS_SUMS || PR_PASS_IDS
        const int in_band = pr_band_pixel(frame, band_top, corner, at + lane);
#endif
#if PR_PASS_SUMS
        if (in_band >= 0)
            pr_store_pass_sums(&pass, pass_sums, count, in_band, sample == 0);
#endif
#if PR_PASS_IDS
        if (in_band >= 0 && sample == pr_centre_sample(frame->samples_k))
            pr_store_pass_ids(&pass, pass_ids, count, in_band);
#endif
    }
    pr_lanes px, py, pz, qx, qy, qz, nx, ny, nz, gx, gy, gz, vx, vy, vz, sx, sy, sz, radius,
        shininess;
    pr_lanes kdr, kdg, kdb, ksr, ksg, ksb, cr, cg, cb;
    pr_mask_lanes prim, active;
#pragma unroll
    for (int lane = 0; lane < PR_LANES; ++lane) {
        const pr_lane_input o = in[lane];
        px.s[lane] = o.p.x; py.s[lane] = o.p.y; pz.s[lane] = o.p.z;
        qx.s[lane] = o.ps.x; qy.s[lane] = o.ps.y; qz.s[lane] = o.ps.z;
        nx.s[lane] = o.n.x; ny.s[lane] = o.n.y; nz.s[lane] = o.n.z;
        gx.s[lane] = o.ng.x; gy.s[lane] = o.ng.y; gz.s[lane] = o.ng.z;
        vx.s[lane] = o.v.x; vy.s[lane] = o.v.y; vz.s[lane] = o.v.z;
        sx.s[lane] = o.scale.x; sy.s[lane] = o.scale.y; sz.s[lane] = o.scale.z;
        radius.s[lane] = o.radius;
        shininess.s[lane] = o.shininess;
        kdr.s[lane] = o.kd.x; kdg.s[lane] = o.kd.y; kdb.s[lane] = o.kd.z;
        ksr.s[lane] = o.ks.x; ksg.s[lane] = o.ks.y; ksb.s[lane] = o.ks.z;
        cr.s[lane] = o.color.x; cg.s[lane] = o.color.y; cb.s[lane] = o.color.z;
        prim.s[lane] = o.prim;
        active.s[lane] = o.active;
    }

    pr_vec color = {cr.v, cg.v, cb.v};
    const pr_shading s = {{px.v, py.v, pz.v}, {qx.v, qy.v, qz.v}, {nx.v, ny.v, nz.v},
                          {gx.v, gy.v, gz.v},
                          {vx.v, vy.v, vz.v}, {sx.v, sy.v, sz.v}, radius.v, {kdr.v, kdg.v, kdb.v},
                          {ksr.v, ksg.v, ksb.v}, shininess.v, prim.v, active.v};
    int traced = 0;
    if (pr_any(s.active))
        pr_add_lights(&scene, &s, &color, &traced
#if PR_COUNTERS
                      , counters_out + 4 * scene.n_lights * (sample * count + first), count - first
#endif
                      );
    if (traced)
        atomic_add(shadow_rays + sample, traced);  /* one counter per sample pass */

    cr.v = color.x;
    cg.v = color.y;
    cb.v = color.z;
    for (int lane = 0; lane < PR_LANES && first + lane < count; ++lane) {
        const real4 previous = sample == 0 ? (real4)((real)0) : accum[first + lane];
        accum[first + lane] = previous + (real4)(cr.s[lane], cg.s[lane], cb.s[lane], (real)0);
    }
}

/* Arbitrary rays, for tests and benchmarks: the nearest hit of each ray
 * (directions need not be unit; t is in their units). */
PR_PACKET_KERNEL void pr_trace_rays(PR_SCENE_PARAMS, int count, __global const real4 *restrict origins,
                            __global const real4 *restrict directions, __global pr_hit *restrict hits
                            PR_COUNTERS_OUT)
{
    const int first = get_global_id(0) * PR_LANES * PR_TILE_PACKETS;
    if (first >= count)
        return;
    const pr_scene scene = PR_MAKE_SCENE;
#if PR_TILE_PACKETS > 1
    /* Consecutive packets as a tile: its bound holds whatever the rays are,
     * and culls the more, the more coherent the caller's order makes them. */
    pr_rays rays[PR_TILE_PACKETS];
    for (int p = 0; p < PR_TILE_PACKETS; ++p)
        rays[p] = pr_given_packet(origins, directions, first + p * PR_LANES, count);
    pr_trace_tile(&scene, rays, hits, first, count);
#else
    const pr_rays rays = pr_given_packet(origins, directions, first, count);
    PR_COUNTERS_BEGIN;
    pr_store_hits(pr_nearest_hit(&scene, &rays PR_COUNTERS_ARG), hits, first, count);
#if PR_COUNTERS
    pr_store_counters(counters, (maskN)-1, count - first, counters_out + 4 * first, 1);
#endif
#endif
}

/* Arbitrary shadow rays: 1 where anything lies within (0, tmax). */
PR_PACKET_KERNEL void pr_occluded_rays(PR_SCENE_PARAMS, int count, __global const real4 *restrict origins,
                               __global const real4 *restrict directions,
                               __global const real *restrict tmax, __global int *restrict occluded
                               PR_COUNTERS_OUT)
{
    const int first = get_global_id(0) * PR_LANES;
    if (first >= count)
        return;
    const pr_scene scene = PR_MAKE_SCENE;
    const pr_rays rays = pr_given_packet(origins, directions, first, count);
    pr_lanes far;
#pragma unroll
    for (int lane = 0; lane < PR_LANES; ++lane)
        far.s[lane] = tmax[pr_lane_pixel(first, lane, count)];
    PR_COUNTERS_BEGIN;
    const pr_mask_lanes blocked = {pr_any_hit(&scene, &rays, far.v, (maskN)-1, (maskN)-1
                                              PR_COUNTERS_ARG)};
#if PR_COUNTERS
    pr_store_counters(counters, (maskN)-1, count - first, counters_out + 4 * first, 1);
#endif
    for (int lane = 0; lane < PR_LANES && first + lane < count; ++lane)
        occluded[first + lane] = blocked.s[lane] != 0;
}
