"""Every program variant stays buildable (issue 11, item 4, in part): the
kernels are built with warnings as errors (-Werror) for a covering array of
the Features flags, in which every pair of values of any two flags
appears together at least once (10 builds instead of the 21,504
combinations the host can produce; pairwise coverage catches the flag
interactions that break a build, such as code under one #if using a name
that only another #if defines)."""

from __future__ import annotations

import itertools
import random

import pytest
from conftest import requires_device

from pycl_render.features import Features
from pycl_render.program import build_program

FLAGS = ("fp64", "fast_math", "spheres", "planes", "triangles", "smooth", "point", "spot",
         "directional", "blinn", "shadows", "moller", "bvh", "samples", "lanes16")


def reachable(row: dict[str, bool]) -> bool:
    """What features_for can produce: smooth normals need triangles, a BVH
    spheres or triangles, and a scene has some primitive."""
    return ((row["triangles"] or not row["smooth"]) and
            (row["spheres"] or row["triangles"] or not row["bvh"]) and
            (row["spheres"] or row["planes"] or row["triangles"]))


def pairs(row: tuple[bool, ...]) -> set:
    return {(i, j, row[i], row[j]) for i, j in itertools.combinations(range(len(row)), 2)}


UNIVERSE = [r for r in itertools.product((False, True), repeat=len(FLAGS))
            if reachable(dict(zip(FLAGS, r, strict=True)))]
REACHABLE_PAIRS = set().union(*(pairs(r) for r in UNIVERSE))


def covering_array(seed: int = 7, candidates: int = 300) -> list[dict[str, bool]]:
    """Rows until every reachable pair of flag values is covered (greedy,
    deterministic)."""
    rng = random.Random(seed)
    universe = UNIVERSE
    needed = set(REACHABLE_PAIRS)
    rows = []
    while needed:
        best = max(rng.sample(universe, candidates), key=lambda r: len(pairs(r) & needed))
        rows.append(dict(zip(FLAGS, best, strict=True)))
        needed -= pairs(best)
    return rows


def features(row: dict[str, bool]) -> Features:
    return Features(precision="fp64" if row["fp64"] else "fp32", fast_math=row["fast_math"],
                    spheres=row["spheres"], planes=row["planes"], triangles=row["triangles"],
                    smooth=row["smooth"], point=row["point"], spot=row["spot"],
                    directional=row["directional"], model="blinn" if row["blinn"] else "phong",
                    shadows=row["shadows"], triangle_test="moller" if row["moller"] else
                    "watertight", bvh=row["bvh"], samples_per_axis=2 if row["samples"] else 1,
                    lanes=16 if row["lanes16"] else 8)


ROWS = covering_array()


def test_the_array_covers_every_pair():
    assert len(ROWS) <= 12 and len(UNIVERSE) > 4000
    covered = set().union(*(pairs(tuple(r.values())) for r in ROWS))
    assert covered == REACHABLE_PAIRS  # all 4 value pairs of the free flags; fewer where tied


@requires_device
@pytest.mark.slow
@pytest.mark.parametrize("index", range(len(ROWS)))
def test_every_variant_builds_with_warnings_as_errors(first_renderer, index):
    f = features(ROWS[index])
    if f.precision == "fp64":
        from pycl_render.device import has_fp64

        assert has_fp64(first_renderer.device)  # PoCL's CPU devices have it
    build_program(first_renderer.context, "render.cl", f.build_options() + ["-Werror"])
