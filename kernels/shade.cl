/* The local illumination contract (spec: "Colour at a hit"):
 *   I = Ke + Ia*ka + sum_i S_i * spot_i * fat_i * Isource_i
 *                         * [kd * max(L_i.N, 0) + lum_i * ks * spec_i]  */
#ifndef PR_SHADE_CL
#define PR_SHADE_CL

#include "common.h"
#include "camera.cl"
#include "intersect.cl"
#include "trace.cl"

PR_INLINE real pr_max3(real3 v)
{
    return pr_max(v.x, pr_max(v.y, v.z));
}

/* Surface data at one lane's hit, with the point snapped back onto the
 * primitive (gathered per lane: each lane may hit another primitive). */
typedef struct {
    real3 p;          /* hit point */
    real3 ps;         /* where its shadow rays start, before the offset (see pr_smooth_point) */
    real3 n;          /* unit shading normal, on the side the viewer sees */
    real3 ng;         /* unit geometric normal (either side: outward on spheres) */
    real3 scale;      /* per axis, the largest coordinate of the primitive (and p):
                         bounds p's error on that axis */
    real radius;      /* the hit sphere's radius; 0 on flat primitives */
    int material;
#if PR_HAS_UV
    int textured;     /* whether the hit triangle has texture coordinates */
    real2 uv;         /* its texture coordinates at the hit */
#endif
#if PR_PASS_UV
    real2 uv_shift;   /* what makes uv the file's (the packing moved each face's) */
#endif
#if PR_TEXCOORD_1
    real2 uv1;        /* the second set's coordinates at the hit (glTF TEXCOORD_1) */
#endif
#if PR_VERTEX_COLOURS
    real3 colour;     /* the vertex colours blended at the hit (white off meshes) */
#endif
} pr_surface;

/* Hanika, "Hacking the Shadow Terminator" (Ray Tracing Gems II, ch. 4), as
 * Blender Cycles offsets its shadow rays: a point of a smooth triangle moved
 * off the flat face onto the curved surface its vertex normals describe.
 * For each corner, the point is projected onto the corner's tangent plane
 * when it lies below it; the projections are blended with the barycentric
 * weights. Shadow rays starting there do not catch the neighbouring
 * faces that a faceted low-poly surface puts in the way just past the
 * shading normal's terminator. Normals na, nb, nc are on the viewer's side. */
PR_INLINE real3 pr_smooth_point(real3 p, __global const pr_triangle* tri, real3 na, real3 nb,
                                real3 nc, real w, real u, real v)
{
    const real da = pr_min(pr_dot(p - tri->v0.xyz, na), (real)0);
    const real db = pr_min(pr_dot(p - tri->v1.xyz, nb), (real)0);
    const real dc = pr_min(pr_dot(p - tri->v2.xyz, nc), (real)0);
    return p - (w * da) * na - (u * db) * nb - (v * dc) * nc;
}

/* The two sets of texture coordinates at a surface, for pr_sample_map. */
#if PR_TEXCOORD_1
#define PR_UV_ARGS(s) (s)->uv, (s)->uv1
#else
#define PR_UV_ARGS(s) (s)->uv, (s)->uv
#endif

#if PR_MAP_NORMAL
/* The shading normal n through a tangent-space normal map (spec, "Normal
 * and bump maps"): MikkTSpace's per-pixel transform, with the blended,
 * unnormalised tangent T and normal n0 and B = sign (n0 x T), which the
 * bakers invert. Without a usable frame or result, n as it was. */
PR_INLINE real3 pr_normal_mapped(const pr_scene* scene, int map, __global const pr_tangents* tf,
                                 real3 n0, real3 n, const pr_surface* s, real w, real u, real v)
{
    const real3 t = w * tf->t0.xyz + u * tf->t1.xyz + v * tf->t2.xyz;
    if (!(pr_dot(t, t) > (real)PR_MIN_LENGTH2))
        return n;
    const real sign = w * tf->t0.w + u * tf->t1.w + v * tf->t2.w < (real)0 ? (real)-1 : (real)1;
    const real4 texel = pr_sample_map(scene, map, PR_UV_ARGS(s), 0);
    const real scale = scene->texmaps[map].u_row.w;
    const real3 b = sign * pr_cross(n0, t);
    const real3 mapped = (((real)2 * texel.x - (real)1) * scale) * t +
                         (((real)2 * texel.y - (real)1) * scale) * b +
                         ((real)2 * texel.z - (real)1) * n0;
    return pr_dot(mapped, mapped) > (real)PR_MIN_LENGTH2 ? pr_normalize(mapped) : n;
}
#endif

#if PR_MAP_BUMP
/* The shading normal n through a bump map of height h = scale x its value
 * (spec, "Normal and bump maps"; Mitsuba 3's bumpmap): the surface's
 * derivatives dP/du, dP/dv moved along n by dh/du, dh/dv, their cross
 * product on n's side. Each derivative is taken times the face's
 * texture-space determinant (a positive factor of the cross product) so
 * that no division can overflow; a face whose texture coordinates have no
 * area keeps n. */
PR_INLINE real3 pr_bump_mapped(const pr_scene* scene, int map, __global const pr_triangle* tri,
                               int coords, real3 n, const pr_surface* s)
{
    __global const pr_texcoords* tc = scene->texcoords + coords;
#if PR_TEXCOORD_1
    if (scene->texmaps[map].uv_set)
        tc = coords < scene->n_texcoords1 ? scene->texcoords1 + coords : tc;
#endif
    const real2 d1 = tc->uv01.zw - tc->uv01.xy, d2 = tc->uv2.xy - tc->uv01.xy;
    const real det = d1.x * d2.y - d2.x * d1.y;
    if (!(det != (real)0))
        return n;
    const real3 e1 = tri->v1.xyz - tri->v0.xyz, e2 = tri->v2.xyz - tri->v0.xyz;
    const real3 dpdu = d2.y * e1 - d1.y * e2, dpdv = d1.x * e2 - d2.x * e1;  /* times det */
    const real2 grad = pr_map_gradient(scene, map, PR_UV_ARGS(s)) *
                       (scene->texmaps[map].u_row.w * det);
    const real3 du = dpdu + (grad.x - pr_dot(n, dpdu)) * n;
    const real3 dv = dpdv + (grad.y - pr_dot(n, dpdv)) * n;
    const real3 bumped = pr_unit_normal(du, dv);
    if (!(pr_dot(bumped, bumped) > (real)0.5))
        return n;
    return pr_dot(bumped, n) < (real)0 ? -bumped : bumped;
}
#endif

PR_INLINE pr_surface pr_surface_at(const pr_scene* scene, pr_ray ray, pr_hit hit)
{
    pr_surface s;
    const real3 p = ray.o + hit.t * ray.d;
    int prim = hit.prim;
    s.radius = (real)0;
#if PR_HAS_UV
    s.textured = 0;
    s.uv = (real2)((real)0, (real)0);
#endif
#if PR_PASS_UV
    s.uv_shift = (real2)((real)0, (real)0);
#endif
#if PR_TEXCOORD_1
    s.uv1 = (real2)((real)0, (real)0);
#endif
#if PR_VERTEX_COLOURS
    s.colour = (real3)((real)1);
#endif
    /* Re-deriving P from the primitive makes its error relative to the
     * primitive's coordinates, not to the eye distance, which the ulp-sized
     * shadow-ray offset below relies on. */
#if PR_HAS_SPHERES
    if (prim < scene->n_spheres) {
        const real4 cr = scene->spheres[prim].center_radius;
        s.ng = pr_normalize_any(p - cr.xyz);
        s.n = s.ng;
        s.p = cr.xyz + cr.w * s.ng;
        s.ps = s.p;
        s.scale = (real3)(pr_max3(pr_abs3(cr.xyz)) + cr.w);
        s.radius = cr.w;
        s.material = scene->spheres[prim].material;
    }
#endif
    prim -= scene->n_spheres;
#if PR_HAS_PLANES
    if (prim >= 0 && prim < scene->n_planes) {
        const pr_plane pl = scene->planes[prim];
        s.ng = pl.normal.xyz;
        s.n = s.ng;
        s.p = p - pr_dot(p - pl.point.xyz, s.ng) * s.ng;
        s.ps = s.p;
        /* the projection mixes the axes: every axis takes the largest */
        s.scale = (real3)(pr_max(pr_max3(pr_abs3(s.p)), pr_max3(pr_abs3(pl.point.xyz))));
        s.material = pl.material;
    }
#endif
    prim -= scene->n_planes;
#if PR_HAS_TRIANGLES
    if (prim >= 0) {
        __global const pr_triangle* tri = scene->triangles + prim;
        const real w = (real)1 - hit.u - hit.v;
        /* p = w v0 + u v1 + v v2 rounds on each axis by that axis's
         * magnitudes alone; o + t d by the eye's and the distance's. The
         * point with the smaller bound is taken: the corners' for a
         * primitive small beside its distance (whose error the offset must
         * not grow with), the ray's on a ground whose corners lie far away
         * (where the blend misses a small occluder's shadow; the spec's
         * "Shadow-ray origins" gives the figures). */
        const real3 a0 = pr_abs3(tri->v0.xyz), a1 = pr_abs3(tri->v1.xyz), a2 = pr_abs3(tri->v2.xyz);
        const real3 corners = (real3)(pr_max(a0.x, pr_max(a1.x, a2.x)),
                                      pr_max(a0.y, pr_max(a1.y, a2.y)),
                                      pr_max(a0.z, pr_max(a1.z, a2.z)));
        const real3 along = pr_abs3(ray.o) + pr_abs3(hit.t * ray.d);
        if (pr_max3(along) < pr_max3(corners)) {
            s.p = p;
            s.scale = along;
        } else {
            s.p = w * tri->v0.xyz + hit.u * tri->v1.xyz + hit.v * tri->v2.xyz;
            s.scale = corners;
        }
        s.ng = pr_unit_normal(tri->v1.xyz - tri->v0.xyz, tri->v2.xyz - tri->v0.xyz);
        s.n = s.ng;
#if PR_MAP_NORMAL
        real3 n0 = s.ng;  /* the normal map's frame's normal: the blend, not normalised */
#endif
#if PR_HAS_SMOOTH
        const int smooth = pr_triangle_smooth(tri);
        if (smooth >= 0) {
            __global const pr_vertex_normals* vn = scene->vertex_normals + smooth;
            const real3 n = w * vn->n0.xyz + hit.u * vn->n1.xyz + hit.v * vn->n2.xyz;
            if (pr_dot(n, n) > (real)PR_MIN_LENGTH2) {
                s.n = pr_normalize(n);
#if PR_MAP_NORMAL
                n0 = n;
#endif
            }
            const real side = pr_dot(s.ng, ray.d) > (real)0 ? (real)-1 : (real)1;
            s.ps = pr_smooth_point(s.p, tri, side * vn->n0.xyz, side * vn->n1.xyz,
                                   side * vn->n2.xyz, w, hit.u, hit.v);
        } else
#endif
        s.ps = s.p;
        s.material = pr_triangle_material(tri);
#if PR_VERTEX_COLOURS
        if (prim < scene->n_coloured) {
            __global const pr_vertex_colours* vc = scene->vertex_colours + prim;
            s.colour = w * vc->c0.xyz + hit.u * vc->c1.xyz + hit.v * vc->c2.xyz;
        }
#endif
#if PR_HAS_UV
        const int coords = pr_triangle_texcoords(tri);
        if (coords >= 0) {
            __global const pr_texcoords* tc = scene->texcoords + coords;
            s.textured = 1;
            s.uv = w * tc->uv01.xy + hit.u * tc->uv01.zw + hit.v * tc->uv2.xy;
#if PR_TEXCOORD_1
            if (coords < scene->n_texcoords1) {
                __global const pr_texcoords* tc1 = scene->texcoords1 + coords;
                s.uv1 = w * tc1->uv01.xy + hit.u * tc1->uv01.zw + hit.v * tc1->uv2.xy;
            }
#endif
#if PR_PASS_UV
            s.uv_shift = tc->uv2.zw;
#endif
#if PR_MAP_NORMAL || PR_MAP_BUMP
            __global const pr_material* m = scene->materials + s.material;
#endif
#if PR_MAP_NORMAL
            if (m->normal_map >= 0 && coords < scene->n_tangents)
                s.n = pr_normal_mapped(scene, m->normal_map, scene->tangents + coords, n0, s.n,
                                       &s, w, hit.u, hit.v);
#endif
#if PR_MAP_BUMP
            if (m->bump_map >= 0)
                s.n = pr_bump_mapped(scene, m->bump_map, tri, coords, s.n, &s);
#endif
        }
#endif
    }
#endif
    /* Lit on the side the viewer sees, which the geometric normal alone
     * decides (spec, "Hits"): N turns with it, never by its own sign, which
     * would light the dark side's silhouette of a smooth low-poly mesh,
     * where N.V is slightly negative. */
    if (pr_dot(s.ng, ray.d) > (real)0)
        s.n = -s.n;
    return s;
}

/* The material's parameters at a surface point, each from its map where it
 * has one (spec, "Textures"): kd, ka, ks and Ke multiplied by their maps'
 * colours (ka by the diffuse map's where it has none of its own), n by a
 * scalar map's value (MTL) or through a glTF roughness. */
typedef struct {
    real3 kd, ka, ks, ke;
    real n;
} pr_material_values;

PR_INLINE pr_material_values pr_material_at(const pr_scene* scene, __global const pr_material* m,
                                            const pr_surface* s)
{
    pr_material_values v;
    v.kd = m->diffuse.xyz;
    v.ka = m->ambient.xyz;
    v.ks = m->specular.xyz;
    v.ke = m->emission_shininess.xyz;
    v.n = m->emission_shininess.w;
#if PR_VERTEX_COLOURS
    v.kd *= s->colour;  /* glTF: COLOR_0 multiplies the base colour (and ka follows kd) */
    v.ka *= s->colour;
#endif
#if PR_HAS_MAPS
    if (s->textured) {
#if PR_HAS_TEXTURES
        if (m->diffuse_map >= 0) {
            const real3 t = pr_map_colour(scene, m->diffuse_map, PR_UV_ARGS(s));
            v.kd *= t;
            v.ka *= t;
        }
#endif
#if PR_MAP_AMBIENT
        if (m->ambient_map >= 0)
            v.ka = m->ambient.xyz * pr_map_colour(scene, m->ambient_map, PR_UV_ARGS(s));
#endif
#if PR_MAP_SPECULAR
        if (m->specular_map >= 0)
            v.ks *= pr_map_colour(scene, m->specular_map, PR_UV_ARGS(s));
#endif
#if PR_MAP_SPECULAR_WEIGHT
        if (m->specular_weight_map >= 0)
            v.ks *= pr_map_scalar(scene, m->specular_weight_map, PR_UV_ARGS(s));
#endif
#if PR_MAP_SHININESS
        if (m->shininess_map >= 0) {
            const real value = pr_map_scalar(scene, m->shininess_map, PR_UV_ARGS(s));
            if (m->roughness < (real)0) {
                v.n *= value;
            } else {  /* Walter et al.'s n = 2 / alpha^2 - 2, alpha = r^2, as the factor's */
                const real r = pr_min(pr_max(m->roughness * value, (real)0), (real)1);
                const real r2 = r * r;
                v.n = pr_max((real)1, (real)2 / pr_max(r2 * r2, (real)1e-4) - (real)2);
            }
        }
#endif
#if PR_MAP_EMISSION
        if (m->emission_map >= 0)
            v.ke *= pr_map_colour(scene, m->emission_map, PR_UV_ARGS(s));
#endif
    }
#endif
    return v;
}

/* base^n per lane for base in (0, 1] (callers mask base > 0), any n >= 0:
 * finite, in [0, 1], and exactly 1 for n = 0 or base = 1. When every lane
 * has an integer n (the usual shininess and falloff), by repeated squaring:
 * about log2(n) ulps, and faster than PoCL's pow() (docs/performance.md,
 * "Constants and their figures"). Otherwise as exp2(n log2 b), whose
 * exponent is <= 0: no overflow. Squares and products below 2^-64 are
 * flushed to 0 (the answer is below that too) before they become
 * denormals, which stall CPUs. */
PR_INLINE realN pr_power(realN base, realN n)
{
    realN b = pr_vmin(base, (realN)1);
    maskN k = convert_maskN(pr_vmin(n, (realN)2097152));  /* in range for the conversion */
    if (pr_all((n <= (realN)1048576) & (convert_realN(k) == n))) {
        const realN tiny = (realN)5.421010862427522e-20;  /* 2^-64 */
        realN result = (realN)1;
        while (pr_any(k != (maskN)0)) {
            result = pr_select(result, result * b, (k & (maskN)1) != (maskN)0);
            result = pr_select(result, (realN)0, result < tiny);
            k >>= 1;
            b *= b;
            b = pr_select(b, (realN)0, b < tiny);
        }
        return result;
    }
    return exp2(n * log2(b));
}

/* Waechter & Binder, Ray Tracing Gems ch. 6: move p off the surface by a
 * fixed number of ulps along n, and, near the origin where ulps vanish, by
 * a fixed fraction of `scale`, per axis the magnitude that bounds p's
 * rounding error on that axis (the hit primitive's own coordinates: p is
 * re-derived from them, as pbrt-v4 bounds its error per axis). Both parts
 * scale with the scene, so no acne or leaks at 1e-4 or 1e6. */
PR_INLINE realN pr_offset_coordinate(realN p, realN n, realN near_origin, realN near_offset)
{
    const maskN ulps = convert_maskN((realN)PR_OFFSET_ULPS * n);  /* truncates toward zero */
    const realN p_i = as_realN(as_maskN(p) + pr_select(ulps, -ulps, p < (realN)0));
    return pr_select(p_i, p + near_offset * n, pr_vabs(p) < near_origin);
}

PR_INLINE pr_vec pr_offset_origin(pr_vec p, pr_vec n, pr_vec scale)
{
    const real zone = (real)PR_NEAR_ORIGIN_ZONE, near = (real)PR_OFFSET_NEAR_ORIGIN;
    pr_vec r = {pr_offset_coordinate(p.x, n.x, scale.x * zone, near * scale.x),
                pr_offset_coordinate(p.y, n.y, scale.y * zone, near * scale.y),
                pr_offset_coordinate(p.z, n.z, scale.z * zone, near * scale.z)};
    return r;
}

PR_INLINE realN pr_specular(pr_vec n, pr_vec l, pr_vec v, realN ndotl, realN shininess)
{
#if PR_MODEL_BLINN
    const pr_vec h = {l.x + v.x, l.y + v.y, l.z + v.z};
    const realN hh = pr_vdot(h, h);
    const maskN has_half = hh > (realN)PR_MIN_LENGTH2;  /* L + V = 0: no half vector, spec = 0 */
    const realN base = pr_vdot(n, h) / sqrt(pr_select((realN)1, hh, has_half));
    const maskN lit = has_half & (base > (realN)0);
#else
    const pr_vec r = {(realN)2 * ndotl * n.x - l.x, (realN)2 * ndotl * n.y - l.y,
                      (realN)2 * ndotl * n.z - l.z};
    const realN base = pr_vdot(r, v);
    const maskN lit = base > (realN)0;
#endif
    return pr_select((realN)0, pr_power(pr_select((realN)1, base, lit), shininess), lit);
}

/* Counting builds: where a packet's shadow-ray counts go (light i's of lane
 * k at counters_out[4 * (n_lights * k + i)], lanes below counters_left). */
#if PR_COUNTERS
#define PR_SHADOW_COUNTERS_PARAM , __global int* counters_out, int counters_left
#else
#define PR_SHADOW_COUNTERS_PARAM
#endif

/* A packet's shading inputs, each lane gathered from its own hit. */
typedef struct {
    pr_vec p, ps, n, ng, v;   /* point, shadow-ray start, shading and geometric normals, eye */
    pr_vec scale;             /* per axis: see pr_offset_origin */
    realN radius;             /* of the hit sphere, 0 on flat primitives */
    pr_vec kd, ks;
    realN shininess;
    maskN prim;
    maskN active;             /* lanes with a hit to shade */
} pr_shading;

/* Adds every light's term of the contract to `color`:
 *   sum_i S_i * spot_i * fat_i * Isource_i * [kd max(L.N, 0) + lum_i ks spec_i]
 * and the number of shadow rays traced to *shadow_rays. */
PR_INLINE void pr_add_lights(const pr_scene* scene, const pr_shading* s, pr_vec* color,
                             int* shadow_rays PR_SHADOW_COUNTERS_PARAM)
{
    for (int i = 0; i < scene->n_lights; ++i) {
        __global const pr_light* light = scene->lights + i;
        pr_vec l;
        realN dist = (realN)PR_FAR;
        realN factor = (realN)1;  /* spot_i * fat_i */
        maskN lit = s->active;

        if (light->kind == PR_LIGHT_DIRECTIONAL) {
#if PR_HAS_DIRECTIONAL
            l.x = (realN)-light->direction.x;
            l.y = (realN)-light->direction.y;
            l.z = (realN)-light->direction.z;
#else
            continue;
#endif
        } else {
#if !PR_HAS_SPOT
            if (light->kind == PR_LIGHT_SPOT)
                continue;  /* this build has no spot code */
#endif
#if !PR_HAS_POINT
            if (light->kind == PR_LIGHT_POINT)
                continue;
#endif
            pr_vec to_light = pr_vfrom(light->position.xyz, s->p);
            realN dd = pr_vdot(to_light, to_light);
            realN up = (realN)1;  /* the power of two to_light was scaled down by */
            if (!pr_all(((dd >= (realN)PR_SQUARE_MIN) & (dd <= (realN)PR_SQUARE_MAX)) | pr_not(lit))) {
                /* a distance whose square under- or overflows: see common.h */
                const realN big = pr_vmax(pr_vmax(pr_vabs(to_light.x), pr_vabs(to_light.y)),
                                          pr_vabs(to_light.z));
                realN down;
                pr_pow2_lanes(big, &down, &up);
                to_light.x *= down;
                to_light.y *= down;
                to_light.z *= down;
                dd = pr_vdot(to_light, to_light);
            }
            const realN len = sqrt(dd);
            dist = len * up;
            lit &= len > (realN)0;  /* a light on the surface point has no direction */
            const realN inv = (realN)1 / pr_select((realN)1, len, lit);
            l.x = to_light.x * inv;
            l.y = to_light.y * inv;
            l.z = to_light.z * inv;
            /* fat = min(1, 1/(c + l d + q d^2)), with 1/0 read as infinity:
             * written without inf, which fast math may not honour. */
            const real4 att = light->attenuation;
            const realN denom = (realN)att.x + ((realN)att.y + (realN)att.z * dist) * dist;
            factor = pr_select((realN)1, (realN)1 / pr_select((realN)1, denom, denom > (realN)1),
                            denom > (realN)1);
#if PR_HAS_SPOT
            if (light->kind == PR_LIGHT_SPOT) {
                const realN cos_angle = -pr_vdot_u(l, light->direction.xyz);
                const maskN inside = cos_angle > (realN)light->spot.x;
                lit &= inside;
                factor *= pr_power(pr_select((realN)1, cos_angle, inside), (realN)light->spot.y);
            }
#endif
        }

        const realN ndotl = pr_vdot(s->n, l);
        lit &= ndotl > (realN)0;  /* no diffuse, and lum = 0 gates the specular */
        if (!pr_any(lit))
            continue;

#if PR_SHADOWS
        const realN ngdotl = pr_vdot(s->ng, l);
        const maskN flip = ngdotl < (realN)0;
#if PR_HAS_SPHERES
        /* Seen from inside, a sphere shadows itself: the ray toward the light
         * crosses it again after the chord -2 r (Ng.L) (Ng outward), so a
         * light beyond that is outside the sphere and blocked. Decided in
         * closed form, not by re-intersecting the surface the ray leaves. */
        lit &= pr_not(flip & (s->radius > (realN)0) & (dist > (realN)-2 * s->radius * ngdotl));
        if (!pr_any(lit))
            continue;
#endif
        const pr_vec side = {pr_select(s->ng.x, -s->ng.x, flip), pr_select(s->ng.y, -s->ng.y, flip),
                             pr_select(s->ng.z, -s->ng.z, flip)};
        *shadow_rays += pr_count(lit);
        pr_rays shadow;
        shadow.o = pr_offset_origin(s->ps, side, s->scale);
        shadow.d = l;
        PR_COUNTERS_BEGIN;
#if PR_COUNTERS
        const maskN traced = lit;
#endif
        lit &= pr_not(pr_any_hit(scene, &shadow, dist, s->prim, lit PR_COUNTERS_ARG));
#if PR_COUNTERS
        pr_store_counters(counters, traced, counters_left, counters_out + 4 * i, scene->n_lights);
#endif
        if (!pr_any(lit))
            continue;
#endif
        const realN spec = pr_specular(s->n, l, s->v, ndotl, s->shininess);
        const realN w = pr_select((realN)0, factor, lit);
        color->x += w * (realN)light->intensity.x * (s->kd.x * ndotl + s->ks.x * spec);
        color->y += w * (realN)light->intensity.y * (s->kd.y * ndotl + s->ks.y * spec);
        color->z += w * (realN)light->intensity.z * (s->kd.z * ndotl + s->ks.z * spec);
    }
}

#endif
