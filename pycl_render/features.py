"""What a scene needs -> the kernels' build options, decided in one place.

A scene without spot lights compiles no spot code, one without spheres no
sphere loop, and so on: every flag in kernels/common.h is set here (common.h
refuses to compile if one is missing).
"""

from __future__ import annotations

from dataclasses import dataclass

from .scene import Mesh, Plane, Scene, Sphere, Triangle

# Spheres and triangles go through a BVH from this many on; below it a
# linear loop is as fast and needs no build.
BVH_MIN_PRIMITIVES = 8


@dataclass(frozen=True)
class Features:
    precision: str = "fp32"
    fast_math: bool = False
    spheres: bool = True
    planes: bool = True
    triangles: bool = True
    smooth: bool = True
    point: bool = True
    spot: bool = True
    directional: bool = True
    model: str = "phong"
    shadows: bool = True
    samples_per_axis: int = 1
    triangle_test: str = "watertight"
    bvh: bool = True

    def defines(self) -> dict[str, int]:
        return {
            "PR_FP64": int(self.precision == "fp64"),
            "PR_HAS_SPHERES": int(self.spheres),
            "PR_HAS_PLANES": int(self.planes),
            "PR_HAS_TRIANGLES": int(self.triangles),
            "PR_HAS_SMOOTH": int(self.smooth),
            "PR_HAS_POINT": int(self.point),
            "PR_HAS_SPOT": int(self.spot),
            "PR_HAS_DIRECTIONAL": int(self.directional),
            "PR_MODEL_BLINN": int(self.model == "blinn"),
            "PR_SHADOWS": int(self.shadows),
            "PR_SAMPLES_K": self.samples_per_axis,
            "PR_TRIANGLE_MOLLER": int(self.triangle_test == "moller"),
            "PR_HAS_BVH": int(self.bvh),
        }

    def build_options(self) -> list[str]:
        options = [f"-D{name}={value}" for name, value in self.defines().items()]
        if self.fast_math:
            options.append("-cl-fast-relaxed-math")
        return options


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
    return Features(
        precision=r.precision,
        fast_math=r.fast_math,
        spheres=Sphere in kinds,
        planes=Plane in kinds,
        triangles=Triangle in kinds or bool(meshes),
        smooth=any(m.smooth for m in meshes),
        point="point" in lights,
        spot="spot" in lights,
        directional="directional" in lights,
        model=r.model,
        shadows=r.shadows and bool(lights),
        samples_per_axis=r.samples_per_axis,
        triangle_test=r.triangle_test,
        bvh=bounded >= BVH_MIN_PRIMITIVES,
    )
