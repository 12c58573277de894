"""Constants the host and the kernels share, each defined once, here.

kernel/features.py hands every one of them to the kernels as a -D build
option, and kernels/common.h refuses to compile without them (#error): the
kernel sources never define them a second time. The host code (the BVH
build, the packing, the tile order, the reference) reads them from here.
"""

# The BVH traversal stack of kernels/bvh.cl, in entries; kernel/bvh.py never
# builds a tree that a ray could need more of (it proves the bound for every
# tree).
BVH_STACK = 128

# A BVH leaf's code stores its primitive count minus one in this many bits
# (after one kind bit, before the first primitive's index): leaves hold at most
# 2^LEAF_COUNT_BITS primitives.
LEAF_COUNT_BITS = 3
LEAF_MAX_PRIMITIVES = 1 << LEAF_COUNT_BITS

# The levels of inner nodes the rays path's walk keeps track of
# (kernels/bvh_ray.cl: one bit of its trail a level, at most 64, or one entry
# of its stack build): kernel/bvh.py refuses a tree of more than
# MAX_BINARY_DEPTH = 64 levels, so 64 always suffice (kernel/packing.py checks
# the tree it sends).
RAY_LEVELS = 64

# The rays path runs one ray per work-item, a work-group of RAY_TILE_PIXELS
# (64) being one 8x8 tile of pixels: its rays stay close through the BVH.
RAY_TILE_WIDTH = 8
RAY_TILE_PIXELS = 64

# Primary-ray packets are tiles TILE_WIDTH pixels wide and (lanes / TILE_WIDTH)
# high: a tile's rays stay closer together through the BVH than a row's
# (measured: docs/performance.md, "Constants and their figures").
TILE_WIDTH = 4

# Packets a primary-ray work-item traces together on the packets path, its
# tile then TILE_PACKETS x lanes pixels, walking the tree culled by the
# tile's bound (kernels/bvh.cl, pr_bvh_tile_nearest); 1 is the packet walk.
# More packets share more node tests but hold more private state per
# work-item (the sizes tried: docs/performance.md, "Tiles of primary rays").
TILE_PACKETS = 4

# Shadow-ray origins (Waechter & Binder, Ray Tracing Gems ch. 6): OFFSET_ULPS
# ulps along the normal, or, where a coordinate is below NEAR_ORIGIN_ZONE of
# the primitive's scale (ulps vanish near the origin), OFFSET_NEAR_ORIGIN of
# that scale. The reference renders in float64 and uses the fp64 values.
OFFSET_ULPS = 256
NEAR_ORIGIN_ZONE = 2.0 ** -5
OFFSET_NEAR_ORIGIN = {"fp32": 2.0 ** -16, "fp64": 2.0 ** -40}

# The ray parameter of "nothing hit": finite on purpose, as fast math assumes
# there is no inf.
FAR = {"fp32": 1e30, "fp64": 1e300}

# Farther than any two points of a scene the precision renders
# (scene/extent.py's EXTENT_RANGE bounds every coordinate by 1e12 in fp32 and
# 1e30 in fp64: points at most 2 sqrt(3) times that apart). The any-hit
# triangle test compares t det < tmax det; with tmax cut to this, the product
# stays of the order of t det itself, where a directional light's PR_FAR
# would overflow it.
TRIANGLE_REACH = {"fp32": 4e12, "fp64": 4e30}

# Squared length below which an interpolated vertex normal or a Blinn half
# vector counts as zero (the face normal, or no specular, instead). A double
# literal in the kernels in both precisions.
MIN_LENGTH2 = 1e-20

# pr_light.kind codes.
LIGHT_KINDS = {"point": 0, "spot": 1, "directional": 2}
