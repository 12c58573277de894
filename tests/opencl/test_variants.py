"""Every program variant stays buildable: the kernels are
built with warnings as errors (-Werror) on a PoCL device for a covering
array of strength 3 over the 24 build choices (features.VARIANT_FLAGS):
every combination of values of any three choices appears in some build.
A flag interaction that breaks a build takes code under one #if that uses
a name only another declares, or a variable set under one and read under
two others: three choices at a time catch both. All 3,336,960 reachable
variants are compiled by scripts/check_variants.py (clang's OpenCL front
end, the one PoCL runs, with -Werror: 698 s on 2 cores with clang 15 for
the 35,520 of the packets path before the passes doubled them), too long
for this suite."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from conftest import requires_device

from pycl_render.kernel.features import (
    CONSTRAINED_FLAGS,
    FREE_FLAGS,
    VARIANT_FLAGS,
    constrained_rows,
    variant_features,
    variant_rows,
)
from pycl_render.opencl.program import build_program

STRENGTH = 3
# The 3.3 million reachable rows are the constrained flags' reachable rows
# times every choice of the free ones: the triples are found from the
# former alone: the whole universe's codes at once do not fit a worker.
CONSTRAINED = constrained_rows()
CONSTRAINED_AT = np.array([VARIANT_FLAGS.index(f) for f in CONSTRAINED_FLAGS])
FREE_AT = np.array([VARIANT_FLAGS.index(f) for f in FREE_FLAGS])
COLUMNS = np.array(list(itertools.combinations(range(len(VARIANT_FLAGS)), STRENGTH)))


def _codes(rows: np.ndarray) -> np.ndarray:
    """(rows, column triples): each triple's values as a number 0..7."""
    codes = np.zeros((len(rows), len(COLUMNS)), np.uint8)
    for k in range(STRENGTH):
        codes = codes * 2 + rows[:, COLUMNS[:, k]]
    return codes


def _rows(constrained: np.ndarray, free: np.ndarray) -> np.ndarray:
    """Full rows (VARIANT_FLAGS order) of constrained and free parts."""
    rows = np.zeros((len(constrained), len(VARIANT_FLAGS)), np.uint8)
    rows[:, CONSTRAINED_AT] = constrained
    rows[:, FREE_AT] = free
    return rows


def reachable_triples() -> np.ndarray:
    """(column triples, 8): which value triples some reachable variant has:
    the constrained rows' codes with the free flags at 0, then each free
    flag's bit set too (any value of a free flag goes with any row)."""
    index = np.arange(len(COLUMNS))
    seen = np.zeros((len(COLUMNS), 2 ** STRENGTH), bool)
    seen[index[None], _codes(_rows(CONSTRAINED, 0))] = True
    for k in range(STRENGTH):
        weight = 1 << (STRENGTH - 1 - k)
        free = np.isin(COLUMNS[:, k], FREE_AT)
        low = [code for code in range(2 ** STRENGTH) if not code & weight]
        seen[np.ix_(free, [c | weight for c in low])] |= seen[np.ix_(free, low)]
    return seen


def covering_array(seed: int = 7, candidates: int = 2000) -> np.ndarray:
    """Reachable rows until every reachable value triple is covered (greedy
    over random candidates, deterministic)."""
    rng = np.random.default_rng(seed)
    needed = reachable_triples()
    index = np.arange(len(COLUMNS))
    rows = []
    while needed.any():
        pool = _rows(CONSTRAINED[rng.choice(len(CONSTRAINED), candidates)],
                     rng.integers(0, 2, (candidates, len(FREE_AT)), dtype=np.uint8))
        score = needed[index, _codes(pool)].sum(axis=1)
        best = pool[int(np.argmax(score))]
        rows.append(best)
        needed[index, _codes(best[None])[0]] = False
    return np.array(rows)


ROWS = covering_array()


def test_the_array_covers_every_triple_of_choices():
    assert len(CONSTRAINED) * 2 ** len(FREE_AT) == len(variant_rows()) == 3336960
    assert len(ROWS) <= 40
    covered = np.zeros_like(reachable_triples())
    covered[np.arange(len(COLUMNS))[None], _codes(ROWS)] = True
    assert (covered == reachable_triples()).all()  # all 8 of free choices; fewer where tied


def test_the_triples_are_the_whole_universe_s():
    # The factored count against the universe's codes, on a random sample
    # of columns (the universe's all at once is too large for a test).
    universe = variant_rows()
    triples = reachable_triples()
    for i in np.random.default_rng(3).choice(len(COLUMNS), 40, replace=False):
        a, b, c = COLUMNS[i]
        codes = universe[:, a] * 4 + universe[:, b] * 2 + universe[:, c]
        assert (np.bincount(codes, minlength=8) > 0).tolist() == triples[i].tolist()


@requires_device
@pytest.mark.slow
@pytest.mark.parametrize("index", range(len(ROWS)))
def test_every_variant_builds_with_warnings_as_errors(pocl_renderer, index):
    # On PoCL, whose front end is clang's: Intel's compiler warns that a
    # packet kernel "can't be vectorized due to unsupported vec type hint",
    # which is what the hint asks of it (kernels/render.cl).
    f = variant_features(tuple(bool(v) for v in ROWS[index]))
    if f.precision == "fp64":
        from pycl_render.opencl.devices import has_fp64

        assert has_fp64(pocl_renderer.device)  # PoCL's CPU devices have it
    device = pocl_renderer.device
    werror = []
    if "portable computing" in device.platform.name.lower():
        werror = ["-Werror"]
    elif f.kernels == "packets":
        # Elsewhere (no PoCL can render: Intel's runtime alone), each row at a
        # packet width the device is given: Intel's JIT has no
        # native_sqrt(double16) for a 16-lane fp64 build with fast math, and
        # no device of it reports 16 doubles as its native width.
        import dataclasses

        from pycl_render.opencl.devices import packet_lanes

        f = dataclasses.replace(f, lanes=min(f.lanes, packet_lanes(device, f.precision)))
    build_program(pocl_renderer.context, "render.cl", f.build_options() + werror)
