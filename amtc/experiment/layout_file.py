"""A user's own obstacle layout, read from a YAML file, for ``python -m amtc.evaluate --layout``.

The file holds a list of boxes, each a mapping of its centre and full side lengths in metres::

    - {x: -4.0, y: 3.0, size_x: 2.0, size_y: 6.0}
    - {x: 5.0, y: -5.0, size_x: 3.0, size_y: 1.0}

``[]`` is the empty arena. Every box must lie inside the arena (``|x|, |y| < 11`` m, clear of the
walls); boxes may touch or overlap each other.
"""

from __future__ import annotations

import math
from pathlib import Path

from amtc.envs.layouts import ARENA_HALF, Box, Layout
from amtc.runs.config import parse_yaml
from amtc.runs.files import UserError
from amtc.runs.sections import ConfigError

BOX_KEYS = ("x", "y", "size_x", "size_y")


class LayoutFileError(UserError, ValueError):
    """A layout file that is missing, unreadable or describes no usable layout."""


def _box(item, number: int, path: Path) -> Box:
    where = f"layout file {path}, box {number}"
    if not isinstance(item, dict):
        raise LayoutFileError(f"{where}: expected a mapping with keys {', '.join(BOX_KEYS)}, got {item!r}")
    missing = [key for key in BOX_KEYS if key not in item]
    unknown = sorted(str(key) for key in item if key not in BOX_KEYS)
    if missing or unknown:
        raise LayoutFileError(f"{where}: missing keys {missing}, unknown keys {unknown}; "
                         f"a box has exactly {', '.join(BOX_KEYS)}")
    for key in BOX_KEYS:
        value = item[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise LayoutFileError(f"{where}: {key} must be a finite number of metres, got {value!r}")
    if item["size_x"] <= 0 or item["size_y"] <= 0:
        raise LayoutFileError(f"{where}: size_x and size_y must be positive, got "
                         f"{item['size_x']!r} x {item['size_y']!r}")
    box = Box(*(float(item[key]) for key in BOX_KEYS))
    if box.wall_gap() < 0:
        raise LayoutFileError(f"{where} ({', '.join(f'{k}={item[k]}' for k in BOX_KEYS)}) reaches outside "
                         f"the arena: every box must lie within |x|, |y| <= {ARENA_HALF} m, clear of "
                         f"the walls")
    return box


def read_layout(path: str | Path) -> Layout:
    """The boxes of a layout file; a :class:`LayoutFileError` naming the file and the box when it
    is wrong."""
    path = Path(path)
    if not path.is_file():
        raise LayoutFileError(f"layout file not found: {path}")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise LayoutFileError(f"layout file {path} cannot be read: {error}") from error
    try:
        data = parse_yaml(text, f"layout file {path}")
    except ConfigError as error:
        raise LayoutFileError(str(error)) from error
    if not isinstance(data, list):
        raise LayoutFileError(f"layout file {path} must hold a list of boxes ({', '.join(BOX_KEYS)}), "
                         f"or [] for the empty arena; got {type(data).__name__}")
    return tuple(_box(item, number, path) for number, item in enumerate(data, start=1))
