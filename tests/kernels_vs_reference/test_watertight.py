"""Watertightness, counted: over 1e5 rays aimed at the shared edges and
vertices of closed meshes (a subdivided icosphere, and the shipped bumpy
torus), in every precision and math mode and both triangle tests. A ray
aimed at a point of a closed surface must hit something no farther than
that point; one that goes on, or misses, slipped through a crack.
`watertight` must let none through; moller's count is printed (run with
-s) and reported on docs/performance.md."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from conftest import SCENES, generic_features, requires_device

from pycl_render import scene_from_dict

# Where on each edge the rays aim: its first corner (a vertex shared by
# five or six faces) and points along it (shared by two).
EDGE_FRACTIONS = (0.0, 0.1, 0.25, 1 / 3, 0.5, 0.75, 0.9)


def icosphere(levels: int) -> np.ndarray:
    """(T, 3, 3) corners of an icosahedron subdivided `levels` times, on the unit sphere."""
    t = (1 + 5 ** 0.5) / 2
    v = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t),
         (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    f = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4),
         (11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8),
         (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    tris = np.array(v, float)[np.array(f)]
    for _ in range(levels):
        a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
        ab, bc, ca = (a + b) / 2, (b + c) / 2, (c + a) / 2
        tris = np.concatenate([np.stack(x, 1) for x in
                               ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))])
    return tris / np.linalg.norm(tris, axis=-1, keepdims=True)


def write_obj(path, corners: np.ndarray) -> None:
    # Shared vertices written once, so neighbouring faces use identical corners.
    unique, index = np.unique(corners.reshape(-1, 3), axis=0, return_inverse=True)
    lines = [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in unique]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in index.reshape(-1, 3)]
    path.write_text("\n".join(lines) + "\n")


def edge_rays(corners: np.ndarray, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rays toward points on every edge from 2 units away, each crossing
    its face at 25 degrees or more (a ray that only grazes a vertex or an
    edge of a convex fold touches the surface, and need not hit it), from
    either side: (origins, unit directions, distance to the aimed point)."""
    rng = np.random.default_rng(seed)
    blocks = list(itertools.product(range(3), EDGE_FRACTIONS))
    targets = np.concatenate([corners[:, i] + s * (corners[:, (i + 1) % 3] - corners[:, i])
                              for i, s in blocks])
    normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    normal = np.tile(normal / np.linalg.norm(normal, axis=-1, keepdims=True), (len(blocks), 1))
    wobble = rng.standard_normal(targets.shape)
    wobble /= np.linalg.norm(wobble, axis=-1, keepdims=True)
    side = rng.choice([-1.0, 1.0], size=(len(targets), 1))
    away = side * normal + 0.4 * wobble  # at least 25 degrees off the face's plane
    away /= np.linalg.norm(away, axis=-1, keepdims=True)
    return targets + 2.0 * away, -away, np.full(len(targets), 2.0)


def slipped_through(renderer, scene, origins, directions, distance) -> int:
    r = scene.render
    features = generic_features(r.precision, r.fast_math, r.triangle_test)  # shared builds
    t, prim, _ = renderer.trace_rays(scene, origins, directions, features)
    # Hit no farther than the aimed point (fp32 t is good to about 1e-6 relative).
    return int(np.count_nonzero((prim < 0) | (t > distance * (1 + 1e-4))))


MODES = [(p, f, t) for p in ("fp32", "fp64") for f in (False, True)
         for t in ("watertight", "moller")]


@pytest.fixture(scope="module")
def meshes(tmp_path_factory):
    folder = tmp_path_factory.mktemp("closed")
    write_obj(folder / "icosphere.obj", icosphere(4))  # 5120 faces
    scenes = {}
    base = {"camera": {"position": [0, 0, 5], "look_at": [0, 0, 0]}, "materials": {"m": {}},
            "render": {"width": 4, "height": 4}}
    scenes["icosphere (5120 faces)"] = scene_from_dict(
        {**base, "objects": [{"type": "mesh", "file": "icosphere.obj", "material": "m"}]},
        base_dir=folder)
    scenes["shipped torus (5000 faces)"] = scene_from_dict(  # bumpy, closed
        {**base, "objects": [{"type": "mesh", "file": "torus.obj", "material": "m"}]},
        base_dir=SCENES / "meshes")
    return scenes


@requires_device
def test_no_ray_slips_through_shared_edges(tree_renderer, meshes):
    table = []
    for name, scene in meshes.items():
        (mesh,) = scene.objects
        origins, directions, distance = edge_rays(mesh.corners, seed=len(name))
        assert len(origins) >= 1e5
        for precision, fast_math, test in MODES:
            moded = scene.with_render(precision=precision, fast_math=fast_math,
                                      triangle_test=test)
            leaks = slipped_through(tree_renderer, moded, origins, directions, distance)
            table.append((name, precision, fast_math, test, leaks, len(origins)))
    for row in table:
        print("{}: {} fast_math={} {}: {} of {} rays slipped through".format(*row))
    assert [row for row in table if row[3] == "watertight" and row[4]] == []


def t_junctions(levels: int) -> tuple[np.ndarray, np.ndarray, list]:
    """An icosphere whose faces are paired across an edge pq; one of each
    pair is split at q's and p's midpoint m, and the T-junction this leaves
    is closed by the sliver (p, q, m), as mesh tools write it. m is p and q's
    midpoint rounded to float64, so each sliver's area is rounding-thin.
    Returns (corners with the slivers, corners without, the edges pq)."""
    faces = [tuple(map(tuple, t)) for t in icosphere(levels)]
    owner = {(f[i], f[(i + 1) % 3]): k for k, f in enumerate(faces) for i in range(3)}
    used, split, slivers, seams = set(), [], [], []
    for k, (p, q, a) in enumerate(faces):
        other = owner[(q, p)]
        if k in used or other in used:
            continue
        used |= {k, other}
        m = tuple((np.array(p) + np.array(q)) / 2)
        split += [(p, m, a), (m, q, a), faces[other]]
        slivers.append((p, q, m))
        seams.append((np.array(p), np.array(q)))
    rest = [f for k, f in enumerate(faces) if k not in used]
    return np.array(split + slivers + rest), np.array(split + rest), seams


@requires_device
def test_slivers_closing_t_junctions_are_kept(tree_renderer, tmp_path):
    # Why nearly degenerate faces are kept, not dropped (docs/scene-format.md,
    # "The implementation's choices"): rays at the seams of a T-junction mesh slip through less
    # often with its slivers than without. Neither is watertight, in any
    # mode: the seam's two sides no longer share an edge exactly.
    kept, dropped, seams = t_junctions(2)
    rng = np.random.default_rng(3)
    targets = np.concatenate([p + np.linspace(0.02, 0.98, 100)[:, None] * (q - p)
                              for p, q in seams])
    away = (rng.choice([-1.0, 1.0], (len(targets), 1)) * targets
            / np.linalg.norm(targets, axis=-1, keepdims=True)
            + 0.4 * rng.standard_normal(targets.shape))
    away /= np.linalg.norm(away, axis=-1, keepdims=True)
    origins, directions, distance = targets + 2 * away, -away, np.full(len(targets), 2.0)
    counts = {}
    for name, corners in (("kept", kept), ("dropped", dropped)):
        write_obj(tmp_path / f"{name}.obj", corners)
        scene = scene_from_dict({"camera": {"position": [0, 0, 5], "look_at": [0, 0, 0]},
                                 "materials": {"m": {}}, "render": {"width": 4, "height": 4},
                                 "objects": [{"type": "mesh", "file": f"{name}.obj",
                                              "material": "m"}]}, base_dir=tmp_path)
        if name == "kept":  # only slivers whose m rounded exactly onto pq (no area) go
            assert len(scene.objects[0].corners) > len(dropped) + 0.8 * len(seams)
        for precision, fast_math, test in MODES:
            moded = scene.with_render(precision=precision, fast_math=fast_math,
                                      triangle_test=test)
            counts[name, precision, fast_math, test] = slipped_through(
                tree_renderer, moded, origins, directions, distance)
    for (name, *mode), leaks in counts.items():
        print(f"T-junctions, slivers {name}, {mode}: {leaks} of {len(origins)} rays slipped "
              "through")
    for precision in ("fp32", "fp64"):
        assert 0 < counts["kept", precision, False, "watertight"] < \
            counts["dropped", precision, False, "watertight"] / 2
