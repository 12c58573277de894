"""Triangle arithmetic shared by scene validation, mesh loading and the
reference, and the one rule for degenerate triangles.

The policy (docs/scene-format.md, "Bad input"): a triangle is degenerate
when it has no area in float64; a single `triangle` object like that is a
scene error, and such faces of a mesh are dropped, with a warning that
counts them.
Nearly degenerate triangles (slivers, needles) are kept and rendered: they
cover next to nothing, every precision renders them finite, and a mesh whose
seams they close leaks less with them than without. Both decisions use
`degenerate_triangles`.
"""

from __future__ import annotations

import math

import numpy as np


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross products of (..., 3) arrays (np.cross, without its overhead)."""
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
                     a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], axis=-1)


def length2(v: np.ndarray) -> np.ndarray:
    """Squared lengths of (..., 3) vectors."""
    return np.einsum("...k,...k->...", v, v)


def edges_and_normals(corners: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(e1, e2, e1 x e2) of triangles (..., 3, 3): the edges from corner 0
    and the unnormalised normal (twice the area along the unit normal)."""
    e1 = corners[..., 1, :] - corners[..., 0, :]
    e2 = corners[..., 2, :] - corners[..., 0, :]
    return e1, e2, cross(e1, e2)


def _unit_scaled(*vectors: np.ndarray) -> tuple[np.ndarray, ...]:
    """The (..., 3) vectors times the power of two that brings the largest
    component of each row (over all of them) into [0.5, 1): exact, so that
    products neither under- nor overflow and zeros stay zeros."""
    big = np.max([np.abs(v).max(axis=-1) for v in vectors], axis=0)
    _, exponent = np.frexp(big)
    return tuple(np.ldexp(v, -exponent[..., None]) for v in vectors)


def degenerate_triangles(corners: np.ndarray) -> np.ndarray:
    """Whether each triangle of (..., 3, 3) corners has no area in float64."""
    corners = np.asarray(corners, dtype=np.float64)
    return is_degenerate(corners[..., 1, :] - corners[..., 0, :],
                         corners[..., 2, :] - corners[..., 0, :])


# Edges whose largest component lies in this range multiply without
# overflow, and their cross product is zero exactly when the scaled one is
# (scaling by a power of two is exact); only the rest, and apparent zeros,
# are decided scaled: a mesh of normal triangles costs one pass.
_PLAIN = (1e-100, 1e100)


def _plain(e1: np.ndarray, e2: np.ndarray) -> np.ndarray:
    lo, hi = _PLAIN[0] ** 2, _PLAIN[1] ** 2
    l1, l2 = length2(e1), length2(e2)
    return (l1 > lo) & (l1 < hi) & (l2 > lo) & (l2 < hi)


def is_degenerate(e1: np.ndarray, e2: np.ndarray, normal: np.ndarray | None = None
                  ) -> np.ndarray:
    """Whether e1 x e2 (`normal`, when the caller has it) is exactly zero (a
    zero-length edge included), with the edges scaled exactly to unit size
    first, so that a triangle of any size is judged by its shape alone.
    Infinite or NaN corners are refused before this is asked."""
    shape = e1.shape[:-1]
    e1, e2 = np.reshape(e1, (-1, 3)), np.reshape(e2, (-1, 3))
    with np.errstate(over="ignore", invalid="ignore", under="ignore"):
        normal = cross(e1, e2) if normal is None else np.reshape(normal, (-1, 3))
        out = length2(normal) == 0  # or so small that its square underflowed
        again = out | ~_plain(e1, e2)
        if np.any(again):
            a, b = _unit_scaled(e1[again], e2[again])
            out[again] = ~np.any(cross(a, b) != 0, axis=-1)
    return out.reshape(shape)


def unit_normals(e1: np.ndarray, e2: np.ndarray, normal: np.ndarray | None = None
                 ) -> np.ndarray:
    """normalize(e1 x e2) (`normal`, when the caller has it) of
    non-degenerate triangles, at any scale and for slivers whose cross
    product under- or overflows unscaled."""
    shape = e1.shape
    e1, e2 = np.reshape(e1, (-1, 3)), np.reshape(e2, (-1, 3))
    with np.errstate(over="ignore", invalid="ignore", under="ignore", divide="ignore"):
        n = cross(e1, e2) if normal is None else np.reshape(normal, (-1, 3))
        l2 = length2(n)
        out = n / np.sqrt(l2)[:, None]
    again = ~((l2 > 1e-280) & (l2 < 1e280))  # squares under- or overflowed, or nearly
    if np.any(again):
        (m,) = _unit_scaled(cross(*_unit_scaled(e1[again], e2[again])))
        out[again] = m / np.sqrt(length2(m))[:, None]
    return out.reshape(shape)


def unit_vectors(v) -> np.ndarray:
    """normalize(v) of (..., 3) vectors of any finite size, scaled exactly to
    unit size first: a 1e-300 vector (whose squared length underflows) gives
    its direction, not zero or NaN. Zero vectors stay zero."""
    v = np.asarray(v, dtype=np.float64)
    (scaled,) = _unit_scaled(v)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = scaled / np.sqrt(length2(scaled))[..., None]
    return np.where(np.isfinite(out), out, 0.0)


def transform_matrix(transform) -> np.ndarray:
    """The 4x4 float64 world-from-object matrix of a model.Transform (scale,
    then rotate, then translate) or a model.MatrixTransform."""
    if hasattr(transform, "rows"):
        m = np.eye(4)
        m[:3] = np.array(transform.rows, np.float64)
        return m
    rx, ry, rz = (math.radians(a) for a in transform.rotate)
    cx, sx, cy, sy, cz, sz = (math.cos(rx), math.sin(rx), math.cos(ry), math.sin(ry),
                              math.cos(rz), math.sin(rz))
    rot_x = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    rot_y = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rot_z = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    m = np.eye(4)
    m[:3, :3] = rot_z @ rot_y @ rot_x @ np.diag(transform.scale)
    m[:3, 3] = transform.translate
    return m
