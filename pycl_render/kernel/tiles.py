"""The order of primary rays: the host's side of pr_tile_pixel in kernels/render.cl."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..constants import TILE_WIDTH


@dataclass(frozen=True)
class Tiles:
    """Tiles of tile_width x (tile_pixels / tile_width) pixels, row by row
    over the image padded to whole tiles: the lanes of a primary-ray
    work-item's packets, or in the rays path a work-group's rays (the
    kernels get the same sizes as PR_TILE_W and PR_TILE_PIXELS, from
    Features)."""

    width: int
    height: int
    tile_pixels: int
    tile_width: int = TILE_WIDTH

    @property
    def shape(self) -> tuple[int, int]:
        return self.tile_width, self.tile_pixels // self.tile_width

    @property
    def padded_pixels(self) -> int:
        tw, th = self.shape
        return -(-self.width // tw) * tw * -(-self.height // th) * th

    def pixel_order(self) -> np.ndarray:
        """Row-major indices of the image's pixels, in tile order (padding left out)."""
        tw, th = self.shape
        index = np.arange(self.padded_pixels)
        tile, lane = np.divmod(index, self.tile_pixels)
        tile_y, tile_x = np.divmod(tile, -(-self.width // tw))
        px, py = tile_x * tw + lane % tw, tile_y * th + lane // tw
        inside = (px < self.width) & (py < self.height)
        return (py * self.width + px)[inside]

    @property
    def row_pixels(self) -> int:
        """Pixels of one row of tiles: the padded width times the tile height."""
        tw, th = self.shape
        return -(-self.width // tw) * tw * th

    def to_rows(self, values: np.ndarray, tile_row: int = 0) -> np.ndarray:
        """(k * row_pixels, C) values in tile order, the k rows of tiles from
        `tile_row` on -> those image rows, (rows, width, C), padding cropped."""
        tw, th = self.shape
        tiles_x = -(-self.width // tw)
        k = len(values) // self.row_pixels
        grid = values.reshape(k, tiles_x, th, tw, -1).transpose(0, 2, 1, 3, 4)
        rows = min(k * th, self.height - tile_row * th)
        return grid.reshape(k * th, tiles_x * tw, -1)[:rows, : self.width]

    def to_image(self, values: np.ndarray) -> np.ndarray:
        """(padded_pixels, C) values in tile order -> (height, width, C)."""
        return self.to_rows(values)
