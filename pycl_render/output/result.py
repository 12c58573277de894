"""What a render returns: the image, its passes, its timings and the
timeline of device operations, as plain data (it can travel from a worker
process); and how it shows itself (a notebook's picture, sRGB-encoded as
the CLI's PNG) and saves itself, through the CLI's own writers."""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..operations import Operation, stage_seconds
from ..scene.model import Scene
from ..scene.settings import SRGB
from .camera import camera_json
from .png import PngEncoder
from .writer import write_image


@dataclass
class RenderResult:
    """A render's image and what came with it (Renderer.render,
    ReferenceRenderer.render). In a notebook it shows itself as the CLI's
    PNG would (`_repr_png_`); `save(path)` writes it as `pycl-render render
    -o path` would."""

    image: np.ndarray | None       # (H, W, 3), float32 or float64 (the precision); None when
                                   # the rows went elsewhere (Renderer.render(rows=...))
    build_s: float = 0.0           # program build (0 when it was cached)
    accel_s: float = 0.0           # BVH build (part of render_s; 0 for a reused tree)
    render_s: float = 0.0          # packing, BVH, uploads, launches, read-back (wall clock)
    timeline: tuple[Operation, ...] = ()                     # every device operation, in order
    rays: dict[str, int] = field(default_factory=dict)       # primary and shadow rays traced
    features: Any = None           # the features.Features it was built with, lanes resolved
    # Counting builds only (Features.counters): per ray kind ("primary",
    # "shadow"), each ray's (nodes, boxes, triangles, spheres), see
    # opencl/counters.py.
    counters: dict[str, np.ndarray] | None = None
    # The per-pixel passes the render asked for (scene/passes.py): {name:
    # (H, W) or (H, W, C)}, floats in the render's precision, ids int32; {}
    # without passes, and when the rows went to a `rows` callback (with their
    # bands).
    passes: dict[str, np.ndarray] = field(default_factory=dict)
    # The static scene rendered (its camera and gamma are the outputs'); None
    # for a result made by hand.
    scene: Scene | None = field(default=None, repr=False, compare=False)
    # The host's steps of the render (operations.HostStep: checks, packing
    # and upload, launches, waiting, read-back, post-processing...; profile
    # reports them); () for a result made by hand or by the reference.
    host_steps: tuple = field(default=(), repr=False, compare=False)

    @property
    def stage_s(self) -> dict[str, float]:
        """Kernel time per stage ("primary", "shade"), from the timeline."""
        return stage_seconds(self.timeline)

    def _whole(self) -> np.ndarray:
        if self.image is None:
            raise ValueError("this result's rows went to a rows callback: it holds no image")
        return self.image

    def _gamma(self) -> float | str:
        return self.scene.render.gamma if self.scene is not None else SRGB

    def save(self, path: str | Path, *, half: bool = False, frame: int = 1) -> None:
        """Write the image to `path` as the CLI does: the suffix picks the
        format (.png 8-bit as render.gamma says, .npy, .pfm, .exr; `half`:
        EXR in half floats), with its passes (EXR channels, or a .npy file
        each beside a PNG or .npy image) and its camera metadata
        (`<stem>.camera.json`, and an EXR's header; `frame`: the animation
        frame it shows). Atomic, as every output: the files appear whole or
        not at all. ValueError for a format that cannot hold the passes or
        a result without an image; UserError without OpenEXR for .exr."""
        camera = camera_json(self.scene, frame) if self.scene is not None else None
        write_image(path, self._whole(), self._gamma(), half=half, passes=self.passes,
                    camera=camera)

    def _repr_png_(self) -> bytes:
        """The image as the CLI's PNG (8-bit, sRGB-encoded unless the scene's
        render.gamma says otherwise): how IPython and Jupyter show a result."""
        image = self._whole()
        buffer = io.BytesIO()
        encoder = PngEncoder(buffer, image.shape[1], image.shape[0], self._gamma(), False)
        encoder.rows(0, image)
        encoder.finish()
        return buffer.getvalue()
