"""What a scene needs -> the kernels' build options, decided in one place.

A scene without spot lights compiles no spot code, one without spheres no
sphere loop, and so on. Every -D option the kernels read is set here: the
feature flags, the packet and tile shape, and the constants shared with the
host (constants.py); kernels/common.h refuses to compile if one is missing.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass

import numpy as np

from .. import constants
from ..scene.arrays import used_maps
from ..scene.model import MAP_SLOTS, Mesh, Plane, Scene, Sphere, Triangle
from ..scene.passes import PASSES
from ..scene.passes import normalise as normalise_passes
from ..scene.settings import KernelPath, Model, Precision, RayBvh, TriangleTest, parsed

# Spheres and triangles go through a BVH from this many on; below it a
# linear loop is as fast and needs no build.
BVH_MIN_PRIMITIVES = 8
# The packets' bound and primary-ray tiles from this many on: a tree of
# fewer is one node, whose boxes the bound culls no cheaper than the lanes'
# own tests (docs/performance.md, "Tiles of primary rays").
BOUND_MIN_PRIMITIVES = 65

PACKET_LANES = (8, 16)
# The most packets a primary-ray tile may hold (one bit each of the tile
# walk's packet masks; each costs the work-item its rays' private state).
MAX_TILE_PACKETS = 8
# The shading maps beyond the diffuse one (Features.textures); the alpha
# map is the cutout's (Features.alpha).
OTHER_MAPS = tuple(slot for slot in MAP_SLOTS if slot not in ("diffuse", "alpha"))
_CHOICES = {"precision": Precision, "model": Model, "triangle_test": TriangleTest,
            "kernels": KernelPath, "ray_bvh": RayBvh}
_NAME = re.compile(r"[A-Za-z_]\w*")


@dataclass(frozen=True)
class Features:
    precision: Precision = Precision.FP32
    fast_math: bool = False
    spheres: bool = True
    planes: bool = True
    triangles: bool = True
    smooth: bool = True
    point: bool = True
    spot: bool = True
    directional: bool = True
    model: Model = Model.PHONG
    shadows: bool = True
    triangle_test: TriangleTest = TriangleTest.WATERTIGHT
    bvh: bool = True
    # Traversal counters (profile --counters): every kernel also writes each
    # ray's counts (kernels/common.h); never on in a normal render.
    counters: bool = False
    # Diffuse textures (MTL map_Kd) on some triangle that has texture
    # coordinates. A material's property, like the model: generic() keeps it
    # as the scene needs (texture code makes a build slower to compile:
    # docs/performance.md, "Constants and their figures").
    textures: bool = False
    # The other material parameters a texture gives on some textured face
    # (model.MAP_SLOTS after "diffuse", in that order), each compiled in
    # only when used, PR_MAP_<SLOT>; and whether a map moves the texture
    # coordinates (KHR_texture_transform, MTL -o and -s).
    maps: tuple[str, ...] = ()
    texture_transform: bool = False
    # Vertex colours on some mesh (glTF COLOR_0, PLY colours): they multiply kd.
    vertex_colours: bool = False
    # A map on some textured face reads the second texture coordinates
    # (glTF TEXCOORD_1): PR_TEXCOORD_1.
    texcoords1: bool = False
    # Alpha cutouts (MTL map_d, glTF alphaMode MASK) on some triangle: the
    # triangle tests of every traversal consult the alpha, PR_ALPHA.
    alpha: bool = False
    # The per-pixel passes the render delivers (passes.PASSES, in that order):
    # each compiles its own code in, PR_PASS_<NAME>; none in a render that
    # asks for none.
    passes: tuple[str, ...] = ()
    # The kernel path (settings.KernelPath): "packets" (PR_LANES rays per
    # work-item, for CPUs) or "rays" (one ray per work-item, for GPUs), the
    # same contract; None: the device's, filled in by Renderer.resolve with
    # the lanes.
    kernels: KernelPath | None = None
    # The rays path's tree (settings.RayBvh): "binary", 64-byte nodes of two
    # children walked with a trail of bits (kernels/bvh_ray.cl), or "wide8",
    # the packets' 8-wide tree with its boxes quantised to bytes, walked as
    # the packets walk it (kernels/bvh.cl) with a stack; None: the
    # renderer's choice, else binary. The packets' own tree is always
    # 8-wide (for_device clears the field there: one build).
    ray_bvh: RayBvh | None = None
    # Rays per work-item: 8 or 16 for packets (None: the device's native
    # vector width), 1 for rays; filled in by Renderer.resolve before a build.
    lanes: int | None = None
    # Primary-ray tiles are tile_width pixels wide and tile_pixels / tile_width
    # high (tile_pixels: the lanes of a primary-ray work-item's packets, or a
    # work-group of the rays path).
    tile_width: int = constants.TILE_WIDTH
    # Packets a primary-ray work-item traces together, culling the tree by
    # their tile's bound (packets path with a tree; see primary_packets).
    tile_packets: int = constants.TILE_PACKETS
    # The packet walks (shadow rays, arbitrary rays, primary rays one packet
    # a work-item) test each node's eight boxes against a bound of the
    # packet's rays first (kernels/bvh.cl): PR_PACKET_BOUND, on the packets
    # path in builds that count nothing (counts are each ray's own boxes).
    packet_bound: bool = True
    # Further -D NAME=VALUE options, for experiments that switch code in the
    # kernels (scripts/ab_kernels.py); they may not set a name set above.
    extra_defines: tuple[tuple[str, str], ...] = ()

    def __post_init__(self):
        # Settings arrive typed (scene.settings); a caller's string is
        # parsed here, once (ValueError for an unknown one).
        for name, kind in _CHOICES.items():
            object.__setattr__(self, name, parsed(kind, getattr(self, name), name))
        if tuple(self.maps) != tuple(slot for slot in OTHER_MAPS if slot in self.maps):
            raise ValueError(f"maps must be names of {OTHER_MAPS} in that order, "
                             f"got {self.maps!r}")
        if tuple(self.passes) != normalise_passes(self.passes):
            raise ValueError(f"passes must be names of {PASSES} in that order, "
                             f"got {self.passes!r}")
        if not 1 <= self.tile_packets <= MAX_TILE_PACKETS:
            raise ValueError(f"tile_packets must be 1 to {MAX_TILE_PACKETS}, "
                             f"got {self.tile_packets}")
        if self.lanes is not None:
            if self.kernels is None:  # the lanes say the path
                object.__setattr__(self, "kernels",
                                   KernelPath.RAYS if self.lanes == 1 else KernelPath.PACKETS)
            allowed = (1,) if self.kernels == "rays" else PACKET_LANES
            if self.lanes not in allowed:
                raise ValueError(f"lanes must be one of {allowed} for {self.kernels}, "
                                 f"got {self.lanes}")
            if self.tile_width < 1 or self.tile_pixels % self.tile_width:
                raise ValueError(f"tile_width must divide the tile's {self.tile_pixels} pixels, "
                                 f"got {self.tile_width}")
        own = self._own_defines()
        for name, value in self.extra_defines:
            if not _NAME.fullmatch(name) or not str(value) or re.search(r"\s", str(value)):
                raise ValueError(f"extra define {name}={value!r}: need NAME=VALUE without spaces")
            if name in own:
                raise ValueError(f"extra define {name}: set by Features itself (use its field)")

    @property
    def tile_pixels(self) -> int:
        """Pixels of a primary-ray tile: the lanes of the packets one
        work-item traces, or in the rays path a work-group's rays (None
        while the lanes are unresolved)."""
        if self.kernels == "rays":
            return constants.RAY_TILE_PIXELS
        return None if self.lanes is None else self.lanes * self.primary_packets

    @property
    def primary_packets(self) -> int:
        """Packets one primary-ray work-item traces: tile_packets on the
        packets path through a tree, else 1 (the tile walk needs the tree,
        and counting builds count the packet walk)."""
        if self.kernels == "rays" or not self.bvh or self.counters:
            return 1
        return self.tile_packets

    @property
    def primary_rays(self) -> int:
        """Rays one pr_trace_primary or pr_trace_rays work-item traces
        (lanes resolved)."""
        return self.lanes * self.primary_packets

    def for_device(self, kernels: KernelPath, lanes: int, ray_bvh: RayBvh | None = None
                   ) -> Features:
        """These features on a kernel path with its lanes: what
        Renderer.resolve fills in (the rays path's 8x8 tiles too, and its
        tree: this one's, else `ray_bvh`, else binary)."""
        if kernels == KernelPath.RAYS:
            return dataclasses.replace(self, kernels=kernels, lanes=1,
                                       tile_width=constants.RAY_TILE_WIDTH,
                                       ray_bvh=self.ray_bvh or ray_bvh or RayBvh.BINARY)
        return dataclasses.replace(self, kernels=kernels, lanes=lanes, ray_bvh=None)

    @property
    def tree_layout(self) -> str:
        """The BVH layout the build reads (bvh.LAYOUTS): "wide" for packets,
        "binary" or "wide_quantised" for rays (the path must be resolved)."""
        if self.kernels != "rays":
            return "wide"
        return "wide_quantised" if self.ray_bvh == "wide8" else "binary"

    def _own_defines(self) -> dict[str, str]:
        real = "" if self.precision == "fp64" else "f"  # C literal suffix of a `real`

        def literal(value: float) -> str:
            return f"{float(value)!r}{real}"

        flags = {
            "PR_FP64": self.precision == "fp64",
            "PR_HAS_SPHERES": self.spheres,
            "PR_HAS_PLANES": self.planes,
            "PR_HAS_TRIANGLES": self.triangles,
            "PR_HAS_SMOOTH": self.smooth,
            "PR_HAS_POINT": self.point,
            "PR_HAS_SPOT": self.spot,
            "PR_HAS_DIRECTIONAL": self.directional,
            "PR_MODEL_BLINN": self.model == "blinn",
            "PR_SHADOWS": self.shadows,
            "PR_TRIANGLE_MOLLER": self.triangle_test == "moller",
            "PR_HAS_BVH": self.bvh,
            "PR_COUNTERS": self.counters,
            "PR_HAS_TEXTURES": self.textures,
            "PR_RAY_WIDE": self.tree_layout == "wide_quantised",
            "PR_PACKET_BOUND": self.packet_bound and self.kernels != "rays" and not self.counters,
            **{f"PR_MAP_{slot.upper()}": slot in self.maps for slot in OTHER_MAPS},
            "PR_TEXTURE_TRANSFORM": self.texture_transform,
            "PR_VERTEX_COLOURS": self.vertex_colours,
            "PR_ALPHA": self.alpha,
            "PR_TEXCOORD_1": self.texcoords1,
            **{f"PR_PASS_{name.upper()}": name in self.passes for name in PASSES},
        }
        defines = {name: str(int(value)) for name, value in flags.items()}
        defines.update({
            "PR_LANES": str(self.lanes),
            "PR_TILE_W": str(self.tile_width),
            "PR_TILE_PIXELS": str(self.tile_pixels),
            "PR_TILE_PACKETS": str(self.primary_packets),
            "PR_BVH_STACK": str(constants.BVH_STACK),
            "PR_RAY_LEVELS": str(constants.RAY_LEVELS),
            "PR_LEAF_COUNT_BITS": str(constants.LEAF_COUNT_BITS),
            "PR_FAR": literal(constants.FAR[self.precision]),
            "PR_TRIANGLE_REACH": literal(constants.TRIANGLE_REACH[self.precision]),
            "PR_OFFSET_ULPS": literal(constants.OFFSET_ULPS),
            "PR_OFFSET_NEAR_ORIGIN": literal(constants.OFFSET_NEAR_ORIGIN[self.precision]),
            "PR_NEAR_ORIGIN_ZONE": literal(constants.NEAR_ORIGIN_ZONE),
            "PR_MIN_LENGTH2": repr(float(constants.MIN_LENGTH2)),
        })
        defines.update({f"PR_LIGHT_{kind.upper()}": str(code)
                        for kind, code in constants.LIGHT_KINDS.items()})
        return defines

    def defines(self) -> dict[str, str]:
        """Every -D NAME=VALUE of the build (the path and lanes must be resolved)."""
        if self.lanes is None:
            raise ValueError("Features.lanes is unresolved (Renderer.resolve sets the device's)")
        return {**self._own_defines(), **dict(self.extra_defines)}

    def build_options(self) -> list[str]:
        options = [f"-D{name}={value}" for name, value in self.defines().items()]
        if self.fast_math:
            options.append("-cl-fast-relaxed-math")
        return options

    def generic(self) -> Features:
        """The same render settings with every primitive, light kind, smooth
        normals and the BVH compiled in: a superset of the scene's geometry
        and lights (the baseline of the specialisation gain), walked as any
        tree (the packets' bound and tiles, as Features() has them); textures
        and passes stay as the scene needs them."""
        kinds = ("spheres", "planes", "triangles", "smooth", "point", "spot", "directional", "bvh",
                 "packet_bound")
        return dataclasses.replace(self, **dict.fromkeys(kinds, True),
                                   tile_packets=constants.TILE_PACKETS)


def _triangle_materials(scene: Scene) -> set[int]:
    """The material indices some triangle of the scene uses."""
    used: set[int] = set()
    for obj in scene.objects:
        if isinstance(obj, Triangle):
            used.add(obj.material)
        elif isinstance(obj, Mesh):
            used.update(np.unique(obj.face_materials()).tolist())
    return used


def features_for(scene: Scene) -> Features:
    """The features of `scene` as it will be rendered (overrides already applied).

    Animation changes values, never which kinds exist, so one set serves
    every frame.
    """
    kinds = {type(o) for o in scene.objects}
    lights = {light.kind for light in scene.lights}
    meshes = [o for o in scene.objects if isinstance(o, Mesh)]
    bounded = sum(isinstance(o, (Sphere, Triangle)) for o in scene.objects) + \
        sum(len(m.corners) for m in meshes)
    r = scene.render
    slots, moved = used_maps(scene)
    return Features(
        precision=r.precision,
        fast_math=r.fast_math,
        spheres=Sphere in kinds,
        planes=Plane in kinds,
        triangles=Triangle in kinds or bool(meshes),
        smooth=any(m.shaded_smooth for m in meshes),
        point="point" in lights,
        spot="spot" in lights,
        directional="directional" in lights,
        model=r.model,
        shadows=r.shadows and bool(lights),
        triangle_test=r.triangle_test,
        kernels=r.kernels,
        ray_bvh=r.ray_bvh,
        bvh=bounded >= BVH_MIN_PRIMITIVES,
        packet_bound=bounded >= BOUND_MIN_PRIMITIVES,
        tile_packets=constants.TILE_PACKETS if bounded >= BOUND_MIN_PRIMITIVES else 1,
        textures="diffuse" in slots,
        maps=tuple(slot for slot in OTHER_MAPS if slot in slots),
        texture_transform=moved,
        texcoords1="uv_set_1" in slots,
        vertex_colours=any(m.colours is not None for m in meshes),
        alpha=any(scene.materials[k].alpha_cutoff > 0 for k in _triangle_materials(scene)),
        passes=r.passes,
    )


# Every build the host can produce, as one boolean per choice: each field
# of Features, with lanes as 8 or 16, the passes as none or all seven and
# the maps beyond the diffuse one as none or all four (each pass's and
# each map's code stands alone under its own flag:
# tests/kernels_vs_reference/test_passes.py and test_maps.py build each
# one alone). The kernels' build tests cover them
# (tests/opencl/test_variants.py, scripts/check_variants.py).
VARIANT_FLAGS = ("fp64", "fast_math", "spheres", "planes", "triangles", "smooth", "point",
                 "spot", "directional", "blinn", "shadows", "moller", "bvh",
                 "lanes16", "counters", "textures", "rays", "ray_wide", "passes", "maps",
                 "texture_transform", "vertex_colours", "alpha", "texcoords1")


def reachable(c) -> object:
    """Whether features_for (plus profile's counting build) can produce a
    choice `c` (flag -> NumPy bool, scalar or array: elementwise; Python's
    `~True` is -2, so plain bools go through variant_reachable):
    smooth normals, maps, vertex colours and cutouts need triangles, a
    texture transform a map, a BVH spheres or triangles, shadows a light,
    and a scene has some primitive; the rays path has one lane, and only it
    has a choice of tree."""
    return ((c["triangles"] | ~(c["smooth"] | c["textures"] | c["maps"] | c["vertex_colours"] |
                                c["alpha"])) &
            (c["textures"] | c["maps"] | ~c["texture_transform"]) &
            (c["textures"] | c["maps"] | c["alpha"] | ~c["texcoords1"]) &
            ~(c["rays"] & c["lanes16"]) &
            (c["rays"] | ~c["ray_wide"]) &
            (c["spheres"] | c["triangles"] | ~c["bvh"]) &
            (c["point"] | c["spot"] | c["directional"] | ~c["shadows"]) &
            (c["spheres"] | c["planes"] | c["triangles"]))


# The flags `reachable` constrains; the others (precision, fast math, model,
# triangle test, counters, passes) combine freely with every choice of them.
CONSTRAINED_FLAGS = ("spheres", "planes", "triangles", "smooth", "point", "spot", "directional",
                     "shadows", "bvh", "lanes16", "textures", "rays", "ray_wide", "maps",
                     "texture_transform", "vertex_colours", "alpha", "texcoords1")
FREE_FLAGS = tuple(f for f in VARIANT_FLAGS if f not in CONSTRAINED_FLAGS)


def variant_reachable(row: dict[str, bool]) -> bool:
    """`reachable` of one choice."""
    return bool(reachable({k: np.bool_(v) for k, v in row.items()}))


def constrained_rows() -> np.ndarray:
    """(R, len(CONSTRAINED_FLAGS)) uint8: every reachable choice of the
    constrained flags (each with every choice of FREE_FLAGS is a reachable
    build: R * 2^len(FREE_FLAGS) in all)."""
    k = len(CONSTRAINED_FLAGS)
    bits = (np.arange(1 << k, dtype=np.uint32)[:, None] >> np.arange(k, dtype=np.uint32)) & 1
    columns = {name: bits[:, i].astype(bool) for i, name in enumerate(CONSTRAINED_FLAGS)}
    return bits[reachable(columns)].astype(np.uint8)


def variant_rows() -> np.ndarray:
    """(N, len(VARIANT_FLAGS)) uint8: every reachable choice, each row in
    VARIANT_FLAGS order (the constrained rows times every free choice)."""
    constrained = constrained_rows()
    f = len(FREE_FLAGS)
    free = ((np.arange(1 << f, dtype=np.uint32)[:, None] >> np.arange(f, dtype=np.uint32)) &
            1).astype(np.uint8)
    rows = np.zeros((len(constrained), len(free), len(VARIANT_FLAGS)), np.uint8)
    for i, name in enumerate(CONSTRAINED_FLAGS):
        rows[:, :, VARIANT_FLAGS.index(name)] = constrained[:, i, None]
    for i, name in enumerate(FREE_FLAGS):
        rows[:, :, VARIANT_FLAGS.index(name)] = free[None, :, i]
    return rows.reshape(-1, len(VARIANT_FLAGS))


def variant_features(row: tuple[bool, ...] | dict[str, bool]) -> Features:
    """The Features of one choice (lanes resolved: 8 or 16)."""
    c = {name: bool(value) for name, value in (row.items() if isinstance(row, dict) else
                                               zip(VARIANT_FLAGS, row, strict=True))}
    return Features(precision="fp64" if c["fp64"] else "fp32", fast_math=c["fast_math"],
                    spheres=c["spheres"], planes=c["planes"], triangles=c["triangles"],
                    smooth=c["smooth"], point=c["point"], spot=c["spot"],
                    directional=c["directional"], model="blinn" if c["blinn"] else "phong",
                    shadows=c["shadows"], triangle_test="moller" if c["moller"] else "watertight",
                    bvh=c["bvh"], counters=c["counters"], textures=c["textures"],
                    maps=OTHER_MAPS if c["maps"] else (),
                    texture_transform=c["texture_transform"],
                    vertex_colours=c["vertex_colours"], alpha=c["alpha"],
                    texcoords1=c["texcoords1"],
                    ray_bvh="wide8" if c["ray_wide"] else "binary",
                    passes=PASSES if c["passes"] else ()
                    ).for_device("rays" if c["rays"] else "packets", 16 if c["lanes16"] else 8)
