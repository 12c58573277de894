"""The order of primary rays: the host's side of pr_tile_pixel in kernels/render.cl."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .constants import TILE_WIDTH


@dataclass(frozen=True)
class Tiles:
    """Packets are tiles of tile_width x (lanes / tile_width) pixels, tiles
    row by row over the image padded to whole tiles (the kernels get the same
    tile_width as PR_TILE_W, from Features)."""

    width: int
    height: int
    lanes: int
    tile_width: int = TILE_WIDTH

    @property
    def shape(self) -> tuple[int, int]:
        return self.tile_width, self.lanes // self.tile_width

    @property
    def padded_pixels(self) -> int:
        tw, th = self.shape
        return -(-self.width // tw) * tw * -(-self.height // th) * th

    def pixel_order(self) -> np.ndarray:
        """Row-major indices of the image's pixels, in tile order (padding left out)."""
        tw, th = self.shape
        index = np.arange(self.padded_pixels)
        tile, lane = np.divmod(index, self.lanes)
        tile_y, tile_x = np.divmod(tile, -(-self.width // tw))
        px, py = tile_x * tw + lane % tw, tile_y * th + lane // tw
        inside = (px < self.width) & (py < self.height)
        return (py * self.width + px)[inside]

    def to_image(self, values: np.ndarray) -> np.ndarray:
        """(padded_pixels, C) values in tile order -> (height, width, C)."""
        tw, th = self.shape
        tiles_x, tiles_y = -(-self.width // tw), -(-self.height // th)
        grid = values.reshape(tiles_y, tiles_x, th, tw, -1).transpose(0, 2, 1, 3, 4)
        return grid.reshape(tiles_y * th, tiles_x * tw, -1)[: self.height, : self.width]
