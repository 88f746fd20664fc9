"""Whether a goal can be driven to from a start: a flood fill over the free space the car fits in.

A 4-connected flood fill over a grid of ``REACH_CELL`` (0.25 m) cells whose centres keep
``REACH_CLEARANCE`` (the car's half width plus 0.3 m) from every wall and box. Held-out goals,
goals drawn in a user's own layout and the goals of GoalReaching-v0's ``goal_distance`` are kept
only when reachable (:func:`draw_reachable_goal`).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence

import numpy as np

from amtc.envs import layouts
from amtc.envs.car import FOOTPRINT_HALF_WIDTH
from amtc.envs.layouts import ARENA_HALF, Layout

REACH_CELL = 0.25
"""Side of a flood-fill cell (m)."""

REACH_CLEARANCE = FOOTPRINT_HALF_WIDTH + 0.3
"""Clearance a cell centre needs to count as drivable (m): the car's half width plus 0.3 m."""


def _cell_centres(cell: float) -> np.ndarray:
    count = int(round(2 * ARENA_HALF / cell))
    return -ARENA_HALF + (np.arange(count) + 0.5) * (2 * ARENA_HALF / count)


def free_cells(
    layout: Layout, clearance: float = REACH_CLEARANCE, cell: float = REACH_CELL
) -> np.ndarray:
    """bool (n, n) grid, [row = x index, column = y index]: cell centres ``clearance`` clear.

    The same distance as :func:`amtc.envs.layouts.clearance`, computed for the whole grid at once.
    """
    if not (math.isfinite(cell) and 0 < cell < ARENA_HALF):
        raise ValueError(f"cell must be in (0, {ARENA_HALF}) m, got {cell!r}")
    if not (math.isfinite(clearance) and clearance >= 0):
        raise ValueError(f"clearance must be >= 0, got {clearance!r}")
    centres = _cell_centres(cell)
    x, y = np.meshgrid(centres, centres, indexing="ij")
    distance = ARENA_HALF - np.maximum(np.abs(x), np.abs(y))
    for box in layouts.as_layout(layout):
        half_x, half_y = box.half
        dx = np.maximum(np.abs(x - box.x) - half_x, 0.0)
        dy = np.maximum(np.abs(y - box.y) - half_y, 0.0)
        distance = np.minimum(distance, np.hypot(dx, dy))
    return distance >= clearance


def is_reachable(
    layout: Layout,
    start: Sequence[float],
    goal: Sequence[float],
    *,
    clearance: float = REACH_CLEARANCE,
    cell: float = REACH_CELL,
) -> bool:
    """Whether ``goal`` (x, y) is connected to ``start`` (x, y, ...) through drivable cells.

    A breadth-first flood fill over the 4-connected grid of :func:`free_cells`. A point whose own
    cell is not drivable is unreachable.
    """
    free = free_cells(layout, clearance, cell)
    count = free.shape[0]
    size = 2 * ARENA_HALF / count

    def index(point: Sequence[float]) -> tuple[int, int] | None:
        i, j = (int(math.floor((float(v) + ARENA_HALF) / size)) for v in point[:2])
        if 0 <= i < count and 0 <= j < count and free[i, j]:
            return i, j
        return None

    source, target = index(start), index(goal)
    if source is None or target is None:
        return False
    seen = np.zeros_like(free)
    seen[source] = True
    frontier = deque([source])
    while frontier:
        i, j = frontier.popleft()
        if (i, j) == target:
            return True
        for a, b in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)):
            if 0 <= a < count and 0 <= b < count and free[a, b] and not seen[a, b]:
                seen[a, b] = True
                frontier.append((a, b))
    return False


def draw_reachable_goal(
    layout: Layout,
    rng: np.random.Generator,
    start: Sequence[float],
    margin: float,
    min_distance: float,
    max_distance: float | None = None,
) -> tuple[float, float] | None:
    """One try at a goal for ``start`` (x, y, ...): a free point ``margin`` clear from ``rng``,
    kept when it lies ``min_distance``-``max_distance`` m (None: no bound) from the start and is
    reachable from it, else None. One free-point draw whatever the outcome, so a caller that tries
    again draws the same sequence every time: the held-out cases and the env's near goals share it.
    """
    goal = layouts.sample_free_point(layout, rng, margin)
    distance = math.hypot(goal[0] - start[0], goal[1] - start[1])
    if distance < min_distance or (max_distance is not None and distance > max_distance):
        return None
    return goal if is_reachable(layout, start, goal) else None
