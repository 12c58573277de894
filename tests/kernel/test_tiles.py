"""The host's tile order is the kernels' (pr_tile_pixel in kernels/render.cl)."""

from __future__ import annotations

import numpy as np
import pytest

from pycl_render.kernel.tiles import Tiles


@pytest.mark.parametrize("width,height,lanes,tile_width", [(7, 5, 16, 4), (16, 8, 16, 4),
                                                           (9, 3, 8, 4), (1, 1, 8, 4),
                                                           (13, 6, 16, 8), (5, 9, 8, 2),
                                                           (13, 6, 32, 4), (9, 10, 64, 8)])
def test_tile_order_round_trips(width, height, lanes, tile_width):
    tiles = Tiles(width, height, lanes, tile_width)
    order = tiles.pixel_order()
    assert sorted(order.tolist()) == list(range(width * height))
    # Lay each pixel's own index out in tile order (padding as -1): to_image
    # must give back the row-major image.
    padded = np.full(tiles.padded_pixels, -1)
    inside = np.ones(tiles.padded_pixels, bool)
    tw, th = tiles.shape
    assert (tw, th) == (tile_width, lanes // tile_width)
    for i in range(tiles.padded_pixels):  # the mapping of pr_tile_pixel, one sample at a time
        tile, lane = divmod(i, lanes)
        ty, tx = divmod(tile, -(-width // tw))
        px, py = tx * tw + lane % tw, ty * th + lane // tw
        if px < width and py < height:
            padded[i] = py * width + px
        else:
            inside[i] = False
    assert np.array_equal(padded[inside], order)
    image = tiles.to_image(padded[:, None])[..., 0]
    assert np.array_equal(image, np.arange(width * height).reshape(height, width))
