"""Shared fixtures: one OpenCL renderer per session, scene helpers, image metrics."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parent.parent
SCENES = REPO / "scenes"


def _device_health() -> dict:
    """Every device's spec and its probe's Health (device_probe.py)."""
    from pycl_render.usable import usable_specs

    return usable_specs()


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


@pytest.fixture(scope="session", params=ALL_DEVICES or ["none"])
def renderer(request):
    """A renderer on each OpenCL device present (two PoCL builds and Intel's
    runtime in CI: three implementations of the same kernels, one
    portability check); a device that cannot render is skipped, saying why."""
    if not DEVICES:
        pytest.skip(NO_DEVICE)
    if not HEALTH[request.param].usable:
        pytest.skip(f"device {request.param} cannot render: {HEALTH[request.param].reason}")
    from pycl_render.render import Renderer

    return Renderer(request.param)


@pytest.fixture(scope="session")
def first_renderer(request):
    """A renderer on the first usable device only: for the big matrices of
    modes (every precision, math mode and triangle test), whose portability
    the per-device tests already check, kept to one device's builds."""
    if not DEVICES:
        pytest.skip(NO_DEVICE)
    from pycl_render.render import Renderer

    return Renderer(DEVICES[0])


def generic_features(precision: str, fast_math: bool, triangle_test: str = "watertight"):
    """Every feature compiled in (the same image as a scene's own build), so
    that tests over many scenes share one build per mode."""
    from pycl_render.features import Features

    return Features(precision=precision, fast_math=fast_math, triangle_test=triangle_test)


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
