"""The top-down occupancy map, rasterised analytically from the known geometry (no camera).

The map is ``MAP_PIXELS x MAP_PIXELS`` and covers the square ``|x|, |y| <= MAP_HALF`` (the arena
and its walls), north-up: row 0 is the northern edge (y = +12 m), column 0 the western edge
(x = -12 m). One pixel is ``PIXEL_SIZE`` = 24 / 75 = 0.32 m. Pixel (row r, column c) covers
``x in [-12 + 0.32 c, -12 + 0.32 (c + 1)]`` and ``y in [12 - 0.32 (r + 1), 12 - 0.32 r]``.

- Obstacles and walls: every pixel whose cell overlaps a box or the wall band.
- Car: every pixel whose centre lies within half a pixel of the car's footprint rectangle, and
  always the pixel under the car's origin, so the 0.46 x 0.30 m car never vanishes.
- Goal: every pixel whose centre lies within the goal radius (1 m), and always the pixel under
  the goal.
"""

from __future__ import annotations

import math

import numpy as np

from amtc.envs.car import FOOTPRINT_FRONT, FOOTPRINT_HALF_WIDTH, FOOTPRINT_REAR
from amtc.envs.layouts import ARENA_HALF, MAP_HALF, Layout

MAP_PIXELS = 75
PIXEL_SIZE = 2 * MAP_HALF / MAP_PIXELS
CENTRES = -MAP_HALF + (np.arange(MAP_PIXELS) + 0.5) * PIXEL_SIZE
"""Pixel centres along x for columns; along y, rows run the other way (``CENTRES[::-1]``)."""


def pixel_of(x: float, y: float) -> tuple[int, int]:
    """(row, column) of the pixel that holds a point, clamped to the map."""
    column = int(math.floor((x + MAP_HALF) / PIXEL_SIZE))
    row = int(math.floor((MAP_HALF - y) / PIXEL_SIZE))
    return min(max(row, 0), MAP_PIXELS - 1), min(max(column, 0), MAP_PIXELS - 1)


def segment_crosses(grid: np.ndarray, start, goal) -> bool:
    """Whether the straight segment from ``start`` (x, y, ...) to ``goal`` (x, y) passes an occupied
    pixel of ``grid`` (75, 75), sampled every quarter pixel: :func:`amtc.envs.layouts.crosses` on a
    map, to the map's resolution."""
    (x0, y0), (x1, y1) = (float(start[0]), float(start[1])), (float(goal[0]), float(goal[1]))
    samples = max(2, math.ceil(4 * math.hypot(x1 - x0, y1 - y0) / PIXEL_SIZE) + 1)
    return any(grid[pixel_of(x0 + t * (x1 - x0), y0 + t * (y1 - y0))] for t in np.linspace(0.0, 1.0, samples))


def _cell_span(low: float, high: float) -> slice:
    """Columns whose cells overlap the open interval (low, high) along x."""
    first = math.floor((low + MAP_HALF) / PIXEL_SIZE + 1e-9)
    last = math.ceil((high + MAP_HALF) / PIXEL_SIZE - 1e-9)
    return slice(max(first, 0), min(last, MAP_PIXELS))


def obstacle_map(layout: Layout) -> np.ndarray:
    """(75, 75) uint8: walls and boxes."""
    grid = np.zeros((MAP_PIXELS, MAP_PIXELS), dtype=np.uint8)
    wall = _cell_span(-MAP_HALF, -ARENA_HALF).stop
    grid[:wall, :] = 1
    grid[-wall:, :] = 1
    grid[:, :wall] = 1
    grid[:, -wall:] = 1
    for box in layout:
        half_x, half_y = box.half
        columns = _cell_span(box.x - half_x, box.x + half_x)
        flipped = _cell_span(-(box.y + half_y), -(box.y - half_y))
        grid[flipped, columns] = 1
    return grid


_CAR_REACH = math.hypot(FOOTPRINT_FRONT, FOOTPRINT_HALF_WIDTH) + PIXEL_SIZE
_CAR_WINDOW = 2 * int(math.ceil(_CAR_REACH / PIXEL_SIZE)) + 1
_ROW_CENTRES = CENTRES[::-1].copy()
_CAR_MID = (FOOTPRINT_FRONT - FOOTPRINT_REAR) / 2
_CAR_HALF_LENGTH = (FOOTPRINT_FRONT + FOOTPRINT_REAR) / 2 + PIXEL_SIZE / 2
_CAR_HALF_WIDTH = FOOTPRINT_HALF_WIDTH + PIXEL_SIZE / 2


def _window(index: int, size: int) -> int:
    """First index of a ``size``-wide window centred on ``index``, kept inside the map."""
    return min(max(index - size // 2, 0), MAP_PIXELS - size)


def draw_car(grid: np.ndarray, x: float, y: float, yaw: float) -> None:
    """Mark the car's footprint in ``grid`` (75, 75) in place."""
    row, column = pixel_of(x, y)
    r0, c0 = _window(row, _CAR_WINDOW), _window(column, _CAR_WINDOW)
    dx = CENTRES[c0 : c0 + _CAR_WINDOW] - x
    dy = _ROW_CENTRES[r0 : r0 + _CAR_WINDOW] - y
    c, s = math.cos(yaw), math.sin(yaw)
    forward = np.add.outer(s * dy, c * dx - _CAR_MID)
    lateral = np.add.outer(c * dy, -s * dx)
    inside = (np.abs(forward) <= _CAR_HALF_LENGTH) & (np.abs(lateral) <= _CAR_HALF_WIDTH)
    grid[r0 : r0 + _CAR_WINDOW, c0 : c0 + _CAR_WINDOW] |= inside
    grid[row, column] = 1


def draw_disc(grid: np.ndarray, x: float, y: float, radius: float) -> None:
    """Mark a disc (the goal) in ``grid`` (75, 75) in place."""
    row, column = pixel_of(x, y)
    reach = int(math.ceil(radius / PIXEL_SIZE)) + 1
    rows = slice(max(row - reach, 0), min(row + reach + 1, MAP_PIXELS))
    columns = slice(max(column - reach, 0), min(column + reach + 1, MAP_PIXELS))
    dx = CENTRES[columns][None, :] - x
    dy = CENTRES[::-1][rows][:, None] - y
    grid[rows, columns] |= (dx * dx + dy * dy <= radius * radius).astype(np.uint8)
    grid[row, column] = 1
