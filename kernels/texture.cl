/* Texture maps (docs/scene-format.md, "Textures"): sampling for the
 * shading's material maps and a bump map's slope (shade.cl) and the
 * triangle tests' alpha cutouts (intersect.cl), which include this file
 * once the scene's buffers (pr_scene) are declared. */
#ifndef PR_TEXTURE_CL
#define PR_TEXTURE_CL

#if PR_HAS_SAMPLER
/* A texel of texture t: a colour map's decoded from sRGB through the host's
 * table, a data map's (and alpha) byte / 255. */
PR_INLINE real4 pr_texel(const pr_scene* scene, pr_texture t, int x, int y, int colour)
{
    const uchar4 c = scene->texels[t.offset + y * t.width + x];
    const real4 data = (real4)((real)c.x, (real)c.y, (real)c.z, (real)c.w) / (real)255;
    return colour ? (real4)(scene->srgb[c.x], scene->srgb[c.y], scene->srgb[c.z], data.w) : data;
}

/* The four texels around texture map `index`'s lookup at texture
 * coordinates uv, and the lookup's fractions between them: bilinear,
 * wrapping, in linear light for colours (pycl_render/meshes/textures.py:
 * the reference's same arithmetic): v runs up the image, texel centres at
 * half-integers. Whatever the coordinates (an infinite or NaN one
 * included), the texels read lie inside the texture: the wrapped u, v are
 * pinned to [0, 1] (a NaN to 0), and the indices checked again after the
 * conversion to int, which fast math's finite-only assumption could
 * otherwise leave wild. */
typedef struct {
    real4 a, b, c, d;   /* (x0, y0), (x1, y0), (x0, y1), (x1, y1) */
    real fx, fy;        /* the lookup's place between them */
} pr_bilinear;

PR_INLINE pr_bilinear pr_texels_at(const pr_scene* scene, int index, real2 uv0, real2 uv1,
                                   int colour)
{
    __global const pr_texmap* map = scene->texmaps + index;
#if PR_TEXCOORD_1
    real2 uv = map->uv_set ? uv1 : uv0;
#else
    real2 uv = uv0;
    (void)uv1;
#endif
    const pr_texture t = scene->textures[map->texture];
#if PR_TEXTURE_TRANSFORM
    uv = (real2)(map->u_row.x * uv.x + map->u_row.y * uv.y + map->u_row.z,
                 map->v_row.x * uv.x + map->v_row.y * uv.y + map->v_row.z);
#endif
    real u = uv.x - floor(uv.x), v = uv.y - floor(uv.y);
    u = u > (real)0 ? (u < (real)1 ? u : (real)1) : (real)0;
    v = v > (real)0 ? (v < (real)1 ? v : (real)1) : (real)0;
    const real x = u * (real)t.width - (real)0.5, y = ((real)1 - v) * (real)t.height - (real)0.5;
    const real fx0 = floor(x), fy0 = floor(y);
    pr_bilinear q;
    q.fx = x - fx0;
    q.fy = y - fy0;
    int x0 = (int)fx0, y0 = (int)fy0;
    x0 = x0 < 0 ? x0 + t.width : x0;
    y0 = y0 < 0 ? y0 + t.height : y0;
    x0 = x0 >= 0 && x0 < t.width ? x0 : 0;
    y0 = y0 >= 0 && y0 < t.height ? y0 : 0;
    const int x1 = x0 + 1 == t.width ? 0 : x0 + 1, y1 = y0 + 1 == t.height ? 0 : y0 + 1;
    q.a = pr_texel(scene, t, x0, y0, colour);
    q.b = pr_texel(scene, t, x1, y0, colour);
    q.c = pr_texel(scene, t, x0, y1, colour);
    q.d = pr_texel(scene, t, x1, y1, colour);
    return q;
}

/* Texture map `index` at texture coordinates uv (pr_texels_at's blend). */
PR_INLINE real4 pr_sample_map(const pr_scene* scene, int index, real2 uv0, real2 uv1,
                              int colour)
{
    const pr_bilinear q = pr_texels_at(scene, index, uv0, uv1, colour);
    const real4 top = q.a + q.fx * (q.b - q.a), bottom = q.c + q.fx * (q.d - q.c);
    return top + q.fy * (bottom - top);
}

PR_INLINE real3 pr_map_colour(const pr_scene* scene, int index, real2 uv0, real2 uv1)
{
    return pr_sample_map(scene, index, uv0, uv1, 1).xyz;
}

#if PR_MAP_SHININESS || PR_ALPHA || PR_MAP_BUMP || PR_MAP_SPECULAR_WEIGHT
/* A scalar map's channel of a texel: r, g, b, a, or the luminance (Rec. 709 weights). */
PR_INLINE real pr_channel(real4 c, int channel)
{
    switch (channel) {
    case 0: return c.x;
    case 1: return c.y;
    case 2: return c.z;
    case 3: return c.w;
    default: return (real)0.2126 * c.x + (real)0.7152 * c.y + (real)0.0722 * c.z;
    }
}

/* A scalar map's value. */
PR_INLINE real pr_map_scalar(const pr_scene* scene, int index, real2 uv0, real2 uv1)
{
    return pr_channel(pr_sample_map(scene, index, uv0, uv1, 0), scene->texmaps[index].channel);
}
#endif

#if PR_MAP_BUMP
/* A scalar map's derivatives along the face's u and v: the bilinear
 * blend's, exact within the texel cell of the lookup (x = s W - 0.5 and
 * y = (1 - t) H - 0.5 give W and -H), through the map's transform. */
PR_INLINE real2 pr_map_gradient(const pr_scene* scene, int index, real2 uv0, real2 uv1)
{
    __global const pr_texmap* map = scene->texmaps + index;
    const pr_bilinear q = pr_texels_at(scene, index, uv0, uv1, 0);
    const pr_texture t = scene->textures[map->texture];
    const real4 along_x = (q.b - q.a) + q.fy * ((q.d - q.c) - (q.b - q.a));
    const real4 top = q.a + q.fx * (q.b - q.a), bottom = q.c + q.fx * (q.d - q.c);
    const real gu = (real)t.width * pr_channel(along_x, map->channel);
    const real gv = -(real)t.height * pr_channel(bottom - top, map->channel);
#if PR_TEXTURE_TRANSFORM
    return (real2)(gu * map->u_row.x + gv * map->v_row.x, gu * map->u_row.y + gv * map->v_row.y);
#else
    return (real2)(gu, gv);
#endif
}
#endif
#endif /* PR_HAS_SAMPLER */


#if PR_ALPHA
/* Whether a hit on triangle i at barycentrics (u, v) is cut out: its
 * material's alpha factor, times its alpha map's value at the hit's
 * texture coordinates and the vertex colours' alpha, below its cutoff
 * (spec, "Alpha cutouts"; reference.renderer.AlphaTest the same). */
PR_INLINE bool pr_cut_out(const pr_scene* scene, __global const pr_triangle* tri, int i, real u,
                          real v)
{
    __global const pr_material* m = scene->materials + pr_triangle_material(tri);
    const real w = (real)1 - u - v;
    real alpha = m->alpha;
#if PR_VERTEX_COLOURS
    if (i < scene->n_coloured) {
        __global const pr_vertex_colours* vc = scene->vertex_colours + i;
        alpha *= w * vc->c0.w + u * vc->c1.w + v * vc->c2.w;
    }
#endif
    const int coords = pr_triangle_texcoords(tri);
    if (m->alpha_map >= 0 && coords >= 0) {
        __global const pr_texcoords* tc = scene->texcoords + coords;
        const real2 uv0 = w * tc->uv01.xy + u * tc->uv01.zw + v * tc->uv2.xy;
#if PR_TEXCOORD_1
        real2 uv1 = (real2)((real)0, (real)0);
        if (coords < scene->n_texcoords1) {
            __global const pr_texcoords* tc1 = scene->texcoords1 + coords;
            uv1 = w * tc1->uv01.xy + u * tc1->uv01.zw + v * tc1->uv2.xy;
        }
#else
        const real2 uv1 = uv0;
#endif
        alpha *= pr_map_scalar(scene, m->alpha_map, uv0, uv1);
    }
    return alpha < m->alpha_cutoff;
}

/* The lanes of `hit` whose hit on triangle i, at their (u, v), is kept:
 * all of them where its material cuts nothing out (cutoff 0). */
PR_INLINE maskN pr_alpha_kept(const pr_scene* scene, __global const pr_triangle* tri, int i,
                              maskN hit, realN u, realN v)
{
    if (!(scene->materials[pr_triangle_material(tri)].alpha_cutoff > (real)0) || !pr_any(hit))
        return hit;
#if PR_RAYS
    return hit & (pr_cut_out(scene, tri, i, u, v) ? (maskN)0 : (maskN)1);
#else
    pr_mask_lanes kept = {hit};
    const pr_lanes lu = {u}, lv = {v};
    for (int lane = 0; lane < PR_LANES; ++lane)
        if (kept.s[lane] && pr_cut_out(scene, tri, i, lu.s[lane], lv.s[lane]))
            kept.s[lane] = 0;
    return kept.v;
#endif
}
#endif

#endif
