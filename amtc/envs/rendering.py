"""Top-down pictures of the arena for people: walls, boxes, paths, start, goal, the car, captions.

The car is drawn ``CAR_DRAWN_SCALE`` times its size (about 9 x 6 pixels at true size), with a
white line to its front, so its heading reads at a glance; the goal is a shaded disc of radius
``goal_radius`` (the success radius) with its centre marked.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from amtc.envs.car import Car
from amtc.envs.layouts import ARENA_HALF, MAP_HALF, WALL_THICKNESS, Layout

IMAGE_PIXELS = 480
_SCALE = IMAGE_PIXELS / (2 * MAP_HALF)

WALL = (70, 70, 70)
FLOOR = (245, 245, 240)
OBSTACLE = (120, 120, 130)
CAR = (200, 30, 30)
GOAL = (40, 160, 60)
GOAL_FILL = (205, 235, 205)
START = (30, 30, 30)
TEACHER_PATH = (230, 140, 20)
STUDENT_PATH = (40, 90, 210)
CAPTION_TEXT = (255, 255, 255)

CAR_DRAWN_SCALE = 2.5
"""How much larger than life the car is drawn, so that it stays visible in a 480-pixel frame."""

CAPTION_FONT_SIZE = 14


def to_pixels(x: float, y: float, extent: float = MAP_HALF) -> tuple[float, float]:
    """Image coordinates of a world point (north up) in a picture of ``|x|, |y| <= extent``."""
    scale = _SCALE if extent == MAP_HALF else IMAGE_PIXELS / (2 * extent)
    return (x + extent) * scale, (extent - y) * scale


def draw_top_down(
    layout: Layout,
    car_pose: tuple[float, float, float] | None = None,
    goal: tuple[float, float] | None = None,
    goal_radius: float = 1.0,
    start: tuple[float, float] | None = None,
    paths: Sequence[tuple[Sequence[tuple[float, float]], tuple[int, int, int]]] = (),
    *,
    extent: float = MAP_HALF,
    floor: float = ARENA_HALF,
    ball: tuple[float, float, float] | None = None,
    ball_heading: float | None = None,
) -> np.ndarray:
    """An RGB picture (480, 480, 3) uint8 of the arena (or of another world: ``|x|, |y| <= extent``
    drawn, its floor ``|x|, |y| <= floor``).

    ``paths`` is a sequence of (points, colour); ``car_pose`` is (x, y, yaw); ``ball`` (x, y,
    radius) draws a round body instead, as large as the car is drawn, and ``ball_heading`` (rad),
    for a body with a heading, a white line from its centre to its rim that way, as the car's to
    its front.
    """
    scale = IMAGE_PIXELS / (2 * extent)

    def at(x: float, y: float) -> tuple[float, float]:
        return to_pixels(x, y, extent)

    image = Image.new("RGB", (IMAGE_PIXELS, IMAGE_PIXELS), WALL)
    draw = ImageDraw.Draw(image)
    draw.rectangle([at(-floor, floor), at(floor, -floor)], FLOOR)
    for box in layout:
        half_x, half_y = box.half
        draw.rectangle([at(box.x - half_x, box.y + half_y), at(box.x + half_x, box.y - half_y)], OBSTACLE)
    if goal is not None:
        gx, gy = at(*goal)
        radius = goal_radius * scale
        draw.ellipse([gx - radius, gy - radius, gx + radius, gy + radius], fill=GOAL_FILL,
                     outline=GOAL, width=3)
        draw.line([gx - 5, gy, gx + 5, gy], fill=GOAL, width=2)
        draw.line([gx, gy - 5, gx, gy + 5], fill=GOAL, width=2)
    for points, colour in paths:
        if len(points) >= 2:
            draw.line([at(x, y) for x, y in points], fill=colour, width=2)
    if start is not None:
        sx, sy = at(*start)
        draw.rectangle([sx - 4, sy - 4, sx + 4, sy + 4], outline=START, width=2)
    if car_pose is not None:
        corners = Car.footprint(*car_pose)
        centre = corners.mean(axis=0)
        drawn = centre + CAR_DRAWN_SCALE * (corners - centre)
        draw.polygon([at(x, y) for x, y in drawn], fill=CAR, outline=START)
        front = (drawn[0] + drawn[1]) / 2
        draw.line([at(*centre), at(*front)], fill=CAPTION_TEXT, width=2)
    if ball is not None:
        bx, by = at(ball[0], ball[1])
        radius = max(ball[2] * scale * CAR_DRAWN_SCALE, 4.0)
        draw.ellipse([bx - radius, by - radius, bx + radius, by + radius], fill=CAR, outline=START)
        if ball_heading is not None:
            tip = (bx + radius * math.cos(ball_heading), by - radius * math.sin(ball_heading))
            draw.line([(bx, by), tip], fill=CAPTION_TEXT, width=2)
    return np.asarray(image, dtype=np.uint8)


def draw_caption(
    picture: np.ndarray, segments: Sequence[tuple[str, tuple[int, int, int]]]
) -> np.ndarray:
    """``picture`` with a line of (text, colour) segments written in the top wall band, where it
    hides nothing of the arena."""
    image = Image.fromarray(picture)
    draw = ImageDraw.Draw(image)
    font = ImageFont.load_default(size=CAPTION_FONT_SIZE)
    band = WALL_THICKNESS * _SCALE
    x = 8.0
    for text, colour in segments:
        draw.text((x, band / 2), text, fill=colour, font=font, anchor="lm")
        x += font.getlength(text + "   ")
    return np.asarray(image, dtype=np.uint8)


RENDER_MODES = ("rgb_array", "human")
"""The envs' render modes: the picture returned, or shown in a :class:`FrameWindow`."""


def check_render_mode(render_mode) -> None:
    """A ``ValueError`` unless ``render_mode`` is None or one of :data:`RENDER_MODES`."""
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ValueError(f"render_mode must be None or one of {RENDER_MODES}, got {render_mode!r}")


class FrameWindow:
    """``render_mode="human"``: the ``"rgb_array"`` frames shown in one matplotlib figure, replaced
    at each :meth:`show`. With an interactive backend the figure is a window, redrawn at once; with
    a non-interactive one (Agg, as in tests and on servers) the figure is only kept up to date."""

    def __init__(self, title: str):
        self.title = title
        self._figure = None
        self._image = None

    def show(self, frame: np.ndarray) -> None:
        import matplotlib.pyplot as plt  # here: only human rendering needs matplotlib

        if self._figure is None or not plt.fignum_exists(self._figure.number):
            self._figure = plt.figure(figsize=(5, 5))
            self._figure.canvas.manager.set_window_title(self.title)
            axes = self._figure.add_axes((0, 0, 1, 1))
            axes.set_axis_off()
            self._image = axes.imshow(frame)
            if self._interactive():
                self._figure.show()
        else:
            self._image.set_data(frame)
        self._figure.canvas.draw_idle()
        if self._interactive():
            self._figure.canvas.start_event_loop(0.001)

    def _interactive(self) -> bool:
        """Whether the figure's canvas belongs to a GUI (Agg's and the file backends' do not)."""
        return self._figure.canvas.required_interactive_framework is not None

    def close(self) -> None:
        """Close the window; safe to call more than once."""
        if self._figure is not None:
            import matplotlib.pyplot as plt

            plt.close(self._figure)
            self._figure = self._image = None
