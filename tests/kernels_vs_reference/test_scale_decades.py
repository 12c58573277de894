"""Scene scale from 1e-4 to 1e6, one decade at a time, in all 8 modes
(precision x fast math x triangle test), against closed forms rather than
the reference:

- No shadow acne: a sphere resting on a plane, beside a two-triangle slab,
  lit from above. Every pixel a margin away from a silhouette or a shadow
  edge equals the spec's formula evaluated analytically in float64: a lit
  pixel that shadows itself would lose its whole direct term.
- No light leaks: a camera inside a closed, emissive sphere (analytic, and
  the shipped icosphere mesh) with every light outside. Every pixel is
  Ke + Ia * ka exactly: the light that reached the inside through the
  sphere itself, or through a crack between faces, would add to it.

Tolerances (absolute, on values up to about 1.3): fp64 1e-9 (the same
formula in the same precision, another order of operations); fp32 1e-5 and
fast math 2e-5 (float32 rounding of the hit point, the normal and, with
shininess 40, the specular power's amplification of them). Acne takes a
lit pixel's whole direct term away: far more than that, but on the terminator.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SCENES, generic_features

from pycl_render import scene_from_dict
from pycl_render.reference.renderer import primary_ray, render_reference

MODES = [(p, f, t) for p in ("fp32", "fp64") for f in (False, True)
         for t in ("watertight", "moller")]
DECADES = [10.0 ** k for k in range(-4, 7)]
TOLERANCE = {("fp64", False): 1e-9, ("fp64", True): 1e-9,
             ("fp32", False): 1e-5, ("fp32", True): 2e-5}

AMBIENT = 0.1
FLOOR = {"diffuse": [0.6, 0.5, 0.4], "specular": [0.2, 0.2, 0.2], "shininess": 8}
BALL = {"diffuse": [0.7, 0.2, 0.2], "specular": [0.5, 0.5, 0.5], "shininess": 40}
SLAB_Y, SLAB_X, SLAB_Z = 0.5, (1.4, 2.6), (-1.5, 0.5)  # a horizontal rectangle
DIRECTIONAL = ([0.0, -1.0, 0.0], 0.8)  # straight down
POINT = ([1.0, 8.0, 2.0], 0.5)  # high above; attenuation [1, 0, 0] is scale-free


def lit_from_above(s: float) -> dict:
    (x0, x1), (z0, z1), y = SLAB_X, SLAB_Z, SLAB_Y
    a, b, c, d = ([x * s, y * s, z * s] for x, z in ((x0, z0), (x1, z0), (x1, z1), (x0, z1)))
    return {
        "render": {"width": 48, "height": 36},
        "camera": {"position": [0.3 * s, 2.5 * s, 6 * s], "look_at": [0.5 * s, 0.6 * s, 0]},
        "ambient": {"intensity": [AMBIENT] * 3},
        "materials": {"floor": FLOOR, "ball": BALL},
        "lights": [{"type": "directional", "direction": DIRECTIONAL[0],
                    "intensity": [DIRECTIONAL[1]] * 3},
                   {"type": "point", "position": [v * s for v in POINT[0]],
                    "intensity": [POINT[1]] * 3}],
        "objects": [{"type": "plane", "point": [0, 0, 0], "normal": [0, 1, 0],
                     "material": "floor"},
                    {"type": "sphere", "center": [0, s, 0], "radius": s, "material": "ball"},
                    {"type": "triangle", "vertices": [a, b, c], "material": "floor"},
                    {"type": "triangle", "vertices": [a, c, d], "material": "floor"}],
    }


def _sphere_t(o, d, s):
    """Nearest t > 0 on the sphere of centre (0, s, 0) and radius s, and how
    far (relative) the ray passes from its silhouette."""
    f = (o - [0, s, 0]) / s
    b = np.einsum("ij,ij->i", f, d)
    disc = b * b - (np.einsum("ij,ij->i", f, f) - 1)
    root = np.sqrt(np.maximum(disc, 0))
    near, far = -b - root, -b + root
    t = np.where(near > 1e-9, near, far) * s
    return np.where((disc > 0) & (far > 1e-9), t, np.inf), np.abs(disc)


def _slab_t(o, d, s):
    """t on the slab's rectangle, and the distance (relative) of the crossing from its edges."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (SLAB_Y * s - o[:, 1]) / d[:, 1]
        x, z = (o[:, 0] + t * d[:, 0]) / s, (o[:, 2] + t * d[:, 2]) / s
    edge = np.minimum.reduce([np.abs(x - SLAB_X[0]), np.abs(x - SLAB_X[1]),
                              np.abs(z - SLAB_Z[0]), np.abs(z - SLAB_Z[1])])
    inside = (x > SLAB_X[0]) & (x < SLAB_X[1]) & (z > SLAB_Z[0]) & (z < SLAB_Z[1])
    return np.where(inside & (t > 0), t, np.inf), np.where(t > 0, edge, np.inf)


def closed_form(s: float) -> tuple[np.ndarray, np.ndarray]:
    """The image of `lit_from_above(s)` by the spec's formula in float64, and
    a mask of the pixels within a margin (1e-6 relative) of a silhouette, a
    slab edge or a shadow edge, which any precision may decide either way."""
    scene = scene_from_dict(lit_from_above(s))
    w, h = scene.render.width, scene.render.height
    o, d = primary_ray(scene, np.arange(w * h), 0)
    o = np.array(o)
    t_sphere, sphere_margin = _sphere_t(o, d, s)
    t_slab, slab_margin = _slab_t(o, d, s)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_plane = np.where(d[:, 1] < 0, -o[:, 1] / d[:, 1], np.inf)
    which = np.argmin(np.stack([t_plane, t_sphere, t_slab]), axis=0)  # 0 plane, 1 ball, 2 slab
    t = np.choose(which, [t_plane, t_sphere, t_slab])
    sky = ~np.isfinite(t)  # rays above the horizon take the background, 0
    t[sky] = 1.0
    p = o + t[:, None] * d
    n = np.where((which == 1)[:, None], (p - [0, s, 0]) / s, [0.0, 1.0, 0.0])
    uncertain = (sphere_margin < 1e-6) | (slab_margin < 1e-6)
    mat = [FLOOR, BALL]
    kd = np.where((which == 1)[:, None], BALL["diffuse"], FLOOR["diffuse"])
    ks = np.where((which == 1)[:, None], BALL["specular"], FLOOR["specular"])
    shininess = np.where(which == 1, mat[1]["shininess"], mat[0]["shininess"])
    color = AMBIENT * kd  # ka = kd by default
    for light in ("directional", "point"):
        if light == "directional":
            to_light = np.broadcast_to(-np.array(DIRECTIONAL[0]), p.shape)
            dist, intensity = np.full(len(p), np.inf), DIRECTIONAL[1]
        else:
            delta = np.array(POINT[0]) * s - p
            dist = np.linalg.norm(delta, axis=1)
            to_light, intensity = delta / dist[:, None], POINT[1]
        ndotl = np.einsum("ij,ij->i", n, to_light)
        # Shadowed by the ball (rays from the floor and the slab) or by the slab.
        ts, margin_s = _sphere_t(p, to_light, s)
        tq, margin_q = _slab_t(p, to_light, s)
        blocked = ((which != 1) & (ts < dist)) | ((which != 2) & (tq < dist))
        uncertain |= (which != 1) & (margin_s < 1e-6) | (which != 2) & (margin_q < 1e-6)
        r = 2 * ndotl[:, None] * n - to_light
        rv = np.einsum("ij,ij->i", r, -d)
        spec = np.where(rv > 0, np.maximum(rv, 0) ** shininess, 0)
        term = intensity * (kd * ndotl[:, None] + ks * spec[:, None])
        color += np.where(((ndotl > 0) & ~blocked)[:, None], term, 0)
    color[sky] = 0.0
    return color.reshape(h, w, 3), uncertain.reshape(h, w)


@pytest.mark.parametrize("precision,fast_math,triangle_test", MODES)
@pytest.mark.parametrize("s", DECADES)
def test_no_shadow_acne_at_any_decade(tree_renderer, s, precision, fast_math, triangle_test):
    scene = scene_from_dict(lit_from_above(s)).with_render(
        precision=precision, fast_math=fast_math, triangle_test=triangle_test)
    image = tree_renderer.render(scene, generic_features(precision, fast_math, triangle_test))
    image = image.image.astype(np.float64)
    expected, uncertain = closed_form(s)
    assert np.isfinite(image).all()
    assert uncertain.mean() < 0.05  # the margins leave most of the image checked
    error = np.abs(image - expected).max(axis=-1)[~uncertain]
    print(f"scale {s:g} {precision} fast_math={fast_math} {triangle_test}: largest error "
          f"{error.max():.2e}")  # -s shows them (docs/performance.md quotes the largest per mode)
    assert error.max() <= TOLERANCE[precision, fast_math], error.max()


def test_the_closed_form_and_the_reference_agree():
    # The closed form is what it says: the reference renders the same image.
    for s in (1e-4, 1.0, 1e6):
        expected, uncertain = closed_form(s)
        reference = render_reference(scene_from_dict(lit_from_above(s)))
        assert np.abs(reference - expected).max(axis=-1)[~uncertain].max() <= 1e-9


EMISSION, KD = [0.2, 0.05, 0.0], [0.8, 0.7, 0.6]
GLOW = [e + AMBIENT * k for e, k in zip(EMISSION, KD, strict=True)]  # Ke + Ia * ka


def closed_sphere(s: float, mesh: bool) -> dict:
    """A camera inside a closed emissive sphere of radius s, every light
    outside: one just beyond the wall, one far, a spot aimed in, the sun."""
    shell = ({"type": "mesh", "file": "meshes/icosphere.obj", "material": "shell",
              "transform": {"scale": s}} if mesh else
             {"type": "sphere", "center": [0, 0, 0], "radius": s, "material": "shell"})
    return {
        "render": {"width": 40, "height": 30},
        "camera": {"position": [0.2 * s, 0.1 * s, 0.3 * s], "look_at": [0, -0.2 * s, -s],
                   "fov": 120},
        "ambient": {"intensity": [AMBIENT] * 3},
        "materials": {"shell": {"diffuse": KD, "specular": [0.5, 0.5, 0.5], "shininess": 10,
                                "emission": EMISSION},
                      "inner": {"diffuse": KD, "emission": EMISSION}},
        "lights": [{"type": "point", "position": [0, 1.001 * s, 0]},
                   {"type": "point", "position": [3 * s, 2 * s, -s]},
                   {"type": "spot", "position": [0, 0, 4 * s], "direction": [0, 0, -1],
                    "cutoff": 40},
                   {"type": "directional", "direction": [0.3, -1, 0.2]}],
        "objects": [shell,
                    {"type": "sphere", "center": [0, -0.5 * s, -0.3 * s], "radius": 0.2 * s,
                     "material": "inner"}],
    }


@pytest.mark.parametrize("precision,fast_math,triangle_test", MODES)
@pytest.mark.parametrize("mesh", [False, True], ids=["sphere", "icosphere"])
@pytest.mark.parametrize("s", DECADES)
def test_no_light_leaks_into_a_closed_sphere(tree_renderer, s, mesh, precision, fast_math,
                                            triangle_test):
    scene = scene_from_dict(closed_sphere(s, mesh), base_dir=SCENES).with_render(
        precision=precision, fast_math=fast_math, triangle_test=triangle_test)
    image = tree_renderer.render(scene, generic_features(precision, fast_math, triangle_test))
    leaked = np.abs(image.image - np.array(GLOW, dtype=np.float32)).max(axis=-1) > 1e-6
    assert not leaked.any(), f"{leaked.sum()} of {leaked.size} pixels lit from outside"


def test_the_reference_lets_no_light_into_a_closed_sphere():
    for s in (1e-4, 1.0, 1e6):
        for mesh in (False, True):
            image = render_reference(scene_from_dict(closed_sphere(s, mesh), base_dir=SCENES))
            np.testing.assert_allclose(image, np.broadcast_to(GLOW, image.shape), atol=1e-12)
