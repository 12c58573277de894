"""The reference's texture lookups through a map, and its normal and bump
maps (kernels/texture.cl and shade.cl's pr_normal_mapped, pr_bump_mapped,
in float64; docs/scene-format.md, "Normal and bump maps")."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import constants
from ..geometry import unit_vectors
from ..meshes.textures import sample_gradient, sample_map
from ..scene.arrays import scene_tangents
from ..scene.model import CHANNELS, Scene


def map_value(scene: Scene, texture_map, uv: np.ndarray, colour: bool) -> np.ndarray:
    """A map at texture coordinates uv (N, 2), through its transform: (N, 4)
    texels for a colour map, (N,) its channel's value for a scalar one."""
    texel = sample_map(scene.textures[texture_map.texture], _moved(texture_map, uv),
                       colour=colour)
    return texel if colour else _channel(texel, texture_map.channel)


def map_texels(scene: Scene, texture_map, uv: np.ndarray) -> np.ndarray:
    """(N, 4) a data map's texels (byte / 255, as a normal map's) at uv
    (N, 2), through its transform."""
    return sample_map(scene.textures[texture_map.texture], _moved(texture_map, uv), colour=False)


def map_gradient(scene: Scene, texture_map, uv: np.ndarray) -> np.ndarray:
    """(N, 2) a scalar map's derivatives along the face's u and v at uv
    (N, 2): the bilinear blend's, through the transform's matrix."""
    du, dv = sample_gradient(scene.textures[texture_map.texture], _moved(texture_map, uv))
    gu, gv = _channel(du, texture_map.channel), _channel(dv, texture_map.channel)
    a, b, _, d, e, _ = texture_map.transform
    return np.stack([gu * a + gv * d, gu * b + gv * e], axis=1)


def _moved(texture_map, uv: np.ndarray) -> np.ndarray:
    a, b, c, d, e, f = texture_map.transform
    return np.stack([a * uv[:, 0] + b * uv[:, 1] + c, d * uv[:, 0] + e * uv[:, 1] + f], axis=1)


def _channel(texel: np.ndarray, channel: str) -> np.ndarray:
    index = CHANNELS[channel]
    return texel[:, index] if index < 4 else \
        0.2126 * texel[:, 0] + 0.7152 * texel[:, 1] + 0.0722 * texel[:, 2]


def corner_uv(texture_map, texcoords: np.ndarray, texcoords1: np.ndarray | None,
              coords: np.ndarray) -> np.ndarray:
    """(N, 3, 2) the corners' coordinates of the set `texture_map` reads, of
    the packed faces `coords` (zeros for TEXCOORD_1 where no mesh has it)."""
    if not texture_map.uv_set:
        return texcoords[coords]
    return texcoords1[coords] if texcoords1 is not None else np.zeros((len(coords), 3, 2))


def blended_uv(texture_map, texcoords, texcoords1, coords, w, u, v) -> np.ndarray:
    """(N, 2) the map's texture coordinates at weights w, u, v (N,)."""
    c = corner_uv(texture_map, texcoords, texcoords1, coords)
    return w[:, None] * c[:, 0] + u[:, None] * c[:, 1] + v[:, None] * c[:, 2]


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("...k,...k->...", a, b)


@dataclass
class ShadingMaps:
    """The normal and bump maps of a scene's triangles: what changes their
    shading normal N (before it turns to the viewer's side)."""

    scene: Scene
    material: np.ndarray   # (T,) each triangle's
    tex_index: np.ndarray  # (T,) into the texture coordinates, -1 without
    texcoords: np.ndarray  # (K, 3, 2)
    texcoords1: np.ndarray | None
    tangents: np.ndarray | None  # (K, 3, 4), None: no normal map

    @classmethod
    def of(cls, scene: Scene, material, tex_index, texcoords, texcoords1
           ) -> ShadingMaps | None:
        if not any(m.map("normal") or m.map("bump") for m in scene.materials):
            return None
        return cls(scene, np.asarray(material), tex_index, texcoords, texcoords1,
                   scene_tangents(scene))

    def apply(self, n: np.ndarray, n0: np.ndarray, tri: np.ndarray, corners: np.ndarray,
              w: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """N (M, 3, unit) of hits on triangles `tri` (M,) with corners
        (M, 3, 3) at weights w, u, v (M,) through their materials' maps;
        n0 (M, 3) the normal maps' frame's normal (the vertex normals'
        blend, not normalised, or Ng)."""
        n = n.copy()
        coords = self.tex_index[tri]
        for k in np.unique(self.material[tri]):
            material = self.scene.materials[k]
            normal, bump = material.map("normal"), material.map("bump")
            rows = np.flatnonzero((self.material[tri] == k) & (coords >= 0))
            if not len(rows) or (normal is None and bump is None):
                continue
            if normal is not None and self.tangents is not None:
                n[rows] = self._normal_mapped(normal, coords[rows], n[rows], n0[rows], w[rows],
                                              u[rows], v[rows])
            if bump is not None:
                n[rows] = self._bump_mapped(bump, coords[rows], n[rows], corners[rows],
                                            w[rows], u[rows], v[rows])
        return n

    def _normal_mapped(self, texture_map, coords, n, n0, w, u, v) -> np.ndarray:
        tf = self.tangents[coords]
        t = w[:, None] * tf[:, 0, :3] + u[:, None] * tf[:, 1, :3] + v[:, None] * tf[:, 2, :3]
        sign = np.where(w * tf[:, 0, 3] + u * tf[:, 1, 3] + v * tf[:, 2, 3] < 0, -1.0, 1.0)
        uv = blended_uv(texture_map, self.texcoords, self.texcoords1, coords, w, u, v)
        texel = map_texels(self.scene, texture_map, uv)
        s = texture_map.scale
        b = sign[:, None] * np.cross(n0, t)
        mapped = (((2 * texel[:, 0] - 1) * s)[:, None] * t +
                  ((2 * texel[:, 1] - 1) * s)[:, None] * b + (2 * texel[:, 2] - 1)[:, None] * n0)
        length2 = _dot(mapped, mapped)
        ok = (_dot(t, t) > constants.MIN_LENGTH2) & (length2 > constants.MIN_LENGTH2)
        return np.where(ok[:, None], mapped / np.sqrt(np.where(ok, length2, 1.0))[:, None], n)

    def _bump_mapped(self, texture_map, coords, n, corners, w, u, v) -> np.ndarray:
        c = corner_uv(texture_map, self.texcoords, self.texcoords1, coords)
        d1, d2 = c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]
        det = d1[:, 0] * d2[:, 1] - d2[:, 0] * d1[:, 1]
        e1, e2 = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
        dpdu = d2[:, 1, None] * e1 - d1[:, 1, None] * e2  # times det, as the kernels
        dpdv = d1[:, 0, None] * e2 - d2[:, 0, None] * e1
        uv = blended_uv(texture_map, self.texcoords, self.texcoords1, coords, w, u, v)
        grad = map_gradient(self.scene, texture_map, uv) * (texture_map.scale * det)[:, None]
        du = dpdu + (grad[:, 0] - _dot(n, dpdu))[:, None] * n
        dv = dpdv + (grad[:, 1] - _dot(n, dpdv))[:, None] * n
        bumped = unit_vectors(np.cross(du, dv))
        ok = (det != 0) & (_dot(bumped, bumped) > 0.5)
        bumped = np.where((_dot(bumped, n) < 0)[:, None], -bumped, bumped)
        return np.where(ok[:, None], bumped, n)
