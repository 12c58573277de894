"""Shared fixtures: one OpenCL renderer per session, scene helpers, image metrics."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parent.parent
SCENES = REPO / "scenes"


# A comma-separated list of P:D specs: the tests run on those devices only
# (scripts/gpu_check.sh: the GPU alone, where the CPU devices are tested
# elsewhere). Unset: every device.
TEST_DEVICES_ENV = "PYCL_RENDER_TEST_DEVICES"


def _device_health() -> dict:
    """Every device's spec and its probe's Health (device_probe.py)."""
    import os

    from pycl_render.opencl.choice import usable_specs

    wanted = [s.strip() for s in os.environ.get(TEST_DEVICES_ENV, "").split(",") if s.strip()]
    health = usable_specs()
    return {spec: h for spec, h in health.items() if not wanted or spec in wanted}


HEALTH = _device_health()
ALL_DEVICES = list(HEALTH)
# The devices that can render: the tests run on each; the others are
# skipped with their reason, which pytest's summary (-ra) shows.
DEVICES = [spec for spec, h in HEALTH.items() if h.usable]
NO_DEVICE = ("no usable OpenCL device (pip install '.[intel]', or pyopencl[pocl] on a CPU "
             "its LLVM knows, brings one)" + "".join(
                 f"; {spec}: {h.reason}" for spec, h in HEALTH.items() if not h.usable))
# For tests that render through the CLI or a default Renderer().
requires_device = pytest.mark.skipif(not DEVICES, reason=NO_DEVICE)


def renderer_on(spec: str, **options):
    """A Renderer on device `spec`; the test is skipped, saying why, where
    no device or this one cannot render."""
    if not DEVICES:
        pytest.skip(NO_DEVICE)
    if not HEALTH[spec].usable:
        pytest.skip(f"device {spec} cannot render: {HEALTH[spec].reason}")
    from pycl_render.opencl.renderer import Renderer

    return Renderer(spec, **options)


@pytest.fixture(scope="session", params=ALL_DEVICES or ["none"])
def renderer(request):
    """A renderer on each OpenCL device present (two PoCL builds and Intel's
    runtime in CI: three implementations of the same kernels, one
    portability check); a device that cannot render is skipped, saying why."""
    return renderer_on(request.param)


def _pocl_first() -> str | None:
    """The first usable PoCL device, else the first usable device: the one
    whose clang front end the warnings-as-errors builds are written for."""
    from pycl_render.opencl.devices import all_devices

    pocl = [f"{p}:{d}" for p, d, dev in all_devices()
            if "portable computing" in dev.platform.name.lower()]
    return next((spec for spec in pocl if spec in DEVICES), DEVICES[0] if DEVICES else None)


POCL_FIRST = _pocl_first()


@pytest.fixture(scope="session")
def pocl_renderer():
    """A renderer on the first usable PoCL device (else the first usable one)."""
    return renderer_on(POCL_FIRST or "none")


# The kernel paths (features.py), tested alike: packets, rays through the
# binary tree, and rays through the quantised 8-wide tree (render.ray_bvh =
# "wide8", an alternative kept for a GPU to time; it differs from the rays
# path only in its tree: tested on the first device, against the reference
# on every scene and in the matrices where a tree matters, tree_renderer).
PATHS = ("packets", "rays", "wide8")
PATH_OPTIONS = {"packets": {"kernels": "packets"}, "rays": {"kernels": "rays"},
                "wide8": {"kernels": "rays", "ray_bvh": "wide8"}}
FIRST = (DEVICES or ALL_DEVICES or ["none"])[0]


@pytest.fixture(scope="session", params=[f"{spec}-{path}" for spec in ALL_DEVICES or ["none"]
                                         for path in PATHS if spec == FIRST or path != "wide8"])
def path_renderer(request):
    """A renderer on each device and kernel path (the kernels against the
    reference: the rays path passes what the packets pass)."""
    spec, path = request.param.rsplit("-", 1)
    return renderer_on(spec, **PATH_OPTIONS[path])


@pytest.fixture(scope="session", params=PATHS[:2])
def first_renderer(request):
    """A renderer on the first usable device only, on each kernel path: for
    the big matrices of modes (every precision, math mode and triangle
    test), whose portability the per-device tests already check, kept to
    one device's builds."""
    return renderer_on(FIRST, **PATH_OPTIONS[request.param])


@pytest.fixture(scope="session", params=PATHS)
def tree_renderer(request):
    """first_renderer with the rays path's wide8 tree too: for the matrices
    where the tree decides (scene scales, extremes, shared edges, counts)."""
    return renderer_on(FIRST, **PATH_OPTIONS[request.param])


def generic_features(precision: str, fast_math: bool, triangle_test: str = "watertight"):
    """Every feature compiled in (the same image as a scene's own build), so
    that tests over many scenes share one build per mode."""
    from pycl_render.kernel.features import Features

    return Features(precision=precision, fast_math=fast_math, triangle_test=triangle_test)


def surfaces_build(scene):
    """The scene's generic build with every surface feature compiled in
    (every map, the texture transform, vertex colours, alpha cutouts, the
    second texture coordinates): the
    surface tests' scenes render the same through it as through their own
    builds (tests/kernel/test_features.py), and share one build a mode."""
    import dataclasses

    from pycl_render.kernel.features import OTHER_MAPS, features_for

    return dataclasses.replace(features_for(scene).generic(), textures=True, maps=OTHER_MAPS,
                               texture_transform=True, vertex_colours=True, alpha=True,
                               texcoords1=True)


def gltf_quad_buffers():
    """A unit quad's glTF buffer (positions, texture coordinates with the
    file's v down, uint16 indices) and its bufferViews and accessors 0..2."""
    positions = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], "<f4")
    uv = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], "<f4")
    indices = np.array([0, 1, 2, 0, 2, 3], "<u2")
    blob = positions.tobytes() + uv.tobytes() + indices.tobytes()
    views = [{"buffer": 0, "byteOffset": 0, "byteLength": 48},
             {"buffer": 0, "byteOffset": 48, "byteLength": 32},
             {"buffer": 0, "byteOffset": 80, "byteLength": 12}]
    accessors = [{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3"},
                 {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC2"},
                 {"bufferView": 2, "componentType": 5123, "count": 6, "type": "SCALAR"}]
    return blob, views, accessors


def check_surface_image(image, ref, precision: str) -> None:
    """The surface tests' tolerance of a kernel image against the
    reference's: fp64 within 1e-9; fp32 PSNR >= 60 dB with at most 0.1% of
    pixels off by 1/255 (a lookup on a texel edge may fall to either side)."""
    assert np.isfinite(image).all() and (image >= 0).all()
    if precision == "fp64":
        assert np.abs(image - ref).max() < 1e-9
    else:
        assert psnr(image, ref) >= 60.0 and fraction_off(image, ref) <= 0.001


def check_surface_render(renderer, scene, precision: str) -> None:
    """The scene through the surface tests' shared build (surfaces_build),
    held to the reference by check_surface_image."""
    from pycl_render.reference.renderer import render_reference

    image = renderer.render(scene, surfaces_build(scene)).image.astype(np.float64)
    check_surface_image(image, render_reference(scene), precision)


def skip_without_fp64(renderer) -> None:
    """Skip (saying so) on a device without fp64, which renders fp32 only."""
    from pycl_render.opencl.devices import has_fp64

    if not has_fp64(renderer.device):
        pytest.skip("the device has no fp64")


# A 3x2 texture of distinct colours: every map of a test shows through it.
CHECKER = np.array([[[200, 30, 30], [30, 200, 30], [30, 30, 200]],
                    [[250, 250, 250], [10, 10, 10], [128, 64, 32]]], np.uint8)


def write_gltf_quad(folder, material: dict, images: dict[str, bytes],
                    attributes: dict | None = None, node: dict | None = None) -> str:
    """The unit quad (gltf_quad_buffers) as `folder`/quad.gltf with one
    material and `images` (file name -> bytes) beside it; `attributes`:
    more per-vertex attributes, name -> (count, k) float values (4 but to
    test a wrong count), as VEC{k} accessors; `node`: more keys of its
    node (a transform)."""
    import json

    blob, views, accessors = gltf_quad_buffers()
    named = {"POSITION": 0, "TEXCOORD_0": 1}
    for name, values in (attributes or {}).items():
        data = np.asarray(values, "<f4")
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": data.nbytes})
        accessors.append({"bufferView": len(views) - 1, "componentType": 5126,
                          "count": len(data), "type": f"VEC{data.shape[1]}"})
        named[name] = len(accessors) - 1
        blob += data.tobytes()
    (folder / "quad.bin").write_bytes(blob)
    for name, data in images.items():
        (folder / name).write_bytes(data)
    doc = {"asset": {"version": "2.0"}, "scenes": [{"nodes": [0]}],
           "nodes": [{"mesh": 0, **(node or {})}],
           "meshes": [{"primitives": [{"attributes": named, "indices": 2, "material": 0}]}],
           "materials": [material], "accessors": accessors, "bufferViews": views,
           "buffers": [{"byteLength": len(blob), "uri": "quad.bin"}],
           "images": [{"uri": name} for name in images],
           "textures": [{"source": k} for k in range(len(images))]}
    (folder / "quad.gltf").write_text(json.dumps(doc))
    return "quad.gltf"


def uniform_png(rgb) -> bytes:
    """A 2x2 PNG of one RGB colour."""
    import imageio.v3 as iio

    return iio.imwrite("<bytes>", np.broadcast_to(np.array(rgb, np.uint8), (2, 2, 3)).copy(),
                       extension=".png")


def base_scene(**render) -> dict:
    """A minimal valid scene dict to modify in tests (Mitsuba-style dict scenes)."""
    return {
        "render": {"width": 32, "height": 24, **render},
        "camera": {"position": [0, 0, 5], "look_at": [0, 0, 0]},
        "materials": {"m": {}},
        "lights": [{"type": "point", "position": [0, 0, 5]}],
        "objects": [{"type": "sphere", "center": [0, 0, 0], "radius": 1, "material": "m"}],
    }


def psnr(image: np.ndarray, reference: np.ndarray) -> float:
    """PSNR in dB of the displayed (clamped to [0, 1]) images."""
    mse = np.mean((np.clip(image, 0, 1) - np.clip(reference, 0, 1)) ** 2)
    return float("inf") if mse == 0 else float(10 * np.log10(1.0 / mse))


def fraction_off(image: np.ndarray, reference: np.ndarray, limit: float = 1 / 255) -> float:
    """Fraction of pixels with any channel more than `limit` away."""
    return float(np.mean(np.any(np.abs(image - reference) > limit, axis=-1)))


def read_pfm(path: str | Path) -> np.ndarray:
    """Read a colour PFM file as the writer writes it; ValueError names what
    is wrong with any other."""
    data = Path(path).read_bytes()
    parts = data.split(b"\n", 3)
    if len(parts) < 4 or parts[0] != b"PF":
        raise ValueError(f"{path}: not a colour PFM file (no 'PF' header)")
    try:
        width, height = (int(x) for x in parts[1].split())
        scale = float(parts[2])
    except ValueError:
        raise ValueError(f"{path}: bad PFM header (width, height, scale)") from None
    if width < 1 or height < 1 or scale == 0:
        raise ValueError(f"{path}: bad PFM header: {width}x{height}, scale {scale}")
    if len(parts[3]) < width * height * 12:
        raise ValueError(f"{path}: PFM pixel data too short for {width}x{height}")
    dtype = "<f4" if scale < 0 else ">f4"
    pixels = np.frombuffer(parts[3], dtype=dtype, count=width * height * 3)
    return pixels.reshape(height, width, 3)[::-1].astype(np.float32)
