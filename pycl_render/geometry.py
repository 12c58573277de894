"""Triangle arithmetic shared by scene validation and mesh loading, and the
one rule for degenerate triangles.

The policy (scene-format.md's README summary): a single `triangle` object that
is degenerate is a scene error; degenerate faces of a mesh are dropped, with a
warning that counts them. Both use `degenerate_triangles`.
"""

from __future__ import annotations

import numpy as np

# A triangle whose two edges from corner 0 are this close to parallel
# (|e1 x e2| <= DEGENERATE_SINE |e1| |e2|) has no usable normal in any
# precision; a zero-length edge is degenerate too.
DEGENERATE_SINE = 1e-12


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


def degenerate_triangles(corners: np.ndarray) -> np.ndarray:
    """Whether each triangle of (..., 3, 3) corners is degenerate (see DEGENERATE_SINE)."""
    with np.errstate(over="ignore", invalid="ignore"):  # huge edges: decided scaled
        return is_degenerate(*edges_and_normals(np.asarray(corners, dtype=np.float64)))


def is_degenerate(e1: np.ndarray, e2: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """`degenerate_triangles` from the triangles' `edges_and_normals`."""
    shape = e1.shape[:-1]
    e1, e2, normal = (np.reshape(v, (-1, 3)) for v in (e1, e2, normal))
    with np.errstate(over="ignore", under="ignore", invalid="ignore"):
        l1, l2 = length2(e1), length2(e2)
        out = length2(normal) <= DEGENERATE_SINE ** 2 * l1 * l2
    # Squares of tiny or huge edges under- or overflow: decide those triangles
    # again with their edges scaled to about unit length (zero edges stay zero).
    extreme = ~((l1 > 1e-140) & (l1 < 1e140) & (l2 > 1e-140) & (l2 < 1e140))
    if np.any(extreme):
        a, b = e1[extreme], e2[extreme]
        size = np.maximum(np.abs(a).max(axis=-1), np.abs(b).max(axis=-1))[..., None]
        size = np.where(size > 0, size, 1.0)
        a, b = a / size, b / size
        out[extreme] = length2(cross(a, b)) <= DEGENERATE_SINE ** 2 * length2(a) * length2(b)
    return out.reshape(shape)
