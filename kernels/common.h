/* Structs shared with the host and the precision switch.
 *
 * Every struct here is mirrored field for field by
 * pycl_render/kernel/layout.py; tests/kernel/test_layout.py runs probe.cl on the
 * device to prove sizes and offsets agree. Vectors in structs are always
 * 4-wide (real4): a 3-vector would be padded to 4 anyway, and stating it
 * keeps host and device in step.
 */
#ifndef PR_COMMON_H
#define PR_COMMON_H

/* Every flag and shared constant is set by pycl_render/kernel/features.py
 * (the constants' one definition is pycl_render/constants.py); the sources
 * never define them. A missing one is a host bug. */
#if !defined(PR_FP64) || !defined(PR_HAS_SPHERES) || !defined(PR_HAS_PLANES) || \
    !defined(PR_HAS_TRIANGLES) || !defined(PR_HAS_SMOOTH) || !defined(PR_HAS_POINT) || \
    !defined(PR_HAS_SPOT) || !defined(PR_HAS_DIRECTIONAL) || !defined(PR_MODEL_BLINN) || \
    !defined(PR_SHADOWS) || !defined(PR_TRIANGLE_MOLLER) || \
    !defined(PR_HAS_BVH) || !defined(PR_COUNTERS) || !defined(PR_HAS_TEXTURES) || \
    !defined(PR_RAY_WIDE) || !defined(PR_MAP_AMBIENT) || !defined(PR_MAP_SPECULAR) || \
    !defined(PR_MAP_SHININESS) || !defined(PR_MAP_EMISSION) || !defined(PR_TEXTURE_TRANSFORM) || \
    !defined(PR_VERTEX_COLOURS) || !defined(PR_ALPHA) || !defined(PR_TEXCOORD_1) || \
    !defined(PR_MAP_NORMAL) || !defined(PR_MAP_BUMP) || !defined(PR_MAP_SPECULAR_WEIGHT) || \
    !defined(PR_PACKET_BOUND) || (PR_PACKET_BOUND && PR_LANES == 1)
#error "a PR_ feature flag is missing from the build options"
#endif
#if !defined(PR_BVH_STACK) || !defined(PR_RAY_LEVELS) || !defined(PR_LEAF_COUNT_BITS) || \
    !defined(PR_TILE_W) || !defined(PR_TILE_PIXELS)
#error "PR_BVH_STACK, PR_RAY_LEVELS, PR_LEAF_COUNT_BITS, PR_TILE_W and PR_TILE_PIXELS must be set by the host"
#endif
#if !defined(PR_FAR) || !defined(PR_OFFSET_ULPS) || !defined(PR_OFFSET_NEAR_ORIGIN) || \
    !defined(PR_NEAR_ORIGIN_ZONE) || !defined(PR_MIN_LENGTH2) || !defined(PR_TRIANGLE_REACH)
#error "PR_FAR, PR_TRIANGLE_REACH, PR_MIN_LENGTH2 and the shadow-ray offset constants must be set by the host"
#endif
#if !defined(PR_LIGHT_POINT) || !defined(PR_LIGHT_SPOT) || !defined(PR_LIGHT_DIRECTIONAL)
#error "the PR_LIGHT_ kind codes must be set by the host"
#endif
#if !defined(PR_PASS_DEPTH) || !defined(PR_PASS_Z) || !defined(PR_PASS_NORMAL) || \
    !defined(PR_PASS_ALBEDO) || !defined(PR_PASS_OBJECT) || !defined(PR_PASS_MATERIAL) || \
    !defined(PR_PASS_UV)
#error "a PR_PASS_ flag is missing from the build options"
#endif

/* A material parameter from a texture: the diffuse colour (PR_HAS_TEXTURES)
 * or another (PR_MAP_*), the shading normal among them (PR_MAP_NORMAL,
 * PR_MAP_BUMP). Texture coordinates at a hit are needed for them and for
 * the uv pass. */
#define PR_HAS_MAPS (PR_HAS_TEXTURES || PR_MAP_AMBIENT || PR_MAP_SPECULAR || PR_MAP_SHININESS || \
                     PR_MAP_EMISSION || PR_MAP_NORMAL || PR_MAP_BUMP || PR_MAP_SPECULAR_WEIGHT)
#define PR_HAS_UV (PR_HAS_MAPS || PR_PASS_UV)
/* Texture sampling: for the material maps, and for the alpha of cutouts. */
#define PR_HAS_SAMPLER (PR_HAS_MAPS || PR_ALPHA)
/* Passes (kernels/passes.cl): the float ones are summed over a pixel's
 * samples, PR_PASS_FLOATS reals a pixel (each pass that is on at its offset,
 * then the count of samples that hit), each offset a plane of the band; the
 * ids are two planes of ints (the primitive, the material).
 * pycl_render/scene/passes.py mirrors the offsets. */
#define PR_PASS_SUMS (PR_PASS_DEPTH || PR_PASS_Z || PR_PASS_NORMAL || PR_PASS_ALBEDO || PR_PASS_UV)
#define PR_PASS_IDS (PR_PASS_OBJECT || PR_PASS_MATERIAL)
#define PR_PASS_AT_DEPTH 0
#define PR_PASS_AT_Z (PR_PASS_AT_DEPTH + PR_PASS_DEPTH)
#define PR_PASS_AT_NORMAL (PR_PASS_AT_Z + PR_PASS_Z)
#define PR_PASS_AT_ALBEDO (PR_PASS_AT_NORMAL + 3 * PR_PASS_NORMAL)
#define PR_PASS_AT_UV (PR_PASS_AT_ALBEDO + 3 * PR_PASS_ALBEDO)
#define PR_PASS_AT_COUNT (PR_PASS_AT_UV + 2 * PR_PASS_UV)
#define PR_PASS_FLOATS (PR_PASS_AT_COUNT + 1)

/* No fused multiply-add contraction: the watertight triangle test relies on
 * a shared edge giving the same edge function, negated, in both triangles. */
#pragma OPENCL FP_CONTRACT OFF

#if PR_FP64
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
typedef double real;
typedef double2 real2;
typedef double3 real3;
typedef double4 real4;
#define PR_REAL_T double
#define PR_MASK_T long
#else
typedef float real;
typedef float2 real2;
typedef float3 real3;
typedef float4 real4;
#define PR_REAL_T float
#define PR_MASK_T int
#endif

/* On a CPU without AVX-512, clang notes that a function returning a
 * 16-lane vector "changes the ABI" (a warning, an error under -Werror):
 * every such function is inlined (PR_INLINE), so no ABI is crossed. */
#ifdef __clang__
#pragma clang diagnostic ignored "-Wpsabi"
#endif

/* PoCL's inliner gives up on the larger helpers ("too costly to inline") and
 * then passes private structs through memory: inlining measured faster
 * (docs/performance.md, "Constants and their figures"). */
#define PR_INLINE inline __attribute__((always_inline))

/* Vector math used on hot paths. PoCL compiles OpenCL builtins (dot, fmin,
 * fabs, sqrt, normalize, ...) as out-of-line library calls; these inline
 * forms measured faster there (docs/performance.md, "Constants and their
 * figures") and are the same arithmetic anywhere.
 * No NaN ever reaches them, so the NaN rules of fmin/fmax do not matter. */
/* PR_NO_LLVM_BUILTINS (set by the host for Oclgrind,
 * pycl_render/opencl/devices.py build_options): OpenCL's sqrt() and the
 * halving mask reductions below, for a device whose compiler cannot run the
 * LLVM intrinsics clang's builtins become (llvm.sqrt,
 * llvm.vector.reduce.or: "Undefined external function"). */
#if defined(PR_NO_LLVM_BUILTINS) || !defined(__clang__)
#define pr_sqrt(x) sqrt(x)
#else
#if PR_FP64
#define pr_sqrt(x) __builtin_sqrt(x)
#else
#define pr_sqrt(x) __builtin_sqrtf(x)
#endif
#endif

PR_INLINE real pr_dot(real3 a, real3 b)
{
    return a.x * b.x + a.y * b.y + a.z * b.z;
}

PR_INLINE real pr_min(real a, real b)
{
    return a < b ? a : b;
}

PR_INLINE real pr_max(real a, real b)
{
    return a > b ? a : b;
}

PR_INLINE real pr_abs(real a)
{
    return a < (real)0 ? -a : a;
}

PR_INLINE real3 pr_abs3(real3 v)
{
    return (real3)(pr_abs(v.x), pr_abs(v.y), pr_abs(v.z));
}

PR_INLINE real pr_length(real3 v)
{
    return pr_sqrt(pr_dot(v, v));
}

PR_INLINE real3 pr_normalize(real3 v)
{
    return v * ((real)1 / pr_length(v));
}

PR_INLINE real3 pr_cross(real3 a, real3 b)
{
    return (real3)(a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x);
}

/* Two kernel paths share this code. Packets (CPUs): PR_LANES = 8 or 16
 * rays per work-item (the host matches the device's native vector width),
 * one per vector lane, so each work-item's arithmetic is SIMD (PoCL does not
 * vectorise the divergent loops of a ray tracer across work-items). Rays
 * (GPUs): PR_LANES = 1, one ray per work-item, where a "packet" value is a
 * scalar (PR_RAYS). Everything over realN and maskN serves both; only the
 * BVH traversal loops differ (bvh.cl, bvh_ray.cl).
 *
 * A lane mask is -1 (true) or 0 in a packet, as vector comparisons give;
 * in the rays path any non-zero is true (a scalar comparison gives 1). Code
 * on masks uses only &, |, pr_not, ?: (pr_select) and comparisons, which
 * mean the same in both, and PR_ONES to count. */
#if !defined(PR_LANES) || (PR_LANES != 1 && PR_LANES != 8 && PR_LANES != 16)
#error "PR_LANES must be set to 1, 8 or 16 by the host"
#endif
#define PR_RAYS (PR_LANES == 1)
/* Primary rays and their shading run over the image in tiles of
 * PR_TILE_PIXELS pixels, PR_TILE_W wide (pycl_render/kernel/tiles.py): a
 * tile is PR_TILE_PACKETS packets' lanes; in the rays path, one
 * work-group's rays. */
#if !defined(PR_TILE_PIXELS) || PR_TILE_PIXELS % PR_TILE_W != 0 || \
    PR_TILE_PIXELS % PR_LANES != 0
#error "PR_TILE_PIXELS must be a multiple of PR_TILE_W and of PR_LANES"
#endif
/* Packets path: a primary-ray work-item traces PR_TILE_PACKETS packets,
 * the whole tile, walking the tree together (bvh.cl). */
#if !defined(PR_TILE_PACKETS) || PR_TILE_PACKETS < 1 || PR_TILE_PACKETS > 8 || \
    (PR_TILE_PACKETS > 1 && (PR_RAYS || !PR_HAS_BVH || PR_TILE_PIXELS != PR_TILE_PACKETS * PR_LANES))
#error "PR_TILE_PACKETS must be set by the host: 1, or up to 8 packets of a packets-path tile through a tree"
#endif
#define PR_CAT_(a, b) a##b
#define PR_CAT(a, b) PR_CAT_(a, b)  /* expands a and b first */
#define PR_VEC(t, n) PR_CAT(t, n)
typedef PR_MASK_T mask_t;
#if PR_RAYS
typedef PR_REAL_T realN;                    /* the one ray's value */
typedef PR_MASK_T maskN;                    /* its mask (non-zero true) and integers */
#define as_maskN PR_CAT(as_, PR_MASK_T)
#define as_realN PR_CAT(as_, PR_REAL_T)
#define convert_maskN PR_CAT(convert_, PR_MASK_T)
#define convert_realN PR_CAT(convert_, PR_REAL_T)
#define pr_not(m) (!(m))
#define PR_ONES(m) ((m) != 0)               /* 1 where the mask is set, else 0 */
#else
typedef PR_VEC(PR_REAL_T, PR_LANES) realN;  /* one value per lane of a ray packet */
typedef PR_VEC(PR_MASK_T, PR_LANES) maskN;  /* lane masks (-1 true) and lane integers */
typedef PR_VEC(PR_MASK_T, 8) mask8_t;
typedef PR_VEC(PR_MASK_T, 4) mask4_t;
typedef PR_VEC(PR_MASK_T, 2) mask2_t;
#define as_maskN PR_CAT(as_, PR_VEC(PR_MASK_T, PR_LANES))
#define as_realN PR_CAT(as_, PR_VEC(PR_REAL_T, PR_LANES))
#define convert_maskN PR_CAT(convert_, PR_VEC(PR_MASK_T, PR_LANES))
#define convert_realN PR_CAT(convert_, PR_VEC(PR_REAL_T, PR_LANES))
#define pr_not(m) (~(m))
#define PR_ONES(m) (-(m))
#endif

/* Lengths are squared only where the square stays a number: at scale
 * 1e-12 a triangle's cross product squared (1e-48) leaves float's range and
 * normalising it gives NaN; at 1e20 a distance squared overflows. Where a
 * square falls outside [PR_SQUARE_MIN, PR_SQUARE_MAX] the vector is first
 * scaled by a power of two (from its exponent bits: exact, so the result is
 * what the unscaled arithmetic would give without under- or overflow);
 * inside, the plain arithmetic runs, at no cost. */
#if PR_FP64
#define PR_MANTISSA_BITS 52
#define PR_EXPONENT_ONES 0x7ff
#define PR_SQUARE_MIN 1e-270
#define PR_SQUARE_MAX 1e270
#else
#define PR_MANTISSA_BITS 23
#define PR_EXPONENT_ONES 0xff
#define PR_SQUARE_MIN 1e-30f
#define PR_SQUARE_MAX 1e30f
#endif
#define as_mask_t PR_CAT(as_, PR_MASK_T)
#define as_real PR_CAT(as_, PR_REAL_T)

/* 2^-floor(log2 x) for x >= 0 (x times it is in [1, 2) for a normal x). */
PR_INLINE real pr_inv_pow2(real x)
{
    const mask_t e = (as_mask_t(x) >> PR_MANTISSA_BITS) & (mask_t)PR_EXPONENT_ONES;
    return as_real(((mask_t)(PR_EXPONENT_ONES - 1) - e) << PR_MANTISSA_BITS);
}

/* Per lane: 2^-floor(log2 x) in *inv and 2^floor(log2 x) in *pow (0 for x = 0). */
PR_INLINE void pr_pow2_lanes(realN x, realN* inv, realN* pow)
{
    const maskN e = (as_maskN(x) >> PR_MANTISSA_BITS) & (maskN)PR_EXPONENT_ONES;
    *inv = as_realN(((maskN)(PR_EXPONENT_ONES - 1) - e) << PR_MANTISSA_BITS);
    *pow = as_realN(e << PR_MANTISSA_BITS);
}

/* v times a power of two that brings its largest component into [1, 2). */
PR_INLINE real3 pr_scaled(real3 v)
{
    return v * pr_inv_pow2(pr_max(pr_abs(v.x), pr_max(pr_abs(v.y), pr_abs(v.z))));
}

/* normalize(v) for any finite v, the zero vector staying zero (no NaN);
 * exactly pr_normalize(v) wherever that is a number. */
PR_INLINE real3 pr_normalize_any(real3 v)
{
    real len2 = pr_dot(v, v);
    if (!(len2 >= (real)PR_SQUARE_MIN && len2 <= (real)PR_SQUARE_MAX)) {
        v = pr_scaled(v);
        len2 = pr_dot(v, v);
        if (len2 == (real)0)
            return v;
    }
    return v * ((real)1 / pr_sqrt(len2));
}

/* The unit normal of a triangle with edges e1, e2 (any scale). */
PR_INLINE real3 pr_unit_normal(real3 e1, real3 e2)
{
    const real3 n = pr_cross(e1, e2);
    const real len2 = pr_dot(n, n);
    if (len2 >= (real)PR_SQUARE_MIN && len2 <= (real)PR_SQUARE_MAX)
        return n * ((real)1 / pr_sqrt(len2));
    return pr_normalize_any(pr_cross(pr_scaled(e1), pr_scaled(e2)));
}

/* Halve a mask down to 8 lanes with `op`. */
#if PR_LANES == 16
#define PR_TO8(m, op) ((m).lo op (m).hi)
#else
#define PR_TO8(m, op) (m)
#endif

/* Lane-wise choice: b where mask m is set (-1), else a, as select() does;
 * the vector ?: compiles inline where PoCL's select() is a library call. */
#define pr_select(a, b, m) ((m) ? (b) : (a))

/* Whether any / every lane of a mask is set. Clang's vector reductions
 * become one mask test (kortestw on AVX-512) where halving the vector three
 * times takes four dependent instructions before each branch (measured:
 * docs/performance.md, "Kernel ideas measured against the frame").
 * Elsewhere the halving, inline (any() and all() are library calls on
 * PoCL, and slower). */
#if defined(__has_builtin) && !defined(PR_NO_LLVM_BUILTINS)
#if __has_builtin(__builtin_reduce_or) && __has_builtin(__builtin_reduce_and)
#define PR_REDUCE_BUILTINS_ 1  /* not a build flag: set here, never by the host */
#endif
#endif

#if PR_RAYS
PR_INLINE bool pr_any(maskN m)
{
    return m != 0;
}

PR_INLINE bool pr_all(maskN m)
{
    return m != 0;
}
#elif defined(PR_REDUCE_BUILTINS_)
PR_INLINE bool pr_any(maskN m)
{
    return __builtin_reduce_or(m) != 0;
}

PR_INLINE bool pr_all(maskN m)
{
    return __builtin_reduce_and(m) != 0;
}
#else
PR_INLINE bool pr_any(maskN m)
{
    const mask8_t m8 = PR_TO8(m, |);
    const mask4_t m4 = m8.lo | m8.hi;
    const mask2_t m2 = m4.lo | m4.hi;
    return (m2.x | m2.y) != 0;
}

PR_INLINE bool pr_all(maskN m)
{
    const mask8_t m8 = PR_TO8(m, &);
    const mask4_t m4 = m8.lo & m8.hi;
    const mask2_t m2 = m4.lo & m4.hi;
    return (m2.x & m2.y) != 0;
}
#endif

/* How many lanes of a mask are set. */
PR_INLINE int pr_count(maskN m)
{
#if PR_RAYS
    return m != 0;
#else
    const mask8_t m8 = PR_TO8(m, +);
    const mask4_t m4 = m8.lo + m8.hi;
    const mask2_t m2 = m4.lo + m4.hi;
    return (int)-(m2.x + m2.y);
#endif
}

/* A packet value with per-lane access, for gathering and scattering. */
typedef union {
    realN v;
    real s[PR_LANES];
} pr_lanes;

typedef union {
    maskN v;
    mask_t s[PR_LANES];
} pr_mask_lanes;

/* Traversal counters, compiled only into PR_COUNTERS builds (`profile
 * --counters`); other builds have no trace of them, not even an argument.
 * Per lane, they count what that lane's ray needed: the BVH nodes fetched
 * while its ray met the node's box (the root always), the child boxes
 * tested at those nodes, and the triangles and spheres tested for it (in
 * leaves whose box it met, or in the linear loops). A shadow ray stops
 * counting once it is blocked. The packet does the work of all its lanes
 * together: a node any lane needs is fetched for all. */
#if PR_COUNTERS
typedef struct {
    maskN nodes, boxes, triangles, spheres;
    maskN want;                /* the lanes the primitives now tested are for */
} pr_counters;
#define PR_COUNTERS_PARAM , pr_counters* counters
#define PR_COUNTERS_ARG , counters
#define PR_COUNT(field, lanes) (counters->field += PR_ONES(lanes))
#define PR_COUNT_WANT(lanes) (counters->want = (lanes))
/* A kernel's (or a shadow ray's) fresh counts, as `counters`. */
#define PR_COUNTERS_BEGIN pr_counters tally = pr_counters_zero(); pr_counters* counters = &tally

PR_INLINE pr_counters pr_counters_zero(void)
{
    pr_counters c;
    c.nodes = c.boxes = c.triangles = c.spheres = c.want = (maskN)0;
    return c;
}

/* The counts of the lanes set in `lanes` and below `left`: four ints per
 * lane, lane k's at out[4 * stride * k]. */
PR_INLINE void pr_store_counters(const pr_counters* c, maskN lanes, int left,
                                 __global int* out, int stride)
{
    const pr_mask_lanes nodes = {c->nodes}, boxes = {c->boxes}, triangles = {c->triangles},
                        spheres = {c->spheres}, write = {lanes};
    for (int lane = 0; lane < PR_LANES && lane < left; ++lane) {
        if (!write.s[lane])
            continue;
        __global int* o = out + 4 * stride * lane;
        o[0] = (int)nodes.s[lane];
        o[1] = (int)boxes.s[lane];
        o[2] = (int)triangles.s[lane];
        o[3] = (int)spheres.s[lane];
    }
}
#else
#define PR_COUNTERS_PARAM
#define PR_COUNTERS_ARG
#define PR_COUNT(field, lanes) ((void)0)
#define PR_COUNT_WANT(lanes) ((void)0)
#define PR_COUNTERS_BEGIN (void)0
#endif

typedef struct {
    real4 diffuse;             /* kd (xyz) */
    real4 ambient;             /* ka (xyz) */
    real4 specular;            /* ks (xyz) */
    real4 emission_shininess;  /* xyz = Ke, w = shininess n */
    real roughness;            /* glTF: the factor a shininess map's value multiplies, the
                                  product mapped to n; < 0 (MTL): the value multiplies n */
    /* Each parameter's map, an index into the texture maps, -1 for none. */
    int diffuse_map, ambient_map, specular_map, shininess_map, emission_map, alpha_map;
    int normal_map, bump_map;  /* the shading normal's (spec, "Normal and bump maps") */
    int specular_weight_map;   /* a scalar map multiplying ks (glTF specularTexture's A) */
    real alpha;                /* the alpha factor of a cutout */
    real alpha_cutoff;         /* hits whose alpha is below it are none; 0: opaque */
} pr_material;

/* One texture applied to one material parameter (pycl_render/scene/model.py,
 * TextureMap): the texture, the affine map of the hit's coordinates into it
 * (u' = u_row.x u + u_row.y v + u_row.z; v' likewise), and for a scalar map
 * the channel: 0..3 r, g, b, a; 4 the luminance. */
typedef struct {
    real4 u_row;               /* w: a normal map's xy factor, a bump map's height factor */
    real4 v_row;
    int texture;
    int channel;
    int uv_set;                /* the coordinates it reads: 0, or 1 (glTF TEXCOORD_1) */
} pr_texmap;

typedef struct {
    real4 center_radius;       /* xyz = centre, w = radius */
    int material;
} pr_sphere;

typedef struct {
    real4 point;               /* xyz = a point on the plane */
    real4 normal;              /* xyz = unit normal */
    int material;
} pr_plane;

/* 48 bytes in fp32: the corners, with three integers in the spare w slots
 * (their bits, as_int / as_long; see pr_triangle_material). */
typedef struct {
    real4 v0;                  /* xyz = corner 0, w = material index */
    real4 v1;                  /* xyz = corner 1, w = vertex-normal index, -1 if flat */
    real4 v2;                  /* xyz = corner 2, w = texture-coordinate index, -1 if none */
} pr_triangle;

#if PR_FP64
#define pr_w_int(v) ((int)as_long((v).w))
#else
#define pr_w_int(v) as_int((v).w)
#endif
#define pr_triangle_material(tri) pr_w_int((tri)->v0)
#define pr_triangle_smooth(tri) pr_w_int((tri)->v1)
#define pr_triangle_texcoords(tri) pr_w_int((tri)->v2)

/* The texture coordinates of one textured triangle's corners. */
typedef struct {
    real4 uv01;                /* u0, v0, u1, v1 */
    real4 uv2;                 /* u2, v2; with the uv pass, the face's shift (Mesh.texcoord_shift) */
} pr_texcoords;

/* One texture: width x height texels, rows from the image's top, from
 * texels[offset] on (8-bit sRGB, decoded through the host's table). */
typedef struct {
    int offset, width, height, unused;
} pr_texture;

/* One node of the 8-wide BVH (fp32 in every precision; boxes rounded
 * outward): the boxes of up to eight children, by component, and what each
 * child is (pycl_render/kernel/bvh.py documents the codes). */
typedef struct {
    float8 lo_x, hi_x, lo_y, hi_y, lo_z, hi_z;
    int8 child;
} pr_node8;

/* One node of the binary BVH of the rays path (Aila and Laine 2009: 64
 * bytes, fp32 in every precision, boxes rounded outward): the boxes of its
 * two children, read in three 16-byte loads, and their codes (as
 * pr_node8's: > 0 an inner node, < 0 a leaf, 0 none). */
typedef struct {
    float4 c0_xy;              /* child 0: lo.x, hi.x, lo.y, hi.y */
    float4 c1_xy;              /* child 1: the same */
    float4 z;                  /* lo.z, hi.z of child 0, then of child 1 */
    int4 child;                /* the two codes; then the node's parent and
                                  its sibling's code (the root's 0) */
} pr_node2;

/* One node of the rays path's 8-wide tree (PR_RAY_WIDE; Ylitie, Karras
 * and Laine 2017's quantised boxes): pr_node8's children and codes, each
 * box bound a byte q on a grid from the node's low corner, origin + q *
 * 2^e per axis, rounded outward (bvh.quantised_nodes). 96 bytes, against
 * pr_node8's 224. */
typedef struct {
    float origin_x, origin_y, origin_z;
    uint exponents;            /* bytes 0, 1, 2: the x, y, z steps' biased exponents */
    uchar8 lo_x, hi_x, lo_y, hi_y, lo_z, hi_z;
    int8 child;                /* as pr_node8's */
} pr_node8q;

/* The tree of the build's path: 8-wide for packets, binary for rays (or
 * 8-wide and quantised, PR_RAY_WIDE). */
#if PR_RAYS && PR_RAY_WIDE
typedef pr_node8q pr_bvh_node;
#elif PR_RAYS
typedef pr_node2 pr_bvh_node;
#else
typedef pr_node8 pr_bvh_node;
#endif

typedef struct {
    real4 n0, n1, n2;          /* unit vertex normals of one smooth triangle */
} pr_vertex_normals;

typedef struct {
    real4 c0, c1, c2;          /* linear RGBA vertex colours of one triangle's corners */
} pr_vertex_colours;

typedef struct {
    real4 t0, t1, t2;          /* per corner: unit tangent (xyz), the bitangent's sign (w) */
} pr_tangents;

typedef struct {
    real4 position;            /* xyz, point and spot */
    real4 direction;           /* xyz = unit direction the light travels */
    real4 intensity;           /* xyz = Isource (RGB) */
    real4 attenuation;         /* xyz = c, l, q */
    real4 spot;                /* x = cos(cutoff), y = falloff exponent */
    int kind;                  /* PR_LIGHT_* */
} pr_light;

typedef struct {
    real4 eye;                 /* camera position */
    real4 forward;             /* unit view direction */
    real4 right;               /* unit right * half image-plane width */
    real4 up;                  /* unit up * half image-plane height */
    real4 background;
    real4 ambient;             /* Ia */
    int width, height;
    int n_spheres, n_planes, n_triangles, n_lights;
    int samples_k;             /* k: k x k samples per pixel (a value, not a build flag:
                                  one program serves every sample count) */
    int n_coloured;            /* triangles with vertex colours (all, or 0 where the scene
                                  has none: a PR_VERTEX_COLOURS build renders it white) */
    int n_texcoords1;          /* entries of texcoords1 (as texcoords', or 0 without) */
    int n_tangents;            /* entries of tangents (as texcoords', or 0 without) */
} pr_frame;

/* One primary-ray hit, written by pr_trace_primary, read by pr_shade. */
typedef struct {
    real t;                    /* ray parameter; PR_FAR when nothing is hit */
    real u, v;                 /* barycentric weights of v1 and v2 (triangles) */
    int prim;                  /* spheres, then planes, then triangles; -1: miss */
} pr_hit;

#endif
