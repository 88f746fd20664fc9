"""Top-down pictures of the arena for people: walls, boxes, paths, start, goal and the car."""

from __future__ import annotations

from typing import Sequence

import numpy as np
from PIL import Image, ImageDraw

from amtc.envs.car import Car
from amtc.envs.layouts import ARENA_HALF, MAP_HALF, Layout

IMAGE_PIXELS = 480
_SCALE = IMAGE_PIXELS / (2 * MAP_HALF)

WALL = (70, 70, 70)
FLOOR = (245, 245, 240)
OBSTACLE = (120, 120, 130)
CAR = (200, 30, 30)
GOAL = (40, 160, 60)
START = (30, 30, 30)
TEACHER_PATH = (230, 140, 20)
STUDENT_PATH = (40, 90, 210)


def to_pixels(x: float, y: float) -> tuple[float, float]:
    """Image coordinates of a world point (north up)."""
    return (x + MAP_HALF) * _SCALE, (MAP_HALF - y) * _SCALE


def draw_top_down(
    layout: Layout,
    car_pose: tuple[float, float, float] | None = None,
    goal: tuple[float, float] | None = None,
    goal_radius: float = 1.0,
    start: tuple[float, float] | None = None,
    paths: Sequence[tuple[Sequence[tuple[float, float]], tuple[int, int, int]]] = (),
) -> np.ndarray:
    """An RGB picture (480, 480, 3) uint8 of the arena.

    ``paths`` is a sequence of (points, colour); ``car_pose`` is (x, y, yaw).
    """
    image = Image.new("RGB", (IMAGE_PIXELS, IMAGE_PIXELS), WALL)
    draw = ImageDraw.Draw(image)
    draw.rectangle([to_pixels(-ARENA_HALF, ARENA_HALF), to_pixels(ARENA_HALF, -ARENA_HALF)], FLOOR)
    for box in layout:
        half_x, half_y = box.half
        draw.rectangle(
            [to_pixels(box.x - half_x, box.y + half_y), to_pixels(box.x + half_x, box.y - half_y)],
            OBSTACLE,
        )
    if goal is not None:
        gx, gy = to_pixels(*goal)
        radius = goal_radius * _SCALE
        draw.ellipse([gx - radius, gy - radius, gx + radius, gy + radius], outline=GOAL, width=3)
    for points, colour in paths:
        if len(points) >= 2:
            draw.line([to_pixels(x, y) for x, y in points], fill=colour, width=2)
    if start is not None:
        sx, sy = to_pixels(*start)
        draw.rectangle([sx - 4, sy - 4, sx + 4, sy + 4], outline=START, width=2)
    if car_pose is not None:
        corners = Car.footprint(*car_pose)
        draw.polygon([to_pixels(x, y) for x, y in corners], fill=CAR)
    return np.asarray(image, dtype=np.uint8)
