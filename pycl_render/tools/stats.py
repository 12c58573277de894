"""The figures `bench` and `profile` report: medians of seconds, ray
throughput per stage, and the name of the kernel path that ran."""

from __future__ import annotations

import dataclasses
import statistics
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Throughput:
    """Millions of rays a second: primary rays per second of the primary
    stage, shadow rays per second of shading, and all rays per second of
    both."""

    primary: float
    shadow: float
    total: float


def plain(result, omit_none: tuple[str, ...] = (), omit: tuple[str, ...] = ()
          ) -> dict[str, Any]:
    """A result dataclass as the JSON object the commands write: nested
    dataclasses as objects, the fields named in `omit_none` left out where
    None (sections a run did not measure), those in `omit` left out (and
    not copied)."""
    out = dataclasses.asdict(dataclasses.replace(result, **dict.fromkeys(omit)))
    for name in omit:
        del out[name]
    for name in omit_none:
        if out.get(name) is None:
            out.pop(name, None)
    return out


def median(values) -> float:
    """The median of seconds (or any numbers), as a float."""
    return float(statistics.median(values))


def path_text(kernels: str, lanes: int, ray_bvh: str | None = None) -> str:
    """How `bench` and `profile` name the kernel path that ran: "packets
    (8 rays a work-item)", "rays (1 ray a work-item, binary tree)"."""
    tree = f", {ray_bvh or 'binary'} tree" if kernels == "rays" else ""
    return f"{kernels} ({lanes} {'ray' if lanes == 1 else 'rays'} a work-item{tree})"


def mrays_per_s(rays: dict[str, int], primary_s: float, shade_s: float,
                total_s: float) -> Throughput:
    """Ray throughput of a render's stage times: primary rays per second of
    the primary stage, shadow rays per second of shading, all per total."""
    def rate(n: int, seconds: float) -> float:
        return n / seconds / 1e6 if n and seconds > 0 else 0.0

    return Throughput(rate(rays["primary"], primary_s), rate(rays["shadow"], shade_s),
                      rate(rays["primary"] + rays["shadow"], total_s))
