"""A render's settings, the `[render]` table: one validated, typed object
that a scene file and the command line's overrides both become
(`read_render`), and that travels unchanged to the kernels' build options.
Its choices are enums of strings (Precision.FP32 == "fp32"), so a setting
read once is never parsed again on its way down."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

from .passes import PASSES
from .reads import KeyReads, Vec3, is_number, shown, suggest, type_name


class Model(StrEnum):
    """render.model: the specular term."""
    PHONG = "phong"   # (R.V)^n
    BLINN = "blinn"   # (N.H)^n


class Precision(StrEnum):
    """render.precision: the kernels' `real`."""
    FP32 = "fp32"
    FP64 = "fp64"


class TriangleTest(StrEnum):
    """render.triangle_test: the ray-triangle intersection."""
    WATERTIGHT = "watertight"  # Woop, Benthin and Wald 2013: no ray slips through a shared edge
    MOLLER = "moller"          # Moller and Trumbore 1997


class KernelPath(StrEnum):
    """render.kernels: how rays map onto work-items."""
    PACKETS = "packets"  # a packet of PR_LANES rays per work-item (CPUs)
    RAYS = "rays"        # one ray per work-item (GPUs)


class RayBvh(StrEnum):
    """render.ray_bvh: the rays path's tree."""
    BINARY = "binary"  # two children a node, walked with a trail of bits (no stack)
    WIDE8 = "wide8"    # the packets' 8-wide tree, its boxes quantised to bytes


def parsed(kind: type[StrEnum], value: Any, name: str) -> Any:
    """`value` as the `kind` it names (a member, or None, stays as it is):
    how a setting given in Python as a string is read once; ValueError
    naming `name` and the choices for any other."""
    if value is None or isinstance(value, kind):
        return value
    if value not in tuple(kind):
        raise ValueError(f"{name}: must be one of {', '.join(kind)}, got {value!r}")
    return kind(value)


MODELS = tuple(Model)
PRECISIONS = tuple(Precision)
TRIANGLE_TESTS = tuple(TriangleTest)
KERNEL_PATHS = tuple(KernelPath)
RAY_BVHS = tuple(RayBvh)
SRGB = "srgb"  # render.gamma's default: the sRGB curve, not a power law
MAX_SIZE = 16384
MAX_SAMPLES = 1024


@dataclass(frozen=True)
class RenderSettings:
    """A scene's `[render]` table, every key validated (read_render): its
    fields are the table's keys, with their defaults (docs/scene-format.md
    says what each means). `Scene.with_render` replaces some, checked as
    the file's are."""

    width: int = 640
    height: int = 480
    samples: int = 1
    background: Vec3 = (0.0, 0.0, 0.0)
    model: Model = Model.PHONG
    shadows: bool = True
    gamma: float | str = SRGB  # 8-bit output: "srgb", or a power-law exponent
    precision: Precision = Precision.FP32
    fast_math: bool = False
    triangle_test: TriangleTest = TriangleTest.WATERTIGHT
    kernels: KernelPath | None = None  # None: the device's (kernel.features)
    ray_bvh: RayBvh | None = None      # None: the renderer's, else binary
    passes: tuple[str, ...] = ()  # per-pixel passes (passes.PASSES), in PASSES order

    @property
    def samples_per_axis(self) -> int:
        return math.isqrt(self.samples)

    def replaced(self, source: str, **changes: Any) -> RenderSettings:
        """A copy with some settings replaced (command-line overrides),
        checked as the file format checks them (SceneError naming the key
        of `source`)."""
        current = {name: getattr(self, name) for name in KEYS}
        return read_render(KeyReads(source), {**current, **changes})


KEYS = tuple(f.name for f in dataclasses.fields(RenderSettings))  # the [render] table's keys


def read_render(reads: KeyReads, value: Any) -> RenderSettings:
    """The `[render]` table `value`, checked key by key."""
    t = reads.table(value, "render", KEYS)
    d = RenderSettings()
    samples = reads.integer(t.get("samples", d.samples), "render.samples", 1, MAX_SAMPLES)
    if math.isqrt(samples) ** 2 != samples:
        raise reads.fail("render.samples",
                         f"must be a perfect square (1, 4, 9, 16, ...), got {samples}")

    def choice(key: str, kind: type[StrEnum], default) -> Any:
        given = t.get(key, default)
        if given is None:
            return None
        return kind(reads.choice(given, f"render.{key}", tuple(kind)))

    return RenderSettings(
        width=reads.integer(t.get("width", d.width), "render.width", 1, MAX_SIZE),
        height=reads.integer(t.get("height", d.height), "render.height", 1, MAX_SIZE),
        samples=samples,
        background=reads.color(t.get("background", list(d.background)), "render.background"),
        model=choice("model", Model, d.model),
        shadows=reads.boolean(t.get("shadows", d.shadows), "render.shadows"),
        gamma=_gamma(reads, t.get("gamma", d.gamma)),
        precision=choice("precision", Precision, d.precision),
        fast_math=reads.boolean(t.get("fast_math", d.fast_math), "render.fast_math"),
        triangle_test=choice("triangle_test", TriangleTest, d.triangle_test),
        kernels=choice("kernels", KernelPath, None),
        ray_bvh=choice("ray_bvh", RayBvh, None),
        passes=_passes(reads, t.get("passes", [])),
    )


def _passes(reads: KeyReads, value: Any) -> tuple[str, ...]:
    """render.passes: a list of pass names, each once, kept in PASSES order."""
    if not isinstance(value, (list, tuple)):
        raise reads.fail("render.passes", f"must be a list of pass names, got {shown(value)}")
    listed = ", ".join(f'"{name}"' for name in PASSES)
    for i, name in enumerate(value):
        if not isinstance(name, str) or name not in PASSES:
            guess = suggest(name, PASSES)
            raise reads.fail(f"render.passes[{i}]",
                             f"must be one of {listed}, got {shown(name)}" +
                             (f' (did you mean "{guess}"?)' if guess else ""))
        if name in value[:i]:
            raise reads.fail(f"render.passes[{i}]", f'"{name}" is listed twice')
    return tuple(name for name in PASSES if name in value)


def _gamma(reads: KeyReads, value: Any) -> float | str:
    if value == SRGB:
        return value
    if not is_number(value):
        raise reads.fail("render.gamma", f'must be "srgb" or a number > 0, got {type_name(value)}')
    return reads.number(value, "render.gamma", lo=0.0, lo_open=True)
