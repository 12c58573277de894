"""Tangent frames for normal maps (docs/scene-format.md, "Normal and bump
maps"), where a file gives none (glTF's TANGENT is used as it is).

MikkTSpace (Mikkelsen, "Simulation of Wrinkled Surfaces Revisited", 2008;
the glTF specification's reference method, and what bakers use) without
its special cases: each face's dP/du, unit; at each corner projected onto
the plane of the corner's normal, unit again, and weighted by the face's
angle there (measured in that plane); summed over the corners that share
a position, a normal, texture coordinates and the face's orientation in
texture space (the sign of its uv area), and made unit. The bitangent's
sign is the face's orientation: B = sign (N x T) points along dP/dv, the
image's up in this renderer's v-up convention (glTF's "+Y is up").

A face whose texture coordinates have no area adds nothing; its corners
take what the corners they share a vertex with have (either orientation).
A corner left with nothing has a zero tangent: its face's normal map is
not applied there (the interpolated normal is), which the scene counts
in a warning.
"""

from __future__ import annotations

import numpy as np

from ..geometry import unit_normals, unit_vectors


def mesh_tangents(corners: np.ndarray, normals: np.ndarray | None, uv: np.ndarray
                  ) -> np.ndarray:
    """(T, 3, 4) unit tangents (xyz) and signs (w, +-1) of faces `corners`
    (T, 3, 3) with unit vertex normals `normals` (T, 3, 3; None: flat, each
    face's own) at texture coordinates `uv` (T, 3, 2, the file's: shared
    corners must be equal to be shared); a corner without a frame is all
    zeros."""
    count = len(corners)
    e1, e2 = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
    if normals is None:
        normals = np.repeat(unit_normals(e1, e2, np.cross(e1, e2))[:, None], 3, axis=1)
    t1, t2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
    area = t1[:, 0] * t2[:, 1] - t1[:, 1] * t2[:, 0]
    along_u = t2[:, 1, None] * e1 - t1[:, 1, None] * e2  # dP/du times the area
    face_t = unit_vectors(np.sign(area)[:, None] * along_u)     # zero where the area is
    orient = area > 0
    sums = np.zeros((count, 3, 3))
    for k in range(3):
        n = normals[:, k]
        projected = unit_vectors(face_t - np.einsum("ij,ij->i", n, face_t)[:, None] * n)
        a = corners[:, (k + 1) % 3] - corners[:, k]
        b = corners[:, (k + 2) % 3] - corners[:, k]
        a = unit_vectors(a - np.einsum("ij,ij->i", n, a)[:, None] * n)
        b = unit_vectors(b - np.einsum("ij,ij->i", n, b)[:, None] * n)
        angle = np.arccos(np.clip(np.einsum("ij,ij->i", a, b), -1.0, 1.0))
        sums[:, k] = angle[:, None] * projected
    flat_corners = np.concatenate([corners, normals, uv], axis=2).reshape(-1, 8)
    vertex = _keys(flat_corners)
    by_orientation = _keys(np.concatenate([vertex[:, None], np.repeat(orient, 3)[:, None]],
                                          axis=1).astype(np.float64))
    summed = _sum_by(by_orientation, sums.reshape(-1, 3))
    # faces without uv area take either orientation's frame of their vertices
    degenerate = np.repeat(area == 0, 3)
    if degenerate.any():
        shared = _sum_by(vertex, sums.reshape(-1, 3))
        summed[degenerate] = shared[degenerate]
    tangent = unit_vectors(summed)
    sign = np.where(np.repeat(orient | (area == 0), 3), 1.0, -1.0)
    sign = np.where((tangent != 0).any(axis=1), sign, 0.0)
    return np.concatenate([tangent, sign[:, None]], axis=1).reshape(count, 3, 4)


def face_frames(corners: np.ndarray, normals: np.ndarray | None, uv: np.ndarray,
                given: np.ndarray | None, normal_faces: np.ndarray, bump_faces: np.ndarray,
                transforms: np.ndarray) -> tuple[np.ndarray | None, int]:
    """(T, 3, 4) the tangent frames of the faces `normal_faces` (T,) bool
    (zeros elsewhere): the file's where `given` (T, 3, 4, world space) has
    one at each of a face's corners, else mesh_tangents' over those faces
    (they alone share corners) at their normal maps' coordinates, `uv`
    moved by `transforms` (T, 6: model.TextureMap's; the map's x runs
    along the moved u); None when no face has a normal map. And how many
    faces with a normal map (without a frame at some corner) or a bump
    map (texture coordinates of no area) keep their interpolated normal."""
    t1, t2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
    flat_uv = t1[:, 0] * t2[:, 1] - t1[:, 1] * t2[:, 0] == 0
    unmapped = bump_faces & flat_uv
    if not normal_faces.any():
        return None, int(np.count_nonzero(unmapped))
    a, b, c, d, e, f = (transforms[:, k, None] for k in range(6))
    uv = np.stack([a * uv[..., 0] + b * uv[..., 1] + c, d * uv[..., 0] + e * uv[..., 1] + f],
                  axis=-1)
    out = np.zeros((len(corners), 3, 4))
    faces = np.flatnonzero(normal_faces)
    if given is not None:
        has = (given[faces, :, 3] != 0).all(axis=1)
        out[faces[has]] = given[faces[has]]
        faces = faces[~has]
    if len(faces):
        out[faces] = mesh_tangents(corners[faces], None if normals is None else normals[faces],
                                   uv[faces])
    unmapped |= normal_faces & (out[..., 3] == 0).any(axis=1)
    return out, int(np.count_nonzero(unmapped))


def world_tangents(tangents: np.ndarray, linear: np.ndarray) -> np.ndarray:
    """A file's tangents (..., 4) under the linear map `linear` (3, 3):
    directions, so T' = M T (unit again), and the sign times that of M's
    determinant (a mirror turns the bitangent that N' x T' gives)."""
    moved = unit_vectors(tangents[..., :3] @ linear.T)
    sign = tangents[..., 3] * np.sign(np.linalg.det(linear))
    sign = np.where((moved != 0).any(axis=-1), np.where(sign < 0, -1.0, 1.0), 0.0)
    return np.concatenate([moved, sign[..., None]], axis=-1)


def _keys(rows: np.ndarray) -> np.ndarray:
    """(N,) an index per distinct row of float64 `rows` (N, k), by their bits."""
    rows = np.ascontiguousarray(rows, np.float64) + 0.0  # -0.0 and 0.0 alike
    view = rows.view(np.dtype((np.void, rows.dtype.itemsize * rows.shape[1]))).ravel()
    _, index = np.unique(view, return_inverse=True)
    return index.ravel()


def _sum_by(keys: np.ndarray, values: np.ndarray) -> np.ndarray:
    """(N, 3) per row, the sum of `values` over the rows of its key."""
    size = int(keys.max()) + 1 if len(keys) else 0
    total = np.stack([np.bincount(keys, weights=values[:, c], minlength=size)
                      for c in range(values.shape[1])], axis=1)
    return total[keys]
