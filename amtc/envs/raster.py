"""The top-down occupancy map, rasterised analytically from the known geometry (no camera).

Every map is ``MAP_PIXELS x MAP_PIXELS``, north-up, over a square ``|x|, |y| <= half`` that a
:class:`Raster` names: row 0 is the northern edge (y = +half), column 0 the western edge (x = -half),
and one pixel is ``2 half / 75`` m. Pixel (row r, column c) covers ``x in [-half + p c, -half + p (c + 1)]``
and ``y in [half - p (r + 1), half - p r]`` (p the pixel size).

The car's maps are :data:`CAR`, ``half`` = ``MAP_HALF`` = 12 m (the arena and its walls, a pixel
24 / 75 = 0.32 m); the module's functions and constants (:func:`pixel_of`, :func:`draw_disc`,
:func:`obstacle_map`, :func:`segment_crosses`, :data:`PIXEL_SIZE`, :data:`CENTRES`) are that raster's.
PointMaze draws on it too; a :class:`amtc.envs.worlds.PlanarWorld` on :meth:`Raster.around` its
own extent.

- Obstacles and walls: every pixel whose cell overlaps a box or the wall band (outside the free
  rectangle).
- Car: every pixel whose centre lies within half a pixel of the car's footprint rectangle, and
  always the pixel under the car's origin, so the 0.46 x 0.30 m car never vanishes.
- Goal (and a round body): every pixel whose centre lies within the goal radius (1 m), and always
  the pixel under the goal.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from amtc.envs.car import FOOTPRINT_FRONT, FOOTPRINT_HALF_WIDTH, FOOTPRINT_REAR
from amtc.envs.layouts import ARENA_HALF, MAP_HALF, Layout

MAP_PIXELS = 75


@dataclass(frozen=True)
class Raster:
    """The ``MAP_PIXELS x MAP_PIXELS`` map of the square ``|x|, |y| <= half`` (m)."""

    half: float
    pixel_size: float = field(init=False, repr=False, compare=False)
    centres: np.ndarray = field(init=False, repr=False, compare=False)
    """Pixel centres along x for columns; along y, rows run the other way (``centres[::-1]``)."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.half) and self.half > 0):
            raise ValueError(f"a raster's half side must be a positive number of metres, got {self.half!r}")
        pixel_size = 2 * self.half / MAP_PIXELS
        object.__setattr__(self, "pixel_size", pixel_size)
        object.__setattr__(self, "centres", -self.half + (np.arange(MAP_PIXELS) + 0.5) * pixel_size)

    @classmethod
    def around(cls, half_extent: Sequence[float]) -> Raster:
        """The raster of a world whose free space is ``|x| <= hx, |y| <= hy``: the square of the
        larger half, widened by one pixel of wall band on each side."""
        return cls(float(max(half_extent)) * MAP_PIXELS / (MAP_PIXELS - 2))

    def pixel_of(self, x: float, y: float) -> tuple[int, int]:
        """(row, column) of the pixel that holds a point, clamped to the map."""
        column = int(math.floor((x + self.half) / self.pixel_size))
        row = int(math.floor((self.half - y) / self.pixel_size))
        return min(max(row, 0), MAP_PIXELS - 1), min(max(column, 0), MAP_PIXELS - 1)

    def segment_crosses(self, grid: np.ndarray, start, goal) -> bool:
        """Whether the straight segment from ``start`` (x, y, ...) to ``goal`` (x, y) passes an occupied
        pixel of ``grid`` (75, 75), sampled every quarter pixel: :func:`amtc.envs.layouts.crosses` on
        a map, to the map's resolution."""
        (x0, y0), (x1, y1) = (float(start[0]), float(start[1])), (float(goal[0]), float(goal[1]))
        samples = max(2, math.ceil(4 * math.hypot(x1 - x0, y1 - y0) / self.pixel_size) + 1)
        return any(grid[self.pixel_of(x0 + t * (x1 - x0), y0 + t * (y1 - y0))] for t in np.linspace(0.0, 1.0, samples))

    def _cell_span(self, low: float, high: float) -> slice:
        """Columns whose cells overlap the open interval (low, high) along x."""
        first = math.floor((low + self.half) / self.pixel_size + 1e-9)
        last = math.ceil((high + self.half) / self.pixel_size - 1e-9)
        return slice(max(first, 0), min(last, MAP_PIXELS))

    def obstacle_map(self, layout: Layout, free_half: Sequence[float]) -> np.ndarray:
        """(75, 75) uint8: the walls, every pixel whose cell reaches outside the free rectangle
        ``|x| <= free_half[0], |y| <= free_half[1]``, and the boxes of ``layout``."""
        grid = np.zeros((MAP_PIXELS, MAP_PIXELS), dtype=np.uint8)
        wall_x = max(self._cell_span(-self.half, -float(free_half[0])).stop, 0)
        wall_y = max(self._cell_span(-self.half, -float(free_half[1])).stop, 0)
        grid[:wall_y, :] = 1
        grid[MAP_PIXELS - wall_y:, :] = 1
        grid[:, :wall_x] = 1
        grid[:, MAP_PIXELS - wall_x:] = 1
        for box in layout:
            half_x, half_y = box.half
            columns = self._cell_span(box.x - half_x, box.x + half_x)
            flipped = self._cell_span(-(box.y + half_y), -(box.y - half_y))
            grid[flipped, columns] = 1
        return grid

    def draw_disc(self, grid: np.ndarray, x: float, y: float, radius: float) -> None:
        """Mark a disc (a goal, a round body) in ``grid`` (75, 75) in place."""
        row, column = self.pixel_of(x, y)
        reach = int(math.ceil(radius / self.pixel_size)) + 1
        rows = slice(max(row - reach, 0), min(row + reach + 1, MAP_PIXELS))
        columns = slice(max(column - reach, 0), min(column + reach + 1, MAP_PIXELS))
        dx = self.centres[columns][None, :] - x
        dy = self.centres[::-1][rows][:, None] - y
        grid[rows, columns] |= (dx * dx + dy * dy <= radius * radius).astype(np.uint8)
        grid[row, column] = 1


CAR = Raster(MAP_HALF)
"""The car's raster: the arena and its walls, ``|x|, |y| <= 12`` m."""
PIXEL_SIZE = CAR.pixel_size
CENTRES = CAR.centres
"""Pixel centres along x for columns; along y, rows run the other way (``CENTRES[::-1]``)."""


def pixel_of(x: float, y: float) -> tuple[int, int]:
    """(row, column) of the car's map pixel that holds a point, clamped to the map."""
    return CAR.pixel_of(x, y)


def segment_crosses(grid: np.ndarray, start, goal) -> bool:
    """:meth:`Raster.segment_crosses` on the car's raster."""
    return CAR.segment_crosses(grid, start, goal)


def obstacle_map(layout: Layout) -> np.ndarray:
    """(75, 75) uint8 on the car's raster: the arena's walls (outside ``|x|, |y| <= 11`` m) and boxes."""
    return CAR.obstacle_map(layout, (ARENA_HALF, ARENA_HALF))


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
    """Mark a disc (the goal) in ``grid`` (75, 75) in place, on the car's raster."""
    CAR.draw_disc(grid, x, y, radius)
