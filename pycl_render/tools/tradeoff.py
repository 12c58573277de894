"""Speed against accuracy on a user's own scene: every numerical mode
(precision, fast math, triangle test) and sample count, timed at full
resolution and held against the float64 reference, with a recommendation.

Times are noisy (a shared machine, the clock), so the modes are timed in
alternation, round by round, each round's load (how much slower than
usual every mode ran in it) is divided out, each time is a median with a
confidence interval, and a mode is faster than another only when the two
intervals do not overlap (and it is faster by MIN_GAIN beyond them).

The reference is brute force (every ray against every primitive), so errors
are measured at a reduced resolution (`reference_size`); times are not.
"""

from __future__ import annotations

import itertools
import math
import statistics
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import SceneError, UserError
from ..kernel.features import Features, features_for
from ..output.encode import encode_8bit
from ..reference.renderer import render_reference
from ..scene.extent import check_extent
from ..scene.model import Scene
from ..scene.settings import PRECISIONS, TRIANGLE_TESTS
from .stats import plain

AA_SAMPLES = 256  # the 16x16-sample reference that shows the aliasing error
CONFIDENCE = 0.95  # of the time intervals: a mode is faster when its interval lies below
NOISY = 0.2  # an interval wider than this share of its median makes a warning
LOAD_JOBS = 3  # jobs a round needs for its load to be measured (round_loads)
# Faster by less than this (beyond the intervals) is no reason for a less
# accurate or less simple build: on a CPU, modes differ by a few percent
# from run to run for reasons the intervals of one run do not see.
MIN_GAIN = 0.10
SAME_PSNR_DB = 3.0  # closer PSNRs (a factor 2 in squared error) are one accuracy in a tie


@dataclass(frozen=True)
class Mode:
    """One numerical method: how closely the contract is approximated."""

    precision: str = "fp32"
    fast_math: bool = False
    triangle_test: str = "watertight"

    @property
    def name(self) -> str:
        """'fp32', 'fp32+fast', 'fp64+moller', 'fp32+fast+moller', ..."""
        return "+".join([self.precision] + ["fast"] * self.fast_math +
                        ([self.triangle_test] if self.triangle_test != "watertight" else []))


ALL_MODES = tuple(Mode(p, f, t) for p, f, t in
                  itertools.product(PRECISIONS, (False, True), TRIANGLE_TESTS))


def parse_modes(text: str) -> list[Mode]:
    """'fp32,fp32+fast,fp64+moller' -> Modes; 'all' -> the 8 combinations.
    ValueError names the bad item."""
    if text.strip() == "all":
        return list(ALL_MODES)
    modes = []
    for item in text.split(","):
        parts = item.strip().split("+")
        if parts[0] not in PRECISIONS:
            raise ValueError(f"{item.strip()!r}: a mode starts with fp32 or fp64 "
                             "(e.g. fp32, fp32+fast, fp64+moller)")
        fast, test = False, "watertight"
        for part in parts[1:]:
            if part == "fast":
                fast = True
            elif part in TRIANGLE_TESTS:
                test = part
            else:
                raise ValueError(f"{item.strip()!r}: unknown part {part!r} (fast, moller or "
                                 "watertight)")
        mode = Mode(parts[0], fast, test)
        if mode not in modes:
            modes.append(mode)
    return modes


def reference_size(width: int, height: int, max_pixels: int) -> tuple[int, int]:
    """The image size the errors are measured at: the render's aspect, at
    most `max_pixels` pixels (the full size when it fits)."""
    if width * height <= max_pixels:
        return width, height
    f = math.sqrt(max_pixels / (width * height))
    h = max(1, int(height * f))
    return max(1, min(int(width * f), max_pixels // h)), h


def errors(image: np.ndarray, reference: np.ndarray, gamma: float) -> dict[str, float | None]:
    """max and mean absolute error (linear), PSNR of the displayed images
    (clamped to [0, 1]; None when they are identical: infinite), and the
    share of pixels whose 8-bit value changes in any channel."""
    diff = np.abs(image.astype(np.float64) - reference)
    changed = np.any(encode_8bit(image, gamma) != encode_8bit(reference, gamma), axis=-1)
    return {"max_abs_err": float(diff.max()), "mean_abs_err": float(diff.mean()),
            "psnr_db": _psnr(image, reference), "frac_pixels_changed": float(changed.mean())}


def _psnr(image: np.ndarray, reference: np.ndarray) -> float | None:
    """PSNR in dB of the displayed (clamped) images; None when identical."""
    mse = float(np.mean((np.clip(image, 0, 1) - np.clip(reference, 0, 1)) ** 2))
    return None if mse == 0 else 10 * math.log10(1 / mse)


def median_interval(times: Sequence[float], confidence: float = CONFIDENCE
                    ) -> tuple[float, float, float]:
    """(low, high, coverage): a confidence interval of the median time,
    the k-th smallest and k-th largest of `times` with the largest k whose
    coverage reaches `confidence`. Distribution-free: each time falls below
    the true median with probability 1/2, so the count below it is
    Binomial(n, 1/2) and the interval misses the median with probability
    2 P(count < k). With fewer times than MIN_REPEAT, the range (k = 1) and
    the lower coverage it has (3 times: 75 %)."""
    ordered = sorted(times)
    n = len(ordered)
    k = 1
    while 2 * (k + 1) <= n + 1 and _coverage(n, k + 1) >= confidence:
        k += 1
    return ordered[k - 1], ordered[n - k], _coverage(n, k)


def _coverage(n: int, k: int) -> float:
    """P(the k-th smallest of n <= the median <= the k-th largest)."""
    return 1 - 2 * sum(math.comb(n, i) for i in range(k)) / 2 ** n


MIN_REPEAT = next(n for n in itertools.count(1) if _coverage(n, 1) >= CONFIDENCE)  # 6


@dataclass(frozen=True)
class Job:
    """One row to measure: a mode's build of the scene at one sample count."""

    mode: Mode
    scene: Scene  # at full size, with the mode's numerical keys
    features: Features
    generic: bool

    @property
    def name(self) -> str:
        return self.mode.name + "+generic" * self.generic


def round_robin(jobs: Sequence[Job], repeat: int, kernel_s: Callable[[Job], float],
                progress: Callable[[str], None] = lambda message: None) -> list[list[float]]:
    """Each job's `repeat` kernel times, in alternation: one warm-up of
    every job, then round r times every job once before round r + 1 times
    any, each round starting one job further on. A machine that slows down
    or speeds up (another process, the clock) then weighs on every job
    alike, and no job always runs after the same one."""
    for job in jobs:
        kernel_s(job)  # warm: PoCL compiles at first launch
    times: list[list[float]] = [[] for _ in jobs]
    for r in range(repeat):
        progress(f"round {r + 1}/{repeat} of {len(jobs)} modes")
        for i in range(len(jobs)):
            j = (i + r) % len(jobs)
            times[j].append(kernel_s(jobs[j]))
    return times


def round_loads(times: Sequence[Sequence[float]]) -> list[float]:
    """How much slower than usual each round of round_robin's `times` ran:
    the median, over the jobs, of a job's time in the round over its median
    time. A machine busier for a round (another process) slows every job
    in it; dividing by the round's load takes that out of the times and
    leaves what tells the jobs apart. All 1 with fewer than LOAD_JOBS jobs:
    too few to tell a round's load from a job's own noise."""
    rounds = len(times[0]) if times else 0
    medians = [statistics.median(t) for t in times]
    if len(times) < LOAD_JOBS or min(medians) <= 0:
        return [1.0] * rounds
    return [statistics.median(t[r] / m for t, m in zip(times, medians, strict=True))
            for r in range(rounds)]


@dataclass(frozen=True)
class TradeoffRow:
    """One mode at one sample count on one scene, as `tradeoff` measured it;
    its fields are the row's keys in --json."""

    scene: str
    mode: str              # "fp32+fast+moller", "+generic" for the all-in build
    precision: str
    fast_math: bool
    triangle_test: str
    samples: int
    generic: bool          # every feature compiled in (--generic)
    width: int             # the size it was timed at: the scene's
    height: int
    reference_width: int   # the size its errors were measured at (reference_size)
    reference_height: int
    time_s: float          # the median kernel time, each render over its round's load
    time_low_s: float      # the interval of that median (median_interval)
    time_high_s: float
    time_confidence: float  # the interval's coverage
    raw_time_s: float      # the median of the raw times
    times_s: list[float]   # every raw time, in round order
    round_loads: list[float]  # each round's load (round_loads)
    max_abs_err: float     # against the reference at the same sample count (errors)
    mean_abs_err: float
    psnr_db: float | None  # None: identical to the reference
    frac_pixels_changed: float
    aa_psnr_db: float | None = None       # against a 16x16-sample reference (several counts)
    aa_mean_abs_err: float | None = None

    def to_json(self) -> dict:
        return plain(self)


@dataclass(frozen=True)
class Recommendation:
    """recommend()'s answer for one scene."""

    row: TradeoffRow            # the row to use
    fastest: TradeoffRow        # the fastest row reaching the target
    tied: list[TradeoffRow]     # the rows tied with the fastest, `row` among them
    most_accurate: TradeoffRow
    speedup: float              # most_accurate's time over row's
    speedup_low: float          # from the two intervals
    speedup_high: float
    apart: bool                 # row faster than most_accurate beyond noise and min_gain
    key: str                    # the PSNR that counted: "psnr_db" or "aa_psnr_db"


def measure(renderer, scene: Scene, modes: Iterable[Mode], samples: Iterable[int], repeat: int,
            max_reference_pixels: int, generic: bool = False,
            warn: Callable[[str], None] = lambda message: None,
            progress: Callable[[str], None] = lambda message: None) -> list[TradeoffRow]:
    """One row per (mode, sample count) of the static `scene`: the kernel
    times of `repeat` renders at full size (images streamed away, not
    kept), the modes timed in alternation (round_robin), each time divided
    by its round's load (round_loads), their median and its interval
    (median_interval); and the errors against the reference at
    the same sample count, both at reference_size(). With `generic`, each
    mode twice: as specialised for the scene and with every feature
    compiled in (`generic` in the row, '+generic' in its mode). With
    several sample counts, also `aa_psnr_db` against a 16x16-sample
    reference. A mode the device or the scene's scale cannot take is
    skipped with a `warn`ing."""
    samples = list(samples)
    width, height = scene.render.width, scene.render.height
    ref_w, ref_h = reference_size(width, height, max_reference_pixels)
    small = scene.with_render(width=ref_w, height=ref_h)
    progress(f"{scene.source}: reference at {ref_w}x{ref_h}")
    references = {n: render_reference(small.with_render(samples=n)) for n in samples}
    aa = render_reference(small.with_render(samples=AA_SAMPLES)) if len(samples) > 1 else None
    jobs = _jobs(renderer, scene, modes, samples, generic, warn)
    discard = lambda band, passes_band: None  # noqa: E731  (times need no image)

    def kernel_s(job: Job) -> float:
        return sum(renderer.render(job.scene, job.features, rows=discard).stage_s.values())

    progress(f"{scene.source}: {len(jobs)} modes, {repeat} rounds")
    all_times = round_robin(jobs, repeat, kernel_s, progress)
    loads = round_loads(all_times)
    rows = []
    for job, times in zip(jobs, all_times, strict=True):
        image = renderer.render(job.scene.with_render(width=ref_w, height=ref_h),
                                job.features).image
        corrected = [t / load for t, load in zip(times, loads, strict=True)]
        low, high, coverage = median_interval(corrected)
        mode, n = job.mode, job.scene.render.samples
        rows.append(TradeoffRow(
            scene=scene.source, mode=job.name, precision=mode.precision,
            fast_math=mode.fast_math, triangle_test=mode.triangle_test, samples=n,
            generic=job.generic, width=width, height=height,
            reference_width=ref_w, reference_height=ref_h,
            time_s=statistics.median(corrected), time_low_s=low, time_high_s=high,
            time_confidence=coverage, raw_time_s=statistics.median(times),
            times_s=times, round_loads=loads,
            **errors(image, references[n], scene.render.gamma),
            aa_psnr_db=_psnr(image, aa) if aa is not None else None,
            aa_mean_abs_err=float(np.mean(np.abs(image - aa))) if aa is not None else None))
    return rows


def _jobs(renderer, scene: Scene, modes: Iterable[Mode], samples: list[int], generic: bool,
          warn: Callable[[str], None]) -> list[Job]:
    """The jobs of every sample count, mode and build the device and the
    scene's scale can take, their programs built; a `warn`ing for each other."""
    jobs = []
    builds = (False, True) if generic else (False,)
    for n, mode, all_in in itertools.product(samples, modes, builds):
        full = scene.with_render(samples=n, precision=mode.precision, fast_math=mode.fast_math,
                                 triangle_test=mode.triangle_test)
        try:
            check_extent(full)
        except SceneError as exc:
            warn(f"skipped {mode.name}: {exc}")
            continue
        features = features_for(full)
        if all_in:
            features = features.generic()
        try:
            renderer.program(features)
        except UserError as exc:  # e.g. fp64 on a device without it
            warn(f"skipped {mode.name}: {exc}")
            continue
        jobs.append(Job(mode, full, features, all_in))
    return jobs


def _accuracy(row: TradeoffRow, key: str) -> float:
    value = getattr(row, key)
    return math.inf if value is None else value


def overlap(a: TradeoffRow, b: TradeoffRow, min_gain: float = 0.0) -> bool:
    """Whether two rows' time intervals overlap, each widened upward by
    `min_gain` (a share): neither is faster than the other beyond the
    noise by more than `min_gain`."""
    return (a.time_low_s <= b.time_high_s * (1 + min_gain) and
            b.time_low_s <= a.time_high_s * (1 + min_gain))


def recommend(rows: list[TradeoffRow], target_psnr: float, min_gain: float = MIN_GAIN
              ) -> Recommendation | None:
    """The row to use on one scene: of the rows whose PSNR reaches
    `target_psnr` (with several sample counts, the PSNR against the
    16x16-sample reference, the error a viewer sees), the fastest, or,
    when others tie with it (overlap(), with `min_gain`: faster by less
    than that beyond the noise is no gain), the most accurate of them,
    then the simplest build (_most_accurate_then_simplest); None when no
    row reaches the target."""
    key = "aa_psnr_db" if len({r.samples for r in rows}) > 1 else "psnr_db"
    good = [r for r in rows if _accuracy(r, key) >= target_psnr]
    if not good:
        return None
    fastest = min(good, key=lambda r: r.time_s)
    tied = [r for r in good if overlap(r, fastest, min_gain)]
    choice = _most_accurate_then_simplest(tied, key)
    # The most accurate: the best PSNR a viewer sees (to 0.1 dB: modes at one
    # sample count alias alike), then the least numerical error.
    best = max(rows, key=lambda r: (round(_accuracy(r, key), 1), _accuracy(r, "psnr_db"),
                                    -r.time_s))
    return Recommendation(choice, fastest, tied, best, _ratio(best.time_s, choice.time_s),
                          _ratio(best.time_low_s, choice.time_high_s),
                          _ratio(best.time_high_s, choice.time_low_s),
                          not overlap(choice, best, min_gain), key)


def _most_accurate_then_simplest(tied: list[TradeoffRow], key: str) -> TradeoffRow:
    """Of rows tied in time: those of the best PSNR a viewer sees (to 0.1
    dB), then of the best numerical PSNR (within SAME_PSNR_DB: float
    rounding), then the simplest build (no fast math, watertight,
    specialised), then the fastest."""
    if key != "psnr_db":
        seen = max(round(_accuracy(r, key), 1) for r in tied)
        tied = [r for r in tied if round(_accuracy(r, key), 1) == seen]
    exact = max(_accuracy(r, "psnr_db") for r in tied)
    tied = [r for r in tied if _accuracy(r, "psnr_db") >= exact - SAME_PSNR_DB]
    return max(tied, key=lambda r: (not r.fast_math, r.triangle_test == "watertight",
                                    not r.generic, -r.time_s))


def _ratio(slower: float, faster: float) -> float:
    return slower / faster if faster > 0 else math.inf


def noisy(rows: list[TradeoffRow], limit: float = NOISY) -> list[TradeoffRow]:
    """The rows whose time interval is wider than `limit` of their median."""
    return [r for r in rows if r.time_s > 0 and
            (r.time_high_s - r.time_low_s) / r.time_s > limit]


def error_key(rows: list[TradeoffRow]) -> str:
    """The error a viewer sees: against the 16x16-sample reference when
    several sample counts are measured, else against the same count's."""
    return "aa_mean_abs_err" if len({r.samples for r in rows}) > 1 else "mean_abs_err"


def pareto(rows: list[TradeoffRow], key: str = "mean_abs_err", tolerance: float = 0.01
           ) -> list[TradeoffRow]:
    """The rows no other row beats in both time and `key`'s error, fastest
    first; an error within `tolerance` (relative) of a faster row's is no
    better (modes that alias alike differ only by float noise)."""
    front, best_error = [], math.inf
    for row in sorted(rows, key=lambda r: (r.time_s, getattr(r, key))):
        if getattr(row, key) < best_error * (1 - tolerance):
            front.append(row)
            best_error = getattr(row, key)
    return front
