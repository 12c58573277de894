"""pycl-render: a Phong ray tracer whose hot paths are OpenCL C kernels.

    from pycl_render import load_scene, Renderer, render_reference
    scene = load_scene("scenes/showcase.toml")
    image = Renderer().render(scene).image        # (H, W, 3) linear floats
"""

from .errors import SceneError, UserError
from .scene.load import load_scene, scene_from_dict
from .scene.model import Scene

__all__ = ["RenderResult", "Renderer", "Scene", "SceneError", "UserError", "load_scene",
           "render_reference", "scene_from_dict"]
__version__ = "0.1.0"


def __getattr__(name):
    # pyopencl is imported only when the OpenCL renderer is asked for, so the
    # scene API and the reference work (and load fast) without a device.
    if name == "Renderer":
        from .opencl.renderer import Renderer
        return Renderer
    if name == "RenderResult":
        from .output.result import RenderResult
        return RenderResult
    if name == "render_reference":
        from .reference.renderer import render_reference
        return render_reference
    raise AttributeError(name)
