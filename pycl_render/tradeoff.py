"""Speed against accuracy on a user's own scene: every numerical mode
(precision, fast math, triangle test) and sample count, timed at full
resolution and held against the float64 reference, with a recommendation.

The reference is brute force (every ray against every primitive), so errors
are measured at a reduced resolution (`reference_size`); times are not.
"""

from __future__ import annotations

import itertools
import math
import statistics
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from .errors import SceneError, UserError
from .features import features_for
from .image import encode_8bit
from .reference import render_reference
from .scene import PRECISIONS, TRIANGLE_TESTS, Scene, check_extent

AA_SAMPLES = 256  # the 16x16-sample reference that shows the aliasing error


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


def measure(renderer, scene: Scene, modes: Iterable[Mode], samples: Iterable[int], repeat: int,
            max_reference_pixels: int, generic: bool = False,
            warn: Callable[[str], None] = lambda message: None,
            progress: Callable[[str], None] = lambda message: None) -> list[dict]:
    """One row per (mode, sample count) of the static `scene`: the median
    kernel time over `repeat` renders at full size (images streamed away,
    not kept) and the errors against the reference at the same sample
    count, both at reference_size(); with `generic`, each mode twice: as
    specialised for the scene and with every feature compiled in (`generic`
    in the row, '+generic' in its mode). With several sample counts, also
    `aa_psnr_db` against a 16x16-sample reference. A mode the device or
    the scene's scale cannot take is skipped with a `warn`ing."""
    samples = list(samples)
    width, height = scene.render.width, scene.render.height
    ref_w, ref_h = reference_size(width, height, max_reference_pixels)
    small = scene.with_render(width=ref_w, height=ref_h)
    progress(f"{scene.source}: reference at {ref_w}x{ref_h}")
    references = {n: render_reference(small.with_render(samples=n)) for n in samples}
    aa = render_reference(small.with_render(samples=AA_SAMPLES)) if len(samples) > 1 else None
    rows = []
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
        progress(f"{scene.source}: {mode.name}{' generic' * all_in}, {n} spp")
        discard = lambda band: None  # noqa: E731  (times need no image)
        renderer.render(full, features, rows=discard)  # warm: PoCL compiles at first launch
        times = [sum(renderer.render(full, features, rows=discard).stage_s.values())
                 for _ in range(repeat)]
        image = renderer.render(full.with_render(width=ref_w, height=ref_h), features).image
        row = {"scene": scene.source, "mode": mode.name + "+generic" * all_in,
               "precision": mode.precision, "fast_math": mode.fast_math,
               "triangle_test": mode.triangle_test, "samples": n, "generic": all_in,
               "width": width, "height": height, "reference_width": ref_w,
               "reference_height": ref_h,
               "time_s": statistics.median(times),
               **errors(image, references[n], scene.render.gamma),
               "aa_psnr_db": _psnr(image, aa) if aa is not None else None,
               "aa_mean_abs_err": float(np.mean(np.abs(image - aa))) if aa is not None else None}
        rows.append(row)
    return rows


def _accuracy(row: dict, key: str) -> float:
    value = row[key]
    return math.inf if value is None else value


def recommend(rows: list[dict], target_psnr: float) -> dict | None:
    """The fastest row of one scene whose PSNR reaches `target_psnr` (with
    several sample counts, the PSNR against the 16x16-sample reference, the
    error a viewer sees), and its speed-up over the most accurate row:
    {"row", "most_accurate", "speedup"}; None when no row reaches it."""
    key = "aa_psnr_db" if len({r["samples"] for r in rows}) > 1 else "psnr_db"
    good = [r for r in rows if _accuracy(r, key) >= target_psnr]
    if not good:
        return None
    fastest = min(good, key=lambda r: r["time_s"])
    # The most accurate: the best PSNR a viewer sees (to 0.1 dB: modes at one
    # sample count alias alike), then the least numerical error.
    best = max(rows, key=lambda r: (round(_accuracy(r, key), 1), _accuracy(r, "psnr_db"),
                                    -r["time_s"]))
    speedup = best["time_s"] / fastest["time_s"] if fastest["time_s"] > 0 else math.inf
    return {"row": fastest, "most_accurate": best, "speedup": speedup, "key": key}


def error_key(rows: list[dict]) -> str:
    """The error a viewer sees: against the 16x16-sample reference when
    several sample counts are measured, else against the same count's."""
    return "aa_mean_abs_err" if len({r["samples"] for r in rows}) > 1 else "mean_abs_err"


def pareto(rows: list[dict], key: str = "mean_abs_err", tolerance: float = 0.01) -> list[dict]:
    """The rows no other row beats in both time and `key`'s error, fastest
    first; an error within `tolerance` (relative) of a faster row's is no
    better (modes that alias alike differ only by float noise)."""
    front, best_error = [], math.inf
    for row in sorted(rows, key=lambda r: (r["time_s"], r[key])):
        if row[key] < best_error * (1 - tolerance):
            front.append(row)
            best_error = row[key]
    return front
