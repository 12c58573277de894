"""The OpenCL renderer: frames of a scene on one device, and ray queries.

Every launch and copy goes through a timeline.Recorder; the result carries
that timeline, and the stage times are derived from it.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
import pyopencl as cl

from ..errors import UserError
from ..kernel.bands import LOCAL_SIZE
from ..kernel.bvh import BvhParams
from ..kernel.features import Features, features_for
from ..operations import HostClock
from ..output.result import RenderResult
from ..scene.extent import check_extent
from ..scene.model import Scene
from .choice import default_device
from .frame import Frame, Rows
from .rays import RayQueries
from .timeline import Recorder

__all__ = ["Renderer"]


class Renderer(RayQueries):
    """Renders scenes on one OpenCL device.

    `device` is a pyopencl Device or a `--device` spec string (None: the
    default choice, see choice.default_device). The renderer owns its
    context and queue, the programs it built (at most
    `program_cache_size`), the BVHs of the last `bvh_cache_size`
    geometries, and the device buffers of the last scene it rendered
    (reused for a scene of equal content). One renderer may be shared by
    threads; its renders then run one at a time. `kernels` and `ray_bvh`
    are the kernel path and the rays path's tree of scenes that set none
    (render.kernels, render.ray_bvh; None: the device's path, the binary
    tree).
    """

    kind = "opencl"

    def __init__(self, device: cl.Device | str | None = None, *, program_cache_size: int = 32,
                 bvh_cache_size: int = 4, local_size: int | None = LOCAL_SIZE,
                 kernels: str | None = None, ray_bvh: str | None = None):
        if device is not None and not isinstance(device, (cl.Device, str)):
            raise UserError(f"Renderer: device must be a pyopencl Device or a --device spec "
                            f"string, got {type(device).__name__}")
        if not isinstance(device, cl.Device):
            device = default_device(device, Renderer)
        super().__init__(device, program_cache_size=program_cache_size,
                         bvh_cache_size=bvh_cache_size, local_size=local_size, kernels=kernels,
                         ray_bvh=ray_bvh)
        # The band size the last render of a scene's geometry and features
        # measured (bands.BAND_SECONDS): its next render starts with it.
        self._band_pixels: dict[tuple, int] = {}

    def render(self, scene: Scene, features: Features | None = None,
               bvh_params: BvhParams | None = None, *,
               rows: Callable[[np.ndarray, dict[str, np.ndarray]], None] | None = None
               ) -> RenderResult:
        """Render a static scene (one animation frame: `scene.at_frame(n)`).

        `features` defaults to what the scene needs; a superset (e.g. the
        all-on `Features()`, for a scene without textures) renders the same image
        with generic kernels.
        `bvh_params` sets how the BVH is built (default: BvhParams()).
        `rows`, when given, receives the image as it is made: successive
        (n, width, 3) bands of rows, top to bottom, each with the same rows
        of the passes the features ask for ({name: (n, width[, C])}, {}
        without passes; scene/passes.py), as rows(band, passes_band) (an
        output.writer.ImageWriter's write_rows), and the result's image and
        passes are None and {}; the time it takes is left out of render_s.
        Without it the whole image and passes are the result's.
        """
        if not isinstance(scene, Scene):
            raise UserError(f"Renderer.render: needs a Scene (load_scene, scene_from_dict), "
                            f"got {type(scene).__name__}")
        with self._device_errors():
            return self._render(scene, features, bvh_params, rows)

    def _render(self, scene: Scene, features: Features | None, bvh_params: BvhParams | None,
                rows: Rows | None) -> RenderResult:
        clock = HostClock()
        with clock.step("checks"):
            features = self.resolve(features or features_for(scene))
            check_extent(scene, features.precision)
            self._check_precision(features)
            # A new program builds (and its kernels compile) on the build
            # thread while this one packs the scene: the driver's compiler
            # releases the GIL.
            building = (None if self.programs.has("render.cl", self.build_options(features))
                        else self._builder.submit(self.program, features))
        with self._lock:
            start = time.perf_counter()
            recorder = Recorder(self.context, self.queue)
            # (should the upload fail, its error is the one raised; a build in
            # flight finishes on its thread and is cached for the next render)
            with clock.step("scene packing and upload"):
                packed, scene_buffers, fresh = self._upload(scene, features, bvh_params,
                                                            recorder)
            waiting = time.perf_counter()
            with clock.step("program lookup"):
                program, build_s = building.result() if building is not None else \
                    self.program(features)
                features = self.resolve(features)  # one-packet tiles, if the device refused more
            start += time.perf_counter() - waiting  # the build's time, not the render's
            with clock.step("frame buffers"):
                frame = Frame(self, scene, features, program, packed, scene_buffers, recorder,
                              rows)
            frame.run(self._band_pixels, clock)
            with clock.step("event timing"):
                timeline = recorder.operations()
            render_s = time.perf_counter() - start - frame.output_s
        settings = scene.render
        rays = {"primary": settings.width * settings.height * settings.samples,
                "shadow": frame.shadow_rays}
        return RenderResult(frame.image, build_s, packed.accel_s if fresh else 0.0, render_s,
                            timeline, rays, features,
                            frame.tally.counts() if frame.tally else None, frame.passes, scene,
                            tuple(clock.steps))
