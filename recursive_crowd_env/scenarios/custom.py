"""``custom``: walkers placed exactly where the caller says (replays, user experiments)."""

from __future__ import annotations

import numpy as np

from ..constants import MAX_FORWARD_SPEED, WALKER_RADIUS
from .base import (
    MAX_HALF_SIZE,
    Layout,
    Param,
    Scenario,
    check_clear,
    heading_towards,
    obstacles_check,
)

DEFAULT_MARGIN = 3.0
"""How far beyond the farthest start or goal the walls stand by default, m."""

MAX_COORDINATE = MAX_HALF_SIZE - DEFAULT_MARGIN
"""Largest |x| or |y| of a start or goal, m: the default world then still fits."""


def _points(value, values) -> str | None:
    arr = np.asarray(value, dtype=float)
    if (arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 1 or not np.all(np.isfinite(arr))
            or np.any(np.abs(arr) > MAX_COORDINATE)):
        return (f"must be a list of [x, y] points, m, every coordinate in "
                f"[{-MAX_COORDINATE:.6g}, {MAX_COORDINATE:.6g}]")
    return None


def _extent(values) -> float:
    return float(np.max(np.abs(np.concatenate([np.asarray(values["starts"], dtype=float),
                                               np.asarray(values["goals"], dtype=float)]))))


def _half_size(value, values) -> str | None:
    # Every start and goal must lie a disc's radius inside the walls.
    if value is None:
        return None
    lo = _extent(values) + WALKER_RADIUS
    problem = (f"must be in [{lo:.6g}, {MAX_HALF_SIZE:.6g}] m (every start and goal "
               f"{WALKER_RADIUS} m inside the walls)")
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        return problem
    return None if lo <= float(value) <= MAX_HALF_SIZE else problem


def _optional_vector(value, values) -> str | None:
    if value is None:
        return None
    arr = np.asarray(value, dtype=float)
    return None if arr.ndim == 1 and np.all(np.isfinite(arr)) else "must be a list of numbers"


def _speeds(value, values) -> str | None:
    # Walkers can only be commanded up to MAX_FORWARD_SPEED; one spawned faster would outrun
    # the bounded acceleration and the walls.
    if value is None:
        return None
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 1 or not np.all(np.isfinite(arr)):
        return "must be a list of numbers"
    if np.any(arr < 0) or np.any(arr > MAX_FORWARD_SPEED):
        return f"must be speeds in [0, {MAX_FORWARD_SPEED}] m/s"
    return None


def _doors(value, values) -> str | None:
    try:
        arr = np.asarray(value, dtype=float).reshape(-1, 2, 2)
    except (TypeError, ValueError):
        arr = None
    if arr is None or not np.all(np.isfinite(arr)) or np.any(np.abs(arr) > MAX_COORDINATE):
        return (f"must be a list of lines [[x0, y0], [x1, y1]], m, every coordinate in "
                f"[{-MAX_COORDINATE:.6g}, {MAX_COORDINATE:.6g}]")
    return None


class Custom(Scenario):
    """Explicit ``starts``, ``goals`` and ``speeds``; the RNG is not used.

    ``headings`` (rad) default to facing the goal; ``initial_speeds`` (m/s, along the heading)
    default to ``speeds``; ``half_size`` (m) defaults to 3 m beyond the farthest point (or
    obstacle vertex). ``obstacles``: static obstacles, each a list of ``[x, y]`` vertices (m),
    two for a wall segment, three or more for a convex polygon; no start or goal may lie within
    a walker's radius of one. ``doors``: lines ``[[x0, y0], [x1, y1]]`` (m) the benchmark
    counts walkers through (its ``throughput`` metric).
    """

    name = "custom"
    params = {
        "starts": Param([[-3.0, 0.0], [3.0, 0.0]], "start points, m", _points),
        "goals": Param([[4.0, 0.0], [-4.0, 0.0]], "goal points, m", _points),
        "speeds": Param([1.0, 1.0], "preferred speeds, m/s", _speeds),
        "headings": Param(None, "initial headings, rad", _optional_vector),
        "initial_speeds": Param(None, "speeds at reset, m/s", _speeds),
        "half_size": Param(None, "half side of the world, m", _half_size),
        "obstacles": Param([], "static obstacles, each a list of [x, y] vertices, m",
                           obstacles_check),
        "doors": Param([], "door lines [[x0, y0], [x1, y1]] for the throughput metric, m",
                       _doors),
    }

    def n_agents(self) -> int:
        return len(self.values["starts"])

    def has_obstacles(self) -> bool:
        return bool(len(self.values["obstacles"] or ()))

    def layout(self, rng):
        v = self.values
        starts = np.asarray(v["starts"], dtype=float)
        goals = np.asarray(v["goals"], dtype=float)
        n = starts.shape[0]
        for key in ("goals", "speeds", "headings", "initial_speeds"):
            if v[key] is not None and len(v[key]) != n:
                raise ValueError(f"scenario 'custom': {key!r} has {len(v[key])} entries for "
                                 f"{n} starts")
        speeds = np.asarray(v["speeds"], dtype=float)
        headings = (heading_towards(starts, goals) if v["headings"] is None
                    else np.asarray(v["headings"], dtype=float))
        initial = speeds.copy() if v["initial_speeds"] is None else np.asarray(
            v["initial_speeds"], dtype=float)
        obstacles = tuple(np.asarray(p, dtype=float) for p in v["obstacles"] or ())
        check_clear("scenario 'custom': starts", starts, obstacles)
        check_clear("scenario 'custom': goals", goals, obstacles)
        half = v["half_size"]
        if half is None:
            half = float(np.max(np.abs(np.concatenate([starts, goals, *obstacles])))) \
                + DEFAULT_MARGIN
        elif obstacles and float(np.max(np.abs(np.concatenate(obstacles)))) > float(half):
            raise ValueError(f"scenario 'custom': an obstacle reaches beyond half_size={half} m")
        doors = tuple(tuple(map(tuple, d)) for d in
                      np.asarray(v["doors"] or [], dtype=float).reshape(-1, 2, 2).tolist())
        return Layout(starts=starts, headings=headings, goals=goals, preferred_speeds=speeds,
                      initial_speeds=initial, half_size=float(half), obstacles=obstacles,
                      doors=doors)
