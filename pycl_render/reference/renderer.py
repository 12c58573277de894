"""The NumPy float64 reference renderer of the same contract.

It mirrors the kernels step by step and by name, vectorised over rays
instead of one work-item per ray:

    kernels/camera.cl     primary_ray
    kernels/intersect.cl  intersect_sphere, intersect_plane, intersect_triangle,
                          nearest_hit, any_hit
    kernels/shade.cl      surface_at, offset_origin, specular, shade_hit
                          (its normal and bump maps, and texture.cl: maps.py)
    kernels/passes.cl     pass_values, PassSums

Used to test the kernels, and by `pycl-render render --reference`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from .. import constants
from ..geometry import unit_normals, unit_vectors
from ..kernel.memory import estimate
from ..output.result import RenderResult
from ..scene.arrays import (
    camera_basis,
    scene_colours,
    scene_texcoords,
    scene_triangles,
    second_texcoords,
)
from ..scene.model import COLOUR_SLOTS, Mesh, Plane, Scene, Sphere, Triangle
from ..scene.passes import FLOAT_PASSES, ID_PASSES, MISS_VALUES, PASS_DTYPES
from .grid import TriangleGrid
from .maps import ShadingMaps, blended_uv, map_value

RAYS_PER_CHUNK = 1 << 16
# From this many triangles on, they are found through a grid (grid.py)
# rather than tested against every ray: the same hits, exactly.
GRID_MIN_TRIANGLES = 16
FAR = constants.FAR["fp64"]
OFFSET_ULPS = constants.OFFSET_ULPS
OFFSET_NEAR_ORIGIN = constants.OFFSET_NEAR_ORIGIN["fp64"]
NEAR_ORIGIN_ZONE = constants.NEAR_ORIGIN_ZONE


@dataclass
class Geometry:
    """The scene's primitives as float64 arrays, numbered like the kernels':
    spheres, then planes, then triangles."""

    centers: np.ndarray      # (S, 3)
    radii: np.ndarray        # (S,)
    points: np.ndarray       # (P, 3)
    normals: np.ndarray      # (P, 3) unit
    corners: np.ndarray      # (T, 3, 3)
    tri_normals: np.ndarray  # (T, 3) unit geometric
    smooth_index: np.ndarray  # (T,) into vertex_normals, -1 flat
    vertex_normals: np.ndarray  # (V, 3, 3)
    material: np.ndarray     # (S + P + T,)
    moller: bool
    grid: TriangleGrid | None = None  # over the triangles, when there are many
    tex_index: np.ndarray | None = None  # (T,) into texcoords, -1 untextured
    texcoords: np.ndarray | None = None  # (K, 3, 2) corner texture coordinates
    colours: np.ndarray | None = None    # (T, 3, 4) corner vertex colours, None: none
    texcoords1: np.ndarray | None = None  # (K, 3, 2) the second set, as texcoords; None: none
    alpha: AlphaTest | None = None       # the cutouts' test, None: no triangle has one
    shading_maps: ShadingMaps | None = None  # normal and bump maps, None: no material has one

    @property
    def n_spheres(self) -> int:
        return len(self.radii)

    @property
    def n_planes(self) -> int:
        return len(self.points)


@dataclass
class AlphaTest:
    """Which triangle hits are cut out (texture.cl's pr_cut_out, in float64):
    the material's alpha factor, times its alpha map's value at the hit's
    texture coordinates and the vertex colours' alpha, below its cutoff."""

    scene: Scene
    material: np.ndarray   # (T,) each triangle's
    cutoff: np.ndarray     # (T,) 0 where it cuts nothing
    tex_index: np.ndarray  # (T,) into texcoords, -1 without
    texcoords: np.ndarray
    colours: np.ndarray | None
    texcoords1: np.ndarray | None

    @classmethod
    def of(cls, scene: Scene, material, tex_index, texcoords, texcoords1) -> AlphaTest | None:
        cutoff = np.array([m.alpha_cutoff for m in scene.materials] + [0.0])[material]
        if not (cutoff > 0).any():
            return None
        return cls(scene, np.asarray(material), cutoff, tex_index, texcoords,
                   scene_colours(scene), texcoords1)

    def cut(self, tri: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """(N,) whether the hits on triangles `tri` at (u, v) are cut out."""
        out = np.zeros(len(tri), bool)
        rows = np.flatnonzero(self.cutoff[tri] > 0)
        if not len(rows):
            return out
        t, uu, vv = tri[rows], u[rows], v[rows]
        w = 1 - uu - vv
        mats = self.scene.materials
        alpha = np.array([m.alpha for m in mats])[self.material[t]]
        if self.colours is not None:
            c = self.colours[t, :, 3]
            alpha = alpha * (w * c[:, 0] + uu * c[:, 1] + vv * c[:, 2])
        coords = self.tex_index[t]
        for k in np.unique(self.material[t]):
            alpha_map = mats[k].map("alpha")
            sel = np.flatnonzero((self.material[t] == k) & (coords >= 0))
            if alpha_map is None or not len(sel):
                continue
            uv = blended_uv(alpha_map, self.texcoords, self.texcoords1, coords[sel], w[sel],
                            uu[sel], vv[sel])
            alpha[sel] *= map_value(self.scene, alpha_map, uv, colour=False)
        out[rows] = alpha < self.cutoff[t]
        return out


def geometry_of(scene: Scene, grid: bool = True) -> Geometry:
    """The scene's Geometry; grid=False leaves out the triangle grid (for
    shading given hits, which needs no ray search)."""
    spheres = [o for o in scene.objects if isinstance(o, Sphere)]
    planes = [o for o in scene.objects if isinstance(o, Plane)]
    corners, tri_material, smooth_index, vertex_normals = scene_triangles(scene)
    tex_index, texcoords = scene_texcoords(scene)
    texcoords1 = second_texcoords(scene)
    tri_normals = unit_normals(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    plane_normals = np.array([p.normal for p in planes], dtype=np.float64).reshape(-1, 3)
    if len(planes):
        plane_normals = unit_vectors(plane_normals)  # scaled first: a 1e-300 normal too
    material = np.concatenate([[s.material for s in spheres], [p.material for p in planes],
                               tri_material]).astype(np.int64)
    return Geometry(
        centers=np.array([s.center for s in spheres], dtype=np.float64).reshape(-1, 3),
        radii=np.array([s.radius for s in spheres], dtype=np.float64),
        points=np.array([p.point for p in planes], dtype=np.float64).reshape(-1, 3),
        normals=plane_normals, corners=corners, tri_normals=tri_normals,
        smooth_index=smooth_index, vertex_normals=vertex_normals, material=material,
        moller=scene.render.triangle_test == "moller",
        grid=TriangleGrid(corners) if grid and len(corners) >= GRID_MIN_TRIANGLES else None,
        tex_index=tex_index, texcoords=texcoords, colours=scene_colours(scene),
        texcoords1=texcoords1,
        alpha=AlphaTest.of(scene, tri_material, tex_index, texcoords, texcoords1),
        shading_maps=ShadingMaps.of(scene, tri_material, tex_index, texcoords, texcoords1))


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("...k,...k->...", a, b)


def _normalize(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


# --------------------------------------------------------------------------
# camera.cl


def primary_ray(scene: Scene, pixels: np.ndarray, sample: int) -> tuple[np.ndarray, np.ndarray]:
    """Origins and unit directions (N, 3) of sample `sample` of `pixels` (flat indices)."""
    eye, forward, right, up = camera_basis(scene)
    k = scene.render.samples_per_axis
    si, sj = sample % k, sample // k
    px, py = pixels % scene.render.width, pixels // scene.render.width
    u = (px + (si + 0.5) / k) / scene.render.width
    v = (py + (sj + 0.5) / k) / scene.render.height
    toward = forward + (2 * u - 1)[:, None] * right + (1 - 2 * v)[:, None] * up
    return np.broadcast_to(eye, toward.shape), _normalize(toward)


# --------------------------------------------------------------------------
# intersect.cl: each test returns t in (0, tmax), or -1 for a miss


def intersect_sphere(center, radius, o, d, tmax):
    f = o - center
    r2 = radius * radius
    b = -_dot(f, d)
    perp = f + b[:, None] * d
    disc = r2 - _dot(perp, perp)
    ok = disc >= 0
    q = b + np.copysign(np.sqrt(np.where(ok, disc, 0.0)), b)
    ok &= q != 0
    q = np.where(ok, q, 1.0)
    t_far = q
    t_near = (_dot(f, f) - r2) / q
    t0, t1 = np.minimum(t_near, t_far), np.maximum(t_near, t_far)
    t = np.where(t0 > 0, t0, t1)
    return np.where(ok & (t > 0) & (t < tmax), t, -1.0)


def intersect_plane(point, normal, o, d, tmax):
    denom = d @ normal
    ok = denom != 0
    t = _dot(point - o, normal) / np.where(ok, denom, 1.0)
    return np.where(ok & (t > 0) & (t < tmax), t, -1.0)


def triangle_setup(d: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows of the watertight ray-space shear (Woop et al. 2013), per ray."""
    ad = np.abs(d)
    kz = np.where(ad[:, 0] > ad[:, 1], np.where(ad[:, 0] > ad[:, 2], 0, 2),
                  np.where(ad[:, 1] > ad[:, 2], 1, 2))
    kx = (kz + 1) % 3
    ky = (kx + 1) % 3
    rows = np.arange(len(d))
    dz = d[rows, kz]
    kx, ky = np.where(dz < 0, ky, kx), np.where(dz < 0, kx, ky)
    eye = np.eye(3)
    sz = 1.0 / dz
    shear_x = eye[kx] - (d[rows, kx] * sz)[:, None] * eye[kz]
    shear_y = eye[ky] - (d[rows, ky] * sz)[:, None] * eye[kz]
    shear_z = sz[:, None] * eye[kz]
    return shear_x, shear_y, shear_z


def intersect_triangle(corners, o, d, tmax, shear, moller):
    """Rays (N) against triangles (T): t (N, T) with -1 for a miss, u, v weights of v1, v2."""
    v0, v1, v2 = (corners[None, :, k] for k in range(3))
    tmax = np.asarray(tmax)[:, None] if np.ndim(tmax) else tmax
    return triangle_hits(v0, v1, v2, o[:, None], d[:, None], tmax,
                         tuple(row[:, None] for row in shear), moller)


def triangle_hits(v0, v1, v2, o, d, tmax, shear, moller):
    """The triangle test on arrays that broadcast together (rays against
    triangles, or (ray, triangle) pairs: the same arithmetic either way)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        if moller:
            e1, e2 = v1 - v0, v2 - v0
            p = np.cross(d, e2)
            det = _dot(e1, p)
            inv = 1.0 / det
            s = o - v0
            u = _dot(s, p) * inv
            q = np.cross(s, e1)
            v = _dot(d, q) * inv
            t = _dot(e2, q) * inv
            ok = (det != 0) & (u >= 0) & (u <= 1) & (v >= 0) & (u + v <= 1)
        else:
            sx, sy, sz = shear
            a, b, c = v0 - o, v1 - o, v2 - o
            ax, ay, bx, by, cx, cy = (_dot(p, s) for p in (a, b, c) for s in (sx, sy))
            eu = cx * by - cy * bx
            ev = ax * cy - ay * cx
            ew = bx * ay - by * ax
            mixed = ((eu < 0) | (ev < 0) | (ew < 0)) & ((eu > 0) | (ev > 0) | (ew > 0))
            det = eu + ev + ew
            t = (eu * _dot(a, sz) + ev * _dot(b, sz) + ew * _dot(c, sz)) / det
            u, v = ev / det, ew / det
            ok = ~mixed & (det != 0)
        ok &= (t > 0) & (t < tmax)
    return np.where(ok, t, -1.0), u, v


def _triangle_blocks(geo: Geometry, n_rays: int):
    """Triangle index ranges that keep (rays x triangles) temporaries small."""
    step = max(1, (1 << 21) // max(n_rays, 1))
    for start in range(0, len(geo.corners), step):
        yield start, min(start + step, len(geo.corners))


def nearest_hit(geo: Geometry, o, d):
    """(t, prim, u, v) per ray; prim -1 and t = FAR on a miss."""
    n = len(d)
    t_best = np.full(n, FAR)
    prim = np.full(n, -1, dtype=np.int64)
    u_best, v_best = np.zeros(n), np.zeros(n)
    for i in range(geo.n_spheres):
        t = intersect_sphere(geo.centers[i], geo.radii[i], o, d, t_best)
        closer = t > 0
        t_best[closer], prim[closer] = t[closer], i
    for i in range(geo.n_planes):
        t = intersect_plane(geo.points[i], geo.normals[i], o, d, t_best)
        closer = t > 0
        t_best[closer], prim[closer] = t[closer], geo.n_spheres + i
    if geo.grid is not None:
        _nearest_in_grid(geo, o, d, t_best, prim, u_best, v_best)
    elif len(geo.corners):
        shear = triangle_setup(d)
        first = geo.n_spheres + geo.n_planes
        for start, stop in _triangle_blocks(geo, n):
            t, u, v = intersect_triangle(geo.corners[start:stop], o, d, t_best, shear, geo.moller)
            _cut_pairs(geo, t, u, v, start, stop)
            t = np.where(t > 0, t, np.inf)
            j = np.argmin(t, axis=1)
            rows = np.arange(n)
            tj = t[rows, j]
            closer = tj < t_best
            t_best[closer] = tj[closer]
            prim[closer] = first + start + j[closer]
            u_best[closer], v_best[closer] = u[rows, j][closer], v[rows, j][closer]
    return t_best, prim, u_best, v_best


def any_hit(geo: Geometry, o, d, tmax, skip):
    """Whether anything but primitive `skip` (per ray) lies within (0, tmax)."""
    blocked = np.zeros(len(d), dtype=bool)
    for i in range(geo.n_spheres):
        blocked |= (intersect_sphere(geo.centers[i], geo.radii[i], o, d, tmax) > 0) & (skip != i)
    for i in range(geo.n_planes):
        p = geo.n_spheres + i
        blocked |= (intersect_plane(geo.points[i], geo.normals[i], o, d, tmax) > 0) & (skip != p)
    if geo.grid is not None:
        _any_in_grid(geo, o, d, tmax, skip, blocked)
    elif len(geo.corners):
        shear = triangle_setup(d)
        first = geo.n_spheres + geo.n_planes
        for start, stop in _triangle_blocks(geo, len(d)):
            t, u, v = intersect_triangle(geo.corners[start:stop], o, d, tmax, shear, geo.moller)
            _cut_pairs(geo, t, u, v, start, stop)
            ids = first + np.arange(start, stop)
            blocked |= ((t > 0) & (ids[None, :] != skip[:, None])).any(axis=1)
    return blocked


_NONE = np.zeros(0, np.int64)


def _cut_pairs(geo: Geometry, t, u, v, start: int, stop: int) -> None:
    """(rays, triangles start..stop) hits: the cut-out ones set to -1 (no hit)."""
    if geo.alpha is None:
        return
    cols = np.flatnonzero(geo.alpha.cutoff[start:stop] > 0)
    if not len(cols):
        return
    rows, k = np.nonzero(t[:, cols] > 0)
    cut = geo.alpha.cut(start + cols[k], u[rows, cols[k]], v[rows, cols[k]])
    t[rows[cut], cols[k[cut]]] = -1.0


def _pair_hits(geo: Geometry, o, d, shear, rays, triangles, tmax):
    c = geo.corners[triangles]
    return triangle_hits(c[:, 0], c[:, 1], c[:, 2], o[rays], d[rays], tmax,
                         tuple(row[rays] for row in shear), geo.moller)


def _nearest_in_grid(geo: Geometry, o, d, t_best, prim, u_best, v_best) -> None:
    """nearest_hit's triangles through the grid, merged into the arrays:
    the brute force's result (the nearest; at equal t the lower index)."""
    shear = triangle_setup(d)
    first = geo.n_spheres + geo.n_planes

    def visit(rays, triangles, cell_exit):
        # Equal t passes the test, so that the lower index can win the tie.
        t, u, v = _pair_hits(geo, o, d, shear, rays, triangles, np.nextafter(t_best[rays], np.inf))
        if geo.alpha is not None:
            t[(t > 0) & geo.alpha.cut(triangles, u, v)] = -1.0
        hit = np.flatnonzero(t > 0)
        if not len(hit):
            return _NONE
        order = hit[np.lexsort((triangles[hit], t[hit], rays[hit]))]
        lead = order[np.concatenate([[True], rays[order][1:] != rays[order][:-1]])]
        r, tt, ids = rays[lead], t[lead], first + triangles[lead]
        better = (tt < t_best[r]) | ((tt == t_best[r]) & (ids < prim[r]))
        lead, r = lead[better], r[better]
        t_best[r], prim[r], u_best[r], v_best[r] = t[lead], first + triangles[lead], u[lead], \
            v[lead]
        return _NONE

    geo.grid.walk(o, d, t_best, visit)


def _any_in_grid(geo: Geometry, o, d, tmax, skip, blocked) -> None:
    """any_hit's triangles through the grid, into `blocked`."""
    shear = triangle_setup(d)
    first = geo.n_spheres + geo.n_planes
    tmax = np.broadcast_to(np.asarray(tmax, dtype=np.float64), (len(d),))

    def visit(rays, triangles, cell_exit):
        t, u, v = _pair_hits(geo, o, d, shear, rays, triangles, tmax[rays])
        if geo.alpha is not None:
            t[(t > 0) & geo.alpha.cut(triangles, u, v)] = -1.0
        now = np.unique(rays[(t > 0) & (first + triangles != skip[rays])])
        blocked[now] = True
        return now

    geo.grid.walk(o, d, np.where(blocked, -1.0, tmax), visit)


# --------------------------------------------------------------------------
# shade.cl


def surface_at(geo: Geometry, o, d, t, prim, u, v):
    """Hit point snapped onto its primitive, where its shadow rays start
    (before the offset: shade.cl's pr_smooth_point on smooth triangles),
    shading normal on the side the viewer sees, geometric normal, local
    scale (N, 3: per axis, bounds the point's error on it), material index."""
    p = o + t[:, None] * d
    n = np.zeros_like(p)
    ng = np.zeros_like(p)
    scale = np.zeros_like(p)
    sph = prim < geo.n_spheres
    if sph.any():
        c, r = geo.centers[prim[sph]], geo.radii[prim[sph]]
        ng[sph] = _normalize(p[sph] - c)
        p[sph] = c + r[:, None] * ng[sph]
        scale[sph] = (np.abs(c).max(axis=1) + r)[:, None]
    pl = (prim >= geo.n_spheres) & (prim < geo.n_spheres + geo.n_planes)
    if pl.any():
        k = prim[pl] - geo.n_spheres
        ng[pl] = geo.normals[k]
        p[pl] = p[pl] - _dot(p[pl] - geo.points[k], ng[pl])[:, None] * ng[pl]
        scale[pl] = np.maximum(np.abs(p[pl]), np.abs(geo.points[k])).max(axis=1)[:, None]
    tri = prim >= geo.n_spheres + geo.n_planes
    n[:] = ng
    ps = p
    if tri.any():
        k = prim[tri] - geo.n_spheres - geo.n_planes
        w = (1 - u[tri] - v[tri])[:, None]
        cs = geo.corners[k]
        # shade.cl's choice: the corners' blend, or the ray's point where its
        # bound is the smaller (a ground whose corners lie far away)
        corners = np.abs(cs).max(axis=1)  # per axis: p rounds on each by its own
        along = np.abs(o[tri]) + np.abs(t[tri, None] * d[tri])
        by_ray = along.max(axis=1) < corners.max(axis=1)
        blend = w * cs[:, 0] + u[tri, None] * cs[:, 1] + v[tri, None] * cs[:, 2]
        p[tri] = np.where(by_ray[:, None], p[tri], blend)
        ps = p.copy()
        scale[tri] = np.where(by_ray[:, None], along, corners)
        ng[tri] = geo.tri_normals[k]
        n[tri] = ng[tri]
        smooth = geo.smooth_index[k]
        has = smooth >= 0
        n0 = ng[tri]  # the normal maps' frame's normal: the blend, not normalised
        if has.any():
            vn = geo.vertex_normals[smooth[has]]
            rows = np.flatnonzero(tri)[has]
            interp = (w[has] * vn[:, 0] + u[rows, None] * vn[:, 1] + v[rows, None] * vn[:, 2])
            length2 = _dot(interp, interp)
            good = length2 > constants.MIN_LENGTH2
            n[rows[good]] = interp[good] / np.sqrt(length2[good])[:, None]
            n0[np.flatnonzero(has)[good]] = interp[good]
            side = np.where(_dot(ng[rows], d[rows]) > 0, -1.0, 1.0)[:, None, None]
            ps[rows] = smooth_point(p[rows], cs[has], side * vn, w[has], u[rows], v[rows])
        if geo.shading_maps is not None:
            n[tri] = geo.shading_maps.apply(n[tri], n0, k, cs, w[:, 0], u[tri], v[tri])
    # The geometric normal alone decides the side the viewer sees (spec, "Hits").
    n = np.where((_dot(ng, d) > 0)[:, None], -n, n)
    return p, ps, n, ng, scale, geo.material[prim]


def smooth_point(p, corners, normals, w, u, v):
    """shade.cl's pr_smooth_point (Hanika's terminator offset): points (N, 3)
    of triangles (N, 3, 3) moved onto the surface of their corners' unit
    normals (N, 3, 3, on the viewer's side), weights w, u, v (N,)."""
    below = [np.minimum(_dot(p - corners[:, k], normals[:, k]), 0.0) for k in range(3)]
    return (p - (w[:, 0] * below[0])[:, None] * normals[:, 0]
            - (u * below[1])[:, None] * normals[:, 1] - (v * below[2])[:, None] * normals[:, 2])


def material_values(scene: Scene, geo: Geometry, prim, u, v, mat) -> dict[str, np.ndarray]:
    """kd, ka, ks, ke (N, 3) and n (N,) at each hit, each from its map where
    the hit's material has one and the face texture coordinates: shade.cl's
    pr_material_at, each map sampled at its transform of w uv0 + u uv1 +
    v uv2."""
    mats = scene.materials
    out = {"kd": np.array([m.diffuse for m in mats])[mat],
           "ka": np.array([m.ambient for m in mats])[mat],
           "ks": np.array([m.specular for m in mats])[mat],
           "ke": np.array([m.emission for m in mats])[mat],
           "n": np.array([m.shininess for m in mats], np.float64)[mat]}
    first = geo.n_spheres + geo.n_planes
    if geo.colours is not None:  # COLOR_0 multiplies the base colour, and ka follows kd
        tri = np.flatnonzero(prim >= first)
        c = geo.colours[prim[tri] - first, :, :3]
        w = (1 - u[tri] - v[tri])[:, None]
        colour = w * c[:, 0] + u[tri, None] * c[:, 1] + v[tri, None] * c[:, 2]
        out["kd"][tri] *= colour
        out["ka"][tri] *= colour
    if geo.texcoords is None or not len(geo.texcoords):
        return out
    tri = np.flatnonzero(prim >= first)
    coords = geo.tex_index[prim[tri] - first]
    tri, coords = tri[coords >= 0], coords[coords >= 0]
    w = (1 - u[tri] - v[tri])[:, None]
    sets = []
    for corners in (geo.texcoords, geo.texcoords1):  # TEXCOORD_0, TEXCOORD_1 (zeros without)
        c = corners[coords] if corners is not None else np.zeros((len(coords), 3, 2))
        sets.append(w * c[:, 0] + u[tri, None] * c[:, 1] + v[tri, None] * c[:, 2])
    for k in np.unique(mat[tri]):
        material, rows = mats[k], mat[tri] == k
        hits = tri[rows]
        for slot, texture_map in material.maps:
            if slot in ("alpha", "normal", "bump"):  # AlphaTest's, and surface_at's
                continue
            at = sets[texture_map.uv_set][rows]
            texel = map_value(scene, texture_map, at, colour=slot in COLOUR_SLOTS)
            if slot == "diffuse":
                out["kd"][hits] *= texel[:, :3]
                if material.map("ambient") is None:
                    out["ka"][hits] *= texel[:, :3]
            elif slot == "ambient":
                out["ka"][hits] = np.asarray(material.ambient) * texel[:, :3]
            elif slot == "specular":
                out["ks"][hits] *= texel[:, :3]
            elif slot == "specular_weight":  # texel is its channel's value
                out["ks"][hits] *= texel[:, None]
            elif slot == "emission":
                out["ke"][hits] *= texel[:, :3]
            elif slot == "shininess":  # texel is its channel's value
                value = texel
                if material.roughness is None:
                    out["n"][hits] = material.shininess * value
                else:
                    r = np.clip(material.roughness * value, 0.0, 1.0)
                    out["n"][hits] = np.maximum(1.0, 2.0 / np.maximum(r ** 4, 1e-4) - 2.0)
    return out


def power(base, n):
    """base^n for base in (0, 1], n >= 0 (1 for n = 0)."""
    return np.power(np.minimum(base, 1.0), n)


def offset_origin(p, n, scale):
    """Waechter & Binder's offset: OFFSET_ULPS ulps along n, or near the
    origin a fraction of the local scale: the kernels' fp64 constants for
    float64 arrays, their fp32 ones for float32 arrays (to make the rays an
    fp32 build would trace)."""
    single = p.dtype == np.float32
    of_i = np.trunc(OFFSET_ULPS * n).astype(np.int32 if single else np.int64)
    bits = p.view(np.int32 if single else np.int64)
    p_i = (bits + np.where(p < 0, -of_i, of_i)).view(p.dtype)
    near = constants.OFFSET_NEAR_ORIGIN["fp32"] if single else OFFSET_NEAR_ORIGIN
    p_f = p + (near * scale * n).astype(p.dtype)
    return np.where(np.abs(p) < scale * NEAR_ORIGIN_ZONE, p_f, p_i)


def light_direction(light, p):
    """Toward `light` from points p (N, 3): unit directions, distances (FAR
    for a directional light), the points it can light at all (not on a
    point light, inside a spot's cone) and spot_i * fat_i."""
    factor = np.ones(len(p))
    if light.kind == "directional":
        to_light_dir = np.broadcast_to(-unit_vectors(light.direction), p.shape)
        return to_light_dir, np.full(len(p), FAR), np.ones(len(p), dtype=bool), factor
    to_light = np.asarray(light.position) - p
    dist = np.linalg.norm(to_light, axis=1)
    lit = dist > 0
    to_light_dir = to_light / np.where(lit, dist, 1.0)[:, None]
    c, lin, q = light.attenuation
    denom = c + (lin + q * dist) * dist
    factor = np.where(denom > 1, 1.0 / np.where(denom > 1, denom, 1.0), 1.0)
    if light.kind == "spot":
        axis = unit_vectors(light.direction)
        cos_angle = -(to_light_dir @ axis)
        inside = cos_angle > math.cos(math.radians(light.cutoff))
        lit &= inside
        factor = factor * np.where(inside, power(np.where(inside, cos_angle, 1.0),
                                                 light.falloff), 0.0)
    return to_light_dir, dist, lit, factor


def shadowed_candidates(lit, ng, to_light_dir, dist, radius):
    """`lit` without the points a sphere shadows from inside (the ray toward
    the light meets it again after the chord -2 r (Ng.L), Ng outward), and
    the side of the surface each shadow ray leaves from."""
    ngdotl = _dot(ng, to_light_dir)
    lit = lit & ~((ngdotl < 0) & (radius > 0) & (dist > -2 * radius * ngdotl))
    return lit, np.where((ngdotl < 0)[:, None], -ng, ng)


def hit_radii(geo: Geometry, prim) -> np.ndarray:
    """The hit sphere's radius per hit; 0 on flat primitives."""
    radius = np.zeros(len(prim))
    sph = prim < geo.n_spheres
    radius[sph] = geo.radii[prim[sph]]
    return radius


def shadow_rays(scene: Scene, geo: Geometry, o, d, t, prim, u, v, dtype=np.float64):
    """The shadow rays the contract traces from hits (every hit's, toward
    every light that would light it), per light: (rows of the hits,
    origins, unit directions, tmax), in `dtype` (float32: as an fp32 build
    offsets them). For benchmarks against other ray tracers."""
    p, ps, n, ng, scale, _ = surface_at(geo, o, d, t, prim, u, v)
    radius = hit_radii(geo, prim)
    out = []
    for light in scene.lights:
        to_light_dir, dist, lit, _ = light_direction(light, p)
        lit &= _dot(n, to_light_dir) > 0
        lit, side = shadowed_candidates(lit, ng, to_light_dir, dist, radius)
        rows = np.flatnonzero(lit)
        origin = offset_origin(ps[rows].astype(dtype), side[rows].astype(dtype), scale[rows])
        tmax = np.minimum(dist[rows], constants.FAR["fp32"] if dtype == np.float32 else FAR)
        out.append((rows, origin, np.ascontiguousarray(to_light_dir[rows], dtype),
                    tmax.astype(dtype)))
    return out


def specular(model, n, to_light_dir, v, ndotl, shininess):
    if model == "blinn":
        h = to_light_dir + v
        hh = _dot(h, h)
        ok = hh > constants.MIN_LENGTH2
        base = np.where(ok, _dot(n, h) / np.sqrt(np.where(ok, hh, 1.0)), 0.0)
    else:
        r = 2 * ndotl[:, None] * n - to_light_dir
        base = _dot(r, v)
    return np.where(base > 0, power(np.where(base > 0, base, 1.0), shininess), 0.0)


def shade_hit(scene: Scene, geo: Geometry, o, d, t, prim, u, v):
    p, ps, n, ng, scale, mat = surface_at(geo, o, d, t, prim, u, v)
    radius = hit_radii(geo, prim)
    values = material_values(scene, geo, prim, u, v, mat)
    kd, ka, ks, ke, shininess = (values[k] for k in ("kd", "ka", "ks", "ke", "n"))
    view = -d
    color = ke + np.asarray(scene.ambient) * ka
    for light in scene.lights:
        to_light_dir, dist, lit, factor = light_direction(light, p)
        ndotl = _dot(n, to_light_dir)
        lit &= ndotl > 0
        if scene.render.shadows:
            lit, side = shadowed_candidates(lit, ng, to_light_dir, dist, radius)
        if scene.render.shadows and lit.any():
            origin = offset_origin(ps[lit], side[lit], scale[lit])
            blocked = any_hit(geo, origin, np.ascontiguousarray(to_light_dir[lit]), dist[lit],
                              prim[lit])
            lit[np.flatnonzero(lit)[blocked]] = False
        spec = specular(scene.render.model, n, to_light_dir, view, ndotl, shininess)
        term = factor[:, None] * np.asarray(light.intensity) * (
            kd * ndotl[:, None] + ks * spec[:, None])
        color += np.where(lit[:, None], term, 0.0)
    return color


# --------------------------------------------------------------------------
# passes.cl (spec, "Passes"), from the reference's own surfaces and tables


def object_faces(scene: Scene) -> np.ndarray:
    """(S + P + T, 2): each primitive of Geometry's numbering as (index into
    scene.objects, face within a mesh, else 0)."""
    spheres = [i for i, o in enumerate(scene.objects) if isinstance(o, Sphere)]
    planes = [i for i, o in enumerate(scene.objects) if isinstance(o, Plane)]
    rows = [(i, 0) for i in spheres + planes]
    for i, obj in enumerate(scene.objects):
        if isinstance(obj, Triangle):
            rows.append((i, 0))
        elif isinstance(obj, Mesh):
            rows.extend((i, face) for face in range(len(obj.corners)))
    return np.array(rows, dtype=np.int64).reshape(-1, 2)


def hit_texcoords(scene: Scene, objects: np.ndarray, prim, u, v) -> np.ndarray:
    """(N, 2) the texture coordinates at each hit: a mesh face's corners'
    (the file's, whether or not a texture uses them) at weights 1 - u - v,
    u, v; 0 elsewhere."""
    uv = np.zeros((len(prim), 2))
    owner, face = objects[prim, 0], objects[prim, 1]
    for k in np.unique(owner):
        obj = scene.objects[k]
        if not isinstance(obj, Mesh) or obj.texcoords is None or not len(obj.texcoords):
            continue
        rows = np.flatnonzero(owner == k)
        c = np.asarray(obj.texcoords, np.float64)[face[rows]]
        if obj.texcoord_shift is not None:  # back to the file's coordinates
            c = c + np.asarray(obj.texcoord_shift, np.float64)[face[rows], None]
        w = (1 - u[rows] - v[rows])[:, None]
        uv[rows] = w * c[:, 0] + u[rows, None] * c[:, 1] + v[rows, None] * c[:, 2]
    return uv


def pass_values(scene: Scene, geo: Geometry, objects: np.ndarray, o, d, t, prim, u, v
                ) -> dict[str, np.ndarray]:
    """Every pass's value at hits (o, d, t, prim, u, v): depth t along the
    unit ray, z along the camera's axis, the shading normal N as the colour
    lights it, kd times the texture, the texture coordinates, (object, face)
    and the material index."""
    _, forward, _, _ = camera_basis(scene)
    _, _, n, _, _, mat = surface_at(geo, o, d, t, prim, u, v)
    return {"depth": t, "z": t * (d @ forward), "normal": n,
            "albedo": material_values(scene, geo, prim, u, v, mat)["kd"],
            "object": objects[prim], "material": mat,
            "uv": hit_texcoords(scene, objects, prim, u, v)}


class PassSums:
    """One band's passes over its samples: float passes summed over the
    samples that hit, with their count, ids kept from the centre sample
    (i = j = k // 2)."""

    def __init__(self, names: tuple[str, ...], pixels: int, k: int):
        self.names = names
        self.centre = (k // 2) * k + k // 2
        self.count = np.zeros(pixels)
        self.sums = {name: np.zeros((pixels, PASS_DTYPES[name][1]))
                     for name in names if name in FLOAT_PASSES}
        self.ids = {name: np.full((pixels, PASS_DTYPES[name][1]), -1, np.int64)
                    for name in names if name in ID_PASSES}

    def add(self, sample: int, hit: np.ndarray, values: dict[str, np.ndarray]) -> None:
        self.count[hit] += 1
        for name, total in self.sums.items():
            total[hit] += values[name].reshape(int(hit.sum()), -1)
        if sample == self.centre:
            for name, ids in self.ids.items():
                ids[hit] = values[name].reshape(int(hit.sum()), -1)

    def band(self, width: int) -> dict[str, np.ndarray]:
        """{name: (n, W[, C])}: float means (the miss value where no sample
        hit) in float64, ids int32."""
        out = {}
        seen = self.count > 0
        for name, total in self.sums.items():
            mean = np.full(total.shape, MISS_VALUES[name])
            mean[seen] = total[seen] / self.count[seen, None]
            out[name] = mean
        for name, ids in self.ids.items():
            out[name] = ids.astype(np.int32)
        return {name: _pass_rows(out[name], name, width) for name in self.names}


def _pass_rows(values: np.ndarray, name: str, width: int) -> np.ndarray:
    channels = PASS_DTYPES[name][1]
    shaped = values.reshape(-1, width, channels)
    return shaped[..., 0] if channels == 1 else shaped


# --------------------------------------------------------------------------
# render.cl


def reference_bands(scene: Scene) -> Iterator[tuple[np.ndarray, dict[str, np.ndarray]]]:
    """The float64 linear image of a static scene as successive (n, W, 3)
    bands of whole rows, top to bottom (about RAYS_PER_CHUNK pixels each),
    each with the same rows of the passes the scene asks for
    (scene.render.passes; {} without)."""
    geo = geometry_of(scene)
    names = scene.render.passes
    objects = object_faces(scene) if names else None
    width, height, samples = scene.render.width, scene.render.height, scene.render.samples
    band = max(1, RAYS_PER_CHUNK // width) * width
    background = np.asarray(scene.render.background, dtype=np.float64)
    for first in range(0, width * height, band):
        idx = np.arange(first, min(first + band, width * height))
        sums = np.zeros((len(idx), 3))
        pass_sums = PassSums(names, len(idx), scene.render.samples_per_axis)
        for sample in range(samples):
            o, d = primary_ray(scene, idx, sample)
            t, prim, u, v = nearest_hit(geo, o, d)
            color = np.broadcast_to(background, (len(idx), 3)).copy()
            hit = prim >= 0
            if hit.any():
                color[hit] = shade_hit(scene, geo, o[hit], d[hit], t[hit], prim[hit],
                                       u[hit], v[hit])
                if names:
                    pass_sums.add(sample, hit, pass_values(
                        scene, geo, objects, o[hit], d[hit], t[hit], prim[hit], u[hit], v[hit]))
            sums += color
        yield (sums / samples).reshape(-1, width, 3), pass_sums.band(width)


def reference_rows(scene: Scene) -> Iterator[np.ndarray]:
    """The float64 linear image of a static scene as successive (n, W, 3)
    bands of whole rows, top to bottom (about RAYS_PER_CHUNK pixels each)."""
    for band, _ in reference_bands(scene):
        yield band


def render_reference(scene: Scene) -> np.ndarray:
    """The (H, W, 3) float64 linear image of a static scene."""
    return np.concatenate(list(reference_rows(scene)))


def render_reference_passes(scene: Scene) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The (H, W, 3) float64 linear image of a static scene and its passes
    ({name: (H, W[, C])}, scene.render.passes)."""
    bands = list(reference_bands(scene))
    passes = {name: np.concatenate([p[name] for _, p in bands])
              for name in scene.render.passes}
    return np.concatenate([band for band, _ in bands]), passes


class ReferenceRenderer:
    """render_reference behind the Renderer interface (`kind`, `label`,
    `render(scene, rows=None) -> RenderResult`), for the job loop and
    `--reference`."""

    kind = "reference"
    label = "numpy float64 reference (CPU)"

    def memory_estimate(self, scene: Scene, *, streamed: bool = False):
        return estimate(scene, "fp64", band_pixels=RAYS_PER_CHUNK, streamed=streamed,
                        reference=True)

    def device_memory(self) -> None:
        return None

    def render(self, scene: Scene, *,
               rows: Callable[[np.ndarray, dict[str, np.ndarray]], None] | None = None
               ) -> RenderResult:
        """As Renderer.render: with `rows`, the bands go there as
        rows(band, passes_band) and the result's image is None and its
        passes {} (their time left out of render_s)."""
        start = time.perf_counter()
        if rows is None:
            image, passes = render_reference_passes(scene)
            return RenderResult(image, render_s=time.perf_counter() - start, passes=passes,
                                scene=scene)
        output_s = 0.0
        for band, passes_band in reference_bands(scene):
            handed = time.perf_counter()
            rows(band, passes_band)
            output_s += time.perf_counter() - handed
        return RenderResult(None, render_s=time.perf_counter() - start - output_s, scene=scene)
