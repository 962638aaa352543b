"""Building blocks of the scenarios with walls: wall boxes and blocks of walkers in lanes."""

from __future__ import annotations

import math

import numpy as np

from ..constants import WALKER_RADIUS
from .base import DEFAULT_SPEEDS, Param, Scenario, speed_range

WALL_THICKNESS = 0.2
"""Thickness of the scenarios' walls, m."""

SPACING = 0.75
"""Distance between neighbouring starts in a block of walkers, along and across, m (a gap of
0.25 m between discs)."""

SIDE_CLEARANCE = WALKER_RADIUS + 0.15
"""Least distance from a start to a wall beside it, m."""

JITTER = 0.05
"""Largest random shift of a start in each axis, m (kept small, so no two discs touch)."""


class WalledScenario(Scenario):
    """A scenario with walls and a ``n_agents`` parameter: what the four walled scenarios share."""

    def n_agents(self) -> int:
        return int(self.values["n_agents"])

    def has_obstacles(self) -> bool:
        return True


def speed_param() -> Param:
    """The ``speed_range`` parameter of the walled scenarios."""
    return Param(DEFAULT_SPEEDS, "each walker's speed is drawn from it, m/s", speed_range())


def box(x0: float, y0: float, x1: float, y1: float) -> list[list[float]]:
    """The rectangle ``[x0, x1] x [y0, y1]`` (m) as a counter-clockwise vertex list."""
    return [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]


def rows_across(width: float) -> int:
    """How many starts fit side by side across a passage ``width`` m wide (at least one)."""
    return max(1, int(math.floor((width - 2 * SIDE_CLEARANCE) / SPACING + 1e-9)) + 1)


def block_depth(k: int, width: float) -> float:
    """How deep (m, along the passage) a block of ``k`` walkers in :func:`block` is."""
    return SPACING * (math.ceil(k / rows_across(width)) - 1) if k else 0.0


def block(rng: np.random.Generator, k: int, width: float) -> np.ndarray:
    """(k, 2) starts of ``k`` walkers as ``(along, across)`` offsets (m): rows of
    :func:`rows_across` walkers centred across a passage ``width`` m wide, row 0 at along 0
    and the next ones behind it (negative along), each shifted by up to :data:`JITTER`; the
    walkers' slots are shuffled."""
    per_row = rows_across(width)
    slots = np.arange(k)
    column, row = np.divmod(slots, per_row)
    in_row = np.minimum(per_row, k - column * per_row)
    span = SPACING * (in_row - 1)
    across = -span / 2 + SPACING * row
    along = -SPACING * column
    out = np.stack([along, across], axis=1) + rng.uniform(-JITTER, JITTER, (k, 2))
    return out[rng.permutation(k)]


def split(n: int, parts: int) -> list[int]:
    """``n`` walkers in ``parts`` groups, the first ones one larger."""
    return [n // parts + (1 if i < n % parts else 0) for i in range(parts)]
