"""How a frame's work is cut into kernel launches: the work-group size,
the work-items one launch may have, and bands of whole tile rows sized by
the time the band before took. Plain numbers (NumPy only): the OpenCL
renderer plans its launches with them, and `info` and the memory estimate
count with the same bands."""

from __future__ import annotations

from .tiles import Tiles

# One work-group size for every launch (PoCL compiles a kernel per local
# size): measured best against the driver's choice and 8 to 128
# (docs/performance.md, "Work-group size"). Renderer(local_size=...) and
# --local-size override it.
LOCAL_SIZE = 64
MAX_BAND_PIXELS = 1 << 20     # bounds device and host memory: a band's hits and sums
# PoCL compiles a kernel once for grids of fewer than 65535 work-items (its
# "smallgrid" variant, which the warm-up launch compiles) and again for any
# wider grid, in the middle of a render: no launch on a CPU device is wider.
MAX_LAUNCH_ITEMS = 65534
# A GPU needs far wider launches to fill (65,534 items are some 2,000 warps:
# a data-centre GPU holds 132 x 64 at once): its cap is this many work-items
# per compute unit, four times what an NVIDIA SM or an AMD CU keeps resident.
GPU_ITEMS_PER_UNIT = 8192
# A band's launches (every sample pass of its pixels) are sized from the time
# per pixel that the band before measured, to about BAND_SECONDS: no launch
# runs long enough for a display GPU's watchdog (about 1-2 s) to kill it, and
# Ctrl-C, which waits for the band in flight, stops soon. The first band is
# small, as nothing is measured yet.
BAND_SECONDS = 0.25
FIRST_BAND_PIXELS = 1 << 18   # unless the renderer has measured this scene before
BAND_GROWTH = 8               # at most this factor from one band to the next


def global_size(rays: int, lanes: int, local_size: int | None = LOCAL_SIZE) -> tuple[int]:
    """Work-items for `rays` rays: one per packet, rounded up to the local
    size (to LOCAL_SIZE when the driver chooses it: the same work either way)."""
    multiple = local_size or LOCAL_SIZE
    packets = -(-rays // lanes)
    return (-(-packets // multiple) * multiple,)


def next_band(seconds: float, count: int, most: int, row: int) -> int:
    """Pixels of the next band, after one of `count` pixels took `seconds`
    of kernel time: as many as BAND_SECONDS allows at that rate, whole rows
    of tiles (`row` pixels), at most `most` and BAND_GROWTH times `count`."""
    fit = most if seconds <= 0 else int(BAND_SECONDS * count / seconds)
    return max(row, min(most, fit, BAND_GROWTH * count) // row * row)


def launch_items(gpu: bool, compute_units: int) -> int:
    """The most work-items one launch has on a device (MAX_LAUNCH_ITEMS; a
    GPU's GPU_ITEMS_PER_UNIT per compute unit, never fewer)."""
    if gpu:
        return max(MAX_LAUNCH_ITEMS, compute_units * GPU_ITEMS_PER_UNIT)
    return MAX_LAUNCH_ITEMS


def band_pixels(tiles: Tiles, lanes: int, local_size: int | None = LOCAL_SIZE,
                most_items: int = MAX_LAUNCH_ITEMS) -> int:
    """Pixels rendered per launch: whole rows of tiles (so each band is whole
    image rows), as many as fit MAX_BAND_PIXELS and a grid of `most_items`
    work-items (launch_items) of `lanes` rays each (rounded to
    `local_size`), at least one row."""
    multiple = local_size or LOCAL_SIZE
    most = min(MAX_BAND_PIXELS, most_items // multiple * multiple * lanes)
    per_row = tiles.row_pixels
    return min(tiles.padded_pixels, max(1, most // per_row) * per_row)
