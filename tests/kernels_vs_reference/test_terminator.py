"""Smooth shading without artefacts, measured as the
issue measures it: an 80-face icosphere, smooth, 400x400, lit from the
side.

- The shadow terminator (Hanika's offset, shade.cl pr_smooth_point): per
  image row, the terminator with shadows lies within a mean of 0.5 px of
  the terminator without (5.2 px before the offset).
- The normal flip (the geometric normal decides the side): no lit pixel
  beyond the terminator along the dark side's silhouette (60 in the middle
  140 rows before).

`python -m pytest tests/kernels_vs_reference/test_terminator.py -s` prints the figures."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SCENES, requires_device

from pycl_render import scene_from_dict
from pycl_render.reference.renderer import render_reference

AMBIENT = 0.05  # Ia * ka of an unlit pixel: the lit ones are brighter


def sphere_scene(shadows: bool, size: int = 400, light=(-1.0, -0.05, 0.0), **render):
    return scene_from_dict({
        "render": {"width": size, "height": size, "shadows": shadows, **render},
        "camera": {"position": [0, 0, 4.2], "look_at": [0, 0, 0], "fov": 30},
        "ambient": {"intensity": [AMBIENT, AMBIENT, AMBIENT]},
        "materials": {"m": {"diffuse": [0.8, 0.8, 0.8], "ambient": [1, 1, 1]}},
        "lights": [{"type": "directional", "direction": list(light)}],
        "objects": [{"type": "mesh", "file": str(SCENES / "meshes" / "icosphere.obj"),
                     "smooth": True, "material": "m",
                     "transform": {"translate": [0, -0.8, 0]}}]}, source="terminator.json")


def lit_mask(image):
    return image[..., 0] > AMBIENT + 1e-6


def covered_rows(image):
    """Rows the sphere covers (anything brighter than the black background)."""
    return np.flatnonzero((image[..., 0] > 0).any(axis=1))


def terminators(image):
    """Per covered row, how many pixels from the lit (right) edge the lit
    span reaches: the terminator's position."""
    lit = lit_mask(image)
    out = []
    for y in covered_rows(image):
        row = lit[y][::-1]  # from the light's side
        first = np.argmax(row) if row.any() else len(row)
        span = np.argmin(row[first:]) if not row[first:].all() else len(row) - first
        out.append(first + span)
    return np.array(out)


def stray_lit(image, rows: int = 140):
    """Lit pixels beyond the terminator (past the first unlit pixel after the
    lit span) in the middle `rows` rows."""
    lit = lit_mask(image)
    middle = len(image) // 2
    count = 0
    for y in range(middle - rows // 2, middle + rows // 2):
        row = lit[y][::-1]
        if not row.any():
            continue
        first = np.argmax(row)
        dark = np.flatnonzero(~row[first:])
        if len(dark):
            count += int(row[first + dark[0]:].sum())
    return count


# Lights from the side, at several elevations. Before the offset and the
# flip rule, the reference gave 1.6, 12.9, 31.6 and 15.0 px, and 151, 83,
# 150 and 0 stray pixels.
LIGHTS = [(-1, -0.05, 0), (-1, -0.4, -0.3), (-1, 0.3, 0.5), (-0.7, -0.7, 0.2)]


@pytest.fixture(scope="module")
def reference_images():
    return {shadows: render_reference(sphere_scene(shadows)) for shadows in (True, False)}


@pytest.mark.parametrize("light", LIGHTS)
def test_the_reference_terminator_with_shadows_is_the_smooth_one(light):
    with_shadows, without = (render_reference(sphere_scene(s, light=light)) for s in (True, False))
    gap = float(np.mean(np.abs(terminators(with_shadows) - terminators(without))))
    strays = stray_lit(without)
    print(f"\nreference, light {light}: terminators with and without shadows apart by "
          f"{gap:.3f} px per row ({len(covered_rows(without))} rows); {strays} lit pixels "
          "beyond the terminator in the middle 140 rows")
    assert gap <= 0.5 and strays == 0


@requires_device
@pytest.mark.parametrize("precision", ["fp32", "fp64"])
def test_the_kernels_terminator_matches(first_renderer, reference_images, precision):
    images = {s: first_renderer.render(sphere_scene(s, precision=precision)).image
              for s in (True, False)}
    gap = float(np.mean(np.abs(terminators(images[True]) - terminators(images[False]))))
    strays = stray_lit(images[False])
    print(f"\n{precision} kernels: terminators apart by {gap:.3f} px per row; {strays} stray "
          "lit pixels")
    assert gap <= 0.5 and strays == 0
    for shadows in (True, False):
        off = np.abs(images[shadows] - reference_images[shadows]).max(axis=-1) > 1e-3
        assert off.mean() < 0.001  # the same image as the reference, bar rounding at edges
