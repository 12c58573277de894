"""Whether a scene's scale is one its precision renders correctly: the
largest coordinate magnitude (Scene.extent) against each precision's
range, checked where the precision is final."""

from __future__ import annotations

import numpy as np

from ..errors import SceneError
from .model import Mesh, Plane, Scene, Sphere, Triangle, object_keys
from .reads import shown

# The largest coordinate magnitude of a scene each precision renders
# correctly: fp32 matched the reference (no acne, no leaks) across this
# range and lost the image past it; fp64 held across its own
# (docs/performance.md, "Scales").
EXTENT_RANGE = {"fp32": (1e-12, 1e12), "fp64": (1e-30, 1e30)}
FLOAT32_MAX = float(np.finfo(np.float32).max)


def check_extent(scene: Scene, precision: str | None = None) -> None:
    """SceneError unless the scene's scale is one `precision` (default: the
    scene's render.precision) renders correctly (EXTENT_RANGE); for fp32, it
    says when fp64 would. Checked where the precision is final: by the job
    loop once overrides apply, by `validate`, and by Renderer.render."""
    precision = precision or scene.render.precision
    if precision == "fp32":
        _check_fp32_texcoords(scene)
    lo, hi = EXTENT_RANGE[precision]
    extent = scene.extent
    if lo <= extent <= hi:
        return
    advice = "scale the scene"
    fp64_lo, fp64_hi = EXTENT_RANGE["fp64"]
    if precision == "fp32" and fp64_lo <= extent <= fp64_hi:
        advice = "use --precision fp64 (render.precision = \"fp64\"), or scale the scene"
    cause = f" (at {where})" if (where := _holder(scene, extent)) else ""
    camera = scene.camera
    if camera.fitted and max(map(abs, camera.position)) == extent:
        cause = (f" (camera.fit put the camera there, to frame the scene in a "
                 f"{shown(camera.fov)} degree fov)")
        advice = "widen camera.fov, or place the camera without camera.fit"
    raise SceneError(f"{scene.source}: render.precision: {precision} renders scenes whose largest "
                     f"coordinate is in [{shown(lo)}, {shown(hi)}], this one's is {extent:.4g}"
                     f"{cause}; {advice}")


def _holder(scene: Scene, extent: float) -> str:
    """The key whose coordinate is the scene's extent (Scene.extent's
    parts, in its order), for the message: a mesh's with its file."""
    camera = scene.camera
    if max(map(abs, (*camera.position, *camera.look_at))) == extent:
        return "camera"
    for i, light in enumerate(scene.lights):
        if light.position and max(map(abs, light.position)) == extent:
            return f"lights[{i}].position"
    for key, obj in zip(object_keys(scene.objects), scene.objects, strict=True):
        if isinstance(obj, Mesh):
            if obj.extent == extent:
                return f"{key}, {obj.file.name}"
        elif isinstance(obj, Sphere):
            if max(abs(c) + obj.radius for c in obj.center) == extent:
                return key
        elif isinstance(obj, Plane):
            if max(map(abs, obj.point)) == extent:
                return f"{key}.point"
        elif isinstance(obj, Triangle):
            if max(abs(c) for v in obj.vertices for c in v) == extent:
                return f"{key}.vertices"
    return "an animation key" if scene.animation is not None else ""


def _check_fp32_texcoords(scene: Scene) -> None:
    """SceneError when a mesh's texture coordinates (as packed: reduced per
    face) overflow float32: an infinite coordinate has no texel."""
    for key, obj in zip(object_keys(scene.objects), scene.objects, strict=True):
        if isinstance(obj, Mesh) and obj.texcoords is not None and len(obj.texcoords):
            largest = float(np.max(np.abs(obj.texcoords)))
            if largest > FLOAT32_MAX:
                raise SceneError(f"{scene.source}: {key}.file: texture coordinates up to "
                                 f"{largest:.4g} are beyond fp32's range ({FLOAT32_MAX:.4g}); "
                                 "use --precision fp64 (render.precision = \"fp64\")")
