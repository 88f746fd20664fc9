"""Obstacle layouts of the arena: boxes, the random sampler, the racetrack, free-space queries.

All geometry is in metres in the world frame (x east, y north). The free space of the arena is
``|x|, |y| < ARENA_HALF``; walls fill the band out to ``MAP_HALF``. Obstacles are axis-aligned
boxes standing on the floor.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

ARENA_HALF = 11.0
"""Half-width of the free space enclosed by the walls (m)."""

WALL_THICKNESS = 1.0
MAP_HALF = ARENA_HALF + WALL_THICKNESS
"""Half-width of the square the occupancy map covers: the arena and its walls (m)."""


@dataclass(frozen=True)
class Box:
    """An axis-aligned obstacle: centre (x, y) and full side lengths (m)."""

    x: float
    y: float
    size_x: float = 2.0
    size_y: float = 2.0

    def __post_init__(self) -> None:
        values = (self.x, self.y, self.size_x, self.size_y)
        if not all(np.isfinite(v) for v in values):
            raise ValueError(f"Box has a non-finite value: {self}")
        if self.size_x <= 0 or self.size_y <= 0:
            raise ValueError(f"Box sizes must be positive, got {self.size_x} x {self.size_y}")

    @property
    def half(self) -> tuple[float, float]:
        return self.size_x / 2, self.size_y / 2

    def distance(self, x: float, y: float) -> float:
        """Euclidean distance from a point to the box (0 inside)."""
        dx = max(abs(x - self.x) - self.size_x / 2, 0.0)
        dy = max(abs(y - self.y) - self.size_y / 2, 0.0)
        return float(np.hypot(dx, dy))

    def gap_to(self, other: Box) -> float:
        """Largest axis gap between two boxes (negative when they overlap)."""
        gx = abs(self.x - other.x) - (self.size_x + other.size_x) / 2
        gy = abs(self.y - other.y) - (self.size_y + other.size_y) / 2
        return max(gx, gy)

    def wall_gap(self) -> float:
        """Distance from the box to the nearest wall (negative when it pokes into one)."""
        return ARENA_HALF - max(abs(self.x) + self.size_x / 2, abs(self.y) + self.size_y / 2)


Layout = tuple[Box, ...]


@dataclass(frozen=True)
class RandomLayout:
    """Sampler of ``n_boxes`` boxes placed uniformly in the arena.

    Boxes keep at least ``gap`` metres from each other and from the walls, so every corridor is
    wider than the car and the free space stays connected: any free point can reach any other.
    """

    n_boxes: int = 5
    size: float = 2.0
    gap: float = 1.5
    max_tries: int = 10_000

    def __post_init__(self) -> None:
        if self.n_boxes < 0:
            raise ValueError(f"n_boxes must be >= 0, got {self.n_boxes}")
        if not 0 < self.size < ARENA_HALF:
            raise ValueError(f"size must be in (0, {ARENA_HALF}), got {self.size}")
        if self.gap < 0:
            raise ValueError(f"gap must be >= 0, got {self.gap}")
        if self.n_boxes > 0 and ARENA_HALF - self.gap - self.size / 2 < 0:
            raise ValueError(
                f"gap {self.gap} m (boxes keep it from the walls too) leaves no room for a "
                f"{self.size} m box in the {2 * ARENA_HALF:g} m arena; lower gap"
            )

    def sample(self, rng: np.random.Generator) -> Layout:
        limit = ARENA_HALF - self.gap - self.size / 2
        boxes: list[Box] = []
        for _ in range(self.max_tries):
            if len(boxes) == self.n_boxes:
                return tuple(boxes)
            x, y = rng.uniform(-limit, limit, size=2)
            box = Box(float(x), float(y), self.size, self.size)
            if all(box.gap_to(other) >= self.gap for other in boxes):
                boxes.append(box)
        raise ValueError(
            f"could not place {self.n_boxes} boxes of {self.size} m with gap {self.gap} m "
            f"in {self.max_tries} tries; lower n_boxes or gap"
        )


def racetrack() -> Layout:
    """A fixed loop track, held out from training: a 10 x 10 m island inside the walls.

    The corridor around the island is 6 m wide; a 2 x 2 m chicane box on each straight leaves
    gaps of 2 m either side (north, east) or 1 m and 3 m (south, west).
    """
    island = Box(0.0, 0.0, 10.0, 10.0)
    chicanes = (Box(0.0, 8.0), Box(0.0, -7.0), Box(8.0, 0.0), Box(-7.0, 0.0))
    return (island, *chicanes)


EMPTY: Layout = ()


def as_layout(boxes: Iterable[Box | Sequence[float]]) -> Layout:
    """A user-given layout: ``Box`` objects or ``(x, y)`` / ``(x, y, size_x, size_y)`` tuples."""
    layout = []
    for item in boxes:
        if isinstance(item, Box):
            box = item
        else:
            values = tuple(float(v) for v in item)
            if len(values) not in (2, 4):
                raise ValueError(f"a box is (x, y) or (x, y, size_x, size_y), got {item!r}")
            box = Box(*values)
        if box.wall_gap() < 0:
            raise ValueError(f"{box} reaches outside the arena |x|, |y| < {ARENA_HALF}")
        layout.append(box)
    return tuple(layout)


def clearance(layout: Layout, x: float, y: float) -> float:
    """Distance from a point to the nearest wall or obstacle (negative outside the arena)."""
    wall = ARENA_HALF - max(abs(x), abs(y))
    return min([wall, *(box.distance(x, y) for box in layout)])


def crosses(layout: Layout, start: Sequence[float], goal: Sequence[float]) -> bool:
    """Whether the straight segment from ``start`` (x, y, ...) to ``goal`` (x, y) passes through a box
    of ``layout``: the goal lies behind an obstacle, so driving straight at it fails."""
    (x0, y0), (x1, y1) = (float(start[0]), float(start[1])), (float(goal[0]), float(goal[1]))
    for box in layout:
        low, high = 0.0, 1.0
        for origin, delta, centre, half in ((x0, x1 - x0, box.x, box.size_x / 2), (y0, y1 - y0, box.y, box.size_y / 2)):
            if delta == 0.0:
                if abs(origin - centre) > half:
                    low, high = 1.0, 0.0
                continue
            t0, t1 = sorted(((centre - half - origin) / delta, (centre + half - origin) / delta))
            low, high = max(low, t0), min(high, t1)
        if low <= high:
            return True
    return False


def sample_free_point(
    layout: Layout,
    rng: np.random.Generator,
    margin: float,
    max_tries: int = 10_000,
) -> tuple[float, float]:
    """A point drawn uniformly from the free space that keeps ``margin`` metres clear."""
    limit = ARENA_HALF - margin
    if limit <= 0:
        raise ValueError(f"margin {margin} leaves no free space in the arena")
    for _ in range(max_tries):
        x, y = (float(v) for v in rng.uniform(-limit, limit, size=2))
        if clearance(layout, x, y) >= margin:
            return x, y
    raise ValueError(f"no free point with margin {margin} m found in {max_tries} tries")
