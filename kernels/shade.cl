/* The local illumination contract (spec: "Colour at a hit"):
 *   I = Ke + Ia*ka + sum_i S_i * spot_i * fat_i * Isource_i
 *                         * [kd * max(L_i.N, 0) + lum_i * ks * spec_i]  */
#ifndef PR_SHADE_CL
#define PR_SHADE_CL

#include "common.h"
#include "intersect.cl"

PR_INLINE real pr_max3(real3 v)
{
    return pr_max(v.x, pr_max(v.y, v.z));
}

/* Surface data at a hit, with the point snapped back onto the primitive. */
typedef struct {
    real3 p;          /* hit point */
    real3 n;          /* unit shading normal, facing the viewer */
    real3 ng;         /* unit geometric normal (either side) */
    real scale;       /* largest coordinate of the primitive and p: bounds p's error */
    int material;
} pr_surface;

PR_INLINE pr_surface pr_surface_at(const pr_scene* scene, pr_ray ray, pr_hit hit)
{
    pr_surface s;
    const real3 p = ray.o + hit.t * ray.d;
    int prim = hit.prim;
    /* Re-deriving P from the primitive makes its error relative to the
     * primitive's coordinates, not to the eye distance, which the ulp-sized
     * shadow-ray offset below relies on. */
#if PR_HAS_SPHERES
    if (prim < scene->n_spheres) {
        const real4 cr = scene->spheres[prim].center_radius;
        s.ng = pr_normalize(p - cr.xyz);
        s.n = s.ng;
        s.p = cr.xyz + cr.w * s.ng;
        s.scale = pr_max3(pr_abs3(cr.xyz)) + cr.w;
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
        s.scale = pr_max(pr_max3(pr_abs3(s.p)), pr_max3(pr_abs3(pl.point.xyz)));
        s.material = pl.material;
    }
#endif
    prim -= scene->n_planes;
#if PR_HAS_TRIANGLES
    if (prim >= 0) {
        __global const pr_triangle* tri = scene->triangles + prim;
        const real w = (real)1 - hit.u - hit.v;
        s.p = w * tri->v0.xyz + hit.u * tri->v1.xyz + hit.v * tri->v2.xyz;
        s.scale = pr_max(pr_max3(pr_abs3(tri->v0.xyz)),
                         pr_max(pr_max3(pr_abs3(tri->v1.xyz)), pr_max3(pr_abs3(tri->v2.xyz))));
        s.ng = tri->normal.xyz;
        s.n = s.ng;
#if PR_HAS_SMOOTH
        if (tri->smooth >= 0) {
            __global const pr_vertex_normals* vn = scene->vertex_normals + tri->smooth;
            const real3 n = w * vn->n0.xyz + hit.u * vn->n1.xyz + hit.v * vn->n2.xyz;
            if (pr_dot(n, n) > (real)1e-20)
                s.n = pr_normalize(n);
        }
#endif
        s.material = tri->material;
    }
#endif
    /* Lit on the side the viewer sees. */
    if (pr_dot(s.n, ray.d) > (real)0)
        s.n = -s.n;
    return s;
}

/* base^n for base in (0, 1] (callers test base > 0), any n >= 0: finite, in
 * [0, 1], and exactly 1 for n = 0 or base = 1. Integer n (the usual
 * shininess and falloff) by repeated squaring: about log2(n) ulps, and 3x
 * faster than PoCL's pow(). Other n as exp2(n log2 b), whose exponent is
 * <= 0: no overflow. Once the running square is below 2^-64 the rest of the
 * product is too (as is the answer): stop before denormals, which stall CPUs. */
PR_INLINE real pr_power(real base, real n)
{
    real b = pr_min(base, (real)1);
    if (n <= (real)1048576 && (real)(int)n == n) {
        int k = (int)n;
        real result = (real)1;
        while (k != 0) {
            if (k & 1)
                result *= b;
            k >>= 1;
            if (k == 0)
                break;
            b *= b;
            if (b < (real)5.421010862427522e-20)  /* 2^-64 */
                return (real)0;
        }
        return result;
    }
    return exp2(n * log2(b));
}

/* Waechter & Binder, Ray Tracing Gems ch. 6: move p off the surface by a
 * fixed number of ulps along n, and, near the origin where ulps vanish, by
 * a fixed fraction of `scale`, the magnitude that bounds p's rounding error
 * (the hit primitive's own coordinates: p is re-derived from them). Both
 * parts scale with the scene, so no acne or leaks at 1e-4 or 1e6. */
PR_INLINE real pr_offset_coordinate(real p, real n, real near_origin, real near_offset)
{
    if (pr_abs(p) < near_origin)
        return p + near_offset * n;
    const long ulps = (long)(PR_OFFSET_ULPS * n);  /* truncates toward zero */
#if PR_FP64
    return as_double(as_long(p) + (p < (real)0 ? -ulps : ulps));
#else
    return as_float(as_int(p) + (int)(p < (real)0 ? -ulps : ulps));
#endif
}

PR_INLINE real3 pr_offset_origin(real3 p, real3 n, real scale)
{
    const real near_origin = scale * (real)(1.0 / 32.0);
    const real near_offset = PR_OFFSET_NEAR_ORIGIN * scale;
    return (real3)(pr_offset_coordinate(p.x, n.x, near_origin, near_offset),
                   pr_offset_coordinate(p.y, n.y, near_origin, near_offset),
                   pr_offset_coordinate(p.z, n.z, near_origin, near_offset));
}

PR_INLINE real pr_specular(real3 n, real3 l, real3 v, real ndotl, real shininess)
{
#if PR_MODEL_BLINN
    const real3 h = l + v;
    const real hh = pr_dot(h, h);
    if (!(hh > (real)1e-20))   /* L + V = 0: no half vector, spec = 0 */
        return (real)0;
    const real base = pr_dot(n, h) / pr_sqrt(hh);
#else
    const real3 r = (real)2 * ndotl * n - l;
    const real base = pr_dot(r, v);
#endif
    return base > (real)0 ? pr_power(base, shininess) : (real)0;
}

PR_INLINE real3 pr_shade_hit(const pr_scene* scene, __global const pr_frame* frame, pr_ray ray,
                          pr_hit hit)
{
    const pr_surface s = pr_surface_at(scene, ray, hit);
    const pr_material m = scene->materials[s.material];
    const real3 v = -ray.d;
    real3 color = m.emission_shininess.xyz + frame->ambient.xyz * m.ambient.xyz;

    for (int i = 0; i < scene->n_lights; ++i) {
        const pr_light light = scene->lights[i];
        real3 l;
        real dist = PR_FAR;
        real factor = (real)1;  /* spot_i * fat_i */

        if (light.kind == PR_LIGHT_DIRECTIONAL) {
#if PR_HAS_DIRECTIONAL
            l = -light.direction.xyz;
#else
            continue;
#endif
        } else {
#if !PR_HAS_SPOT
            if (light.kind == PR_LIGHT_SPOT)
                continue;  /* this build has no spot code */
#endif
#if !PR_HAS_POINT
            if (light.kind == PR_LIGHT_POINT)
                continue;
#endif
            const real3 to_light = light.position.xyz - s.p;
            dist = pr_length(to_light);
            if (!(dist > (real)0))
                continue;  /* a light on the surface point has no direction */
            l = to_light / dist;
            /* fat = min(1, 1/(c + l d + q d^2)), with 1/0 read as infinity:
             * written without inf, which fast math may not honour. */
            const real4 att = light.attenuation;
            const real denom = att.x + (att.y + att.z * dist) * dist;
            factor = denom > (real)1 ? (real)1 / denom : (real)1;
#if PR_HAS_SPOT
            if (light.kind == PR_LIGHT_SPOT) {
                const real cos_angle = -pr_dot(l, light.direction.xyz);
                if (!(cos_angle > light.spot.x))
                    continue;
                factor *= pr_power(cos_angle, light.spot.y);
            }
#endif
        }

        const real ndotl = pr_dot(s.n, l);
        if (!(ndotl > (real)0))
            continue;  /* no diffuse, and lum = 0 gates the specular */

#if PR_SHADOWS
        pr_ray shadow;
        shadow.o = pr_offset_origin(s.p, pr_dot(s.ng, l) < (real)0 ? -s.ng : s.ng, s.scale);
        shadow.d = l;
        if (pr_any_hit(scene, shadow, dist, hit.prim))
            continue;
#endif
        const real spec = pr_specular(s.n, l, v, ndotl, m.emission_shininess.w);
        color += factor * light.intensity.xyz * (m.diffuse.xyz * ndotl + m.specular.xyz * spec);
    }
    return color;
}

#endif
