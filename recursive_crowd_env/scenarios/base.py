"""What a scenario is: a seeded layout of walkers (starts, headings, goals, speeds)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from ..constants import WALKER_RADIUS
from ..obstacles import MAX_OBSTACLES, ObstacleMap, polygon_problem

DEFAULT_SPEEDS = (0.8, 1.0)
"""Default range of preferred speeds, m/s: an unhurried walk. With the paper's 2.5 m sensing
radius two such walkers meeting head-on have about 1.2 s between first sight and contact,
enough for a person (or a reference agent) to swerve; at 1.3 m/s each they would have 0.8 s."""


@dataclass(frozen=True)
class Layout:
    """Initial conditions of one episode. Lengths in m, angles in rad, speeds in m/s.

    ``initial_speeds`` is the speed along the initial heading at reset (walkers enter already
    walking, as the paper's performers did); ``half_size`` the half side of the walled world.
    ``obstacles``: static obstacles inside it, each a list of vertices (m; two for a wall
    segment, more for a convex polygon, :mod:`~recursive_crowd_env.obstacles`); ``doors``:
    lines ``((x0, y0), (x1, y1))`` (m) through which the benchmark counts the walkers passing.
    """

    starts: np.ndarray
    headings: np.ndarray
    goals: np.ndarray
    preferred_speeds: np.ndarray
    initial_speeds: np.ndarray
    half_size: float
    roles: tuple[str, ...] = ()
    obstacles: tuple = ()
    doors: tuple = ()

    @property
    def n_agents(self) -> int:
        return int(self.starts.shape[0])


MAX_HALF_SIZE = 250.0
"""Largest half side of a scenario's world, m. Every parameter's bounds keep the world within
it, so a goal in the walker's frame (at most the world's diagonal away) stays inside the
extended observation's range and every coordinate stays far from float overflow."""

WALL_MARGIN = 2 * WALKER_RADIUS
"""Least distance from every start and goal to the walls, m: a walker's disc fits between."""

Bound = float | Callable[[dict[str, Any]], float]
"""A limit of a parameter: a number, or a function of the scenario's values (the parameters
declared before it are already checked) for limits that depend on another parameter."""


def _limit(bound: Bound, values: dict[str, Any]) -> float:
    return float(bound(values)) if callable(bound) else float(bound)


def _interval(lo: float, hi: float, open_low: bool, unit: str) -> str:
    text = f"{'(' if open_low else '['}{lo:.6g}, {hi:.6g}]"
    return f"{text} {unit}".rstrip()


@dataclass(frozen=True)
class Number:
    """A finite number in ``[low, high]`` (``(low, high]`` with ``open_low``); an integer with
    ``integer``; ``None`` allowed with ``optional`` (the scenario then picks the value)."""

    low: Bound
    high: Bound
    unit: str = ""
    integer: bool = False
    open_low: bool = False
    optional: bool = False

    def limits(self, values: dict[str, Any]) -> tuple[float, float]:
        return _limit(self.low, values), _limit(self.high, values)

    def __call__(self, value, values: dict[str, Any]) -> str | None:
        if value is None and self.optional:
            return None
        lo, hi = self.limits(values)
        kind = "an integer" if self.integer else "a finite number"
        problem = f"must be {kind} in {_interval(lo, hi, self.open_low, self.unit)}"
        if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
            return problem
        if self.integer and int(value) != value:
            return problem
        x = float(value)
        if not (math.isfinite(x) and x <= hi and (x > lo if self.open_low else x >= lo)):
            return problem
        return None


@dataclass(frozen=True)
class Range:
    """A pair ``(low, high)`` with ``low <= high``, both finite and in ``[low, high]`` of the
    bounds."""

    low: Bound
    high: Bound
    unit: str = ""

    def limits(self, values: dict[str, Any]) -> tuple[float, float]:
        return _limit(self.low, values), _limit(self.high, values)

    def __call__(self, value, values: dict[str, Any]) -> str | None:
        lo, hi = self.limits(values)
        problem = (f"must be a pair (low, high) with low <= high, both in "
                   f"{_interval(lo, hi, False, self.unit)}")
        try:
            a, b = (float(v) for v in value)
        except (TypeError, ValueError):
            return problem
        return None if lo <= a <= b <= hi else problem


@dataclass(frozen=True)
class Param:
    """One scenario parameter: its default, what it means (with units) and its check.

    ``check(value, values)`` returns ``None`` or what is wrong ("must be ..." with the valid
    range); ``values`` holds every parameter, those declared earlier already checked.
    :class:`Number` and :class:`Range` are the checks of numeric parameters.
    """

    default: Any
    doc: str
    check: Callable[[Any, dict[str, Any]], str | None] | None = None


def speed_range() -> Range:
    return Range(0.1, 2.0, "m/s")


def one_of(*choices):
    def check(value, values) -> str | None:
        return None if value in choices else f"must be one of {list(choices)}"
    return check


@dataclass
class Scenario:
    """Base class: subclasses set ``name``, ``params`` and implement :meth:`layout`."""

    name: ClassVar[str] = "scenario"
    params: ClassVar[dict[str, Param]] = {}
    values: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_kwargs(cls, kwargs: dict[str, Any] | None) -> Scenario:
        kwargs = dict(kwargs or {})
        unknown = sorted(set(kwargs) - set(cls.params))
        if unknown:
            raise ValueError(
                f"scenario {cls.name!r}: unknown parameter(s) {unknown}; "
                f"known: {sorted(cls.params)}")
        values = {k: p.default for k, p in cls.params.items()}
        values.update(kwargs)
        for key, param in cls.params.items():
            if param.check is not None:
                try:
                    problem = param.check(values[key], values)
                except (TypeError, ValueError, OverflowError):
                    problem = "has the wrong type"
                if problem:
                    raise ValueError(
                        f"scenario {cls.name!r}: parameter {key!r}={values[key]!r} {problem}")
        return cls(values=values)

    def n_agents(self) -> int:
        raise NotImplementedError

    def has_obstacles(self) -> bool:
        """Whether the layouts hold static obstacles."""
        return False

    def layout(self, rng: np.random.Generator) -> Layout:
        raise NotImplementedError


def obstacles_check(value, values) -> str | None:
    """Check of an ``obstacles`` parameter: a list of at most ``MAX_OBSTACLES`` obstacles, each
    a list of vertices (m) that :func:`~recursive_crowd_env.obstacles.polygon_problem` accepts,
    inside the largest world."""
    if value is None:
        return None
    if isinstance(value, str | bytes | dict) or not hasattr(value, "__len__"):
        return "must be a list of obstacles, each a list of [x, y] vertices, m"
    if len(value) > MAX_OBSTACLES:
        return f"must hold at most {MAX_OBSTACLES} obstacles"
    for k, poly in enumerate(value):
        problem = polygon_problem(poly, MAX_HALF_SIZE - WALL_MARGIN)
        if problem:
            return f"has obstacle {k} that {problem}"
    return None


def check_clear(name: str, points: np.ndarray, obstacles) -> None:
    """``ValueError`` if a disc at one of ``points`` (starts or goals, m) would overlap an
    obstacle."""
    if not len(obstacles):
        return
    gap = ObstacleMap(obstacles).clearance(points)
    bad = np.flatnonzero((gap < WALKER_RADIUS).any(axis=1))
    if bad.size:
        raise ValueError(f"{name} {bad.tolist()} lie within {WALKER_RADIUS} m of an obstacle "
                         "(a walker's disc would overlap it)")


def heading_towards(starts: np.ndarray, goals: np.ndarray) -> np.ndarray:
    delta = goals - starts
    return np.arctan2(delta[:, 1], delta[:, 0])


def make_layout(starts, goals, speeds, half_size, roles=(), obstacles=(), doors=()) -> Layout:
    """The layout, its world ``half_size`` widened where needed so that every start and goal
    lies at least :data:`WALL_MARGIN` inside the walls (for the parameters' extreme values;
    the defaults' worlds already hold theirs, so they keep their size)."""
    starts = np.asarray(starts, dtype=float)
    goals = np.asarray(goals, dtype=float)
    speeds = np.asarray(speeds, dtype=float)
    extent = max(float(np.max(np.abs(starts))), float(np.max(np.abs(goals))))
    half_size = max(float(half_size), extent + WALL_MARGIN)
    return Layout(starts=starts, headings=heading_towards(starts, goals), goals=goals,
                  preferred_speeds=speeds, initial_speeds=speeds.copy(),
                  half_size=half_size, roles=tuple(roles), obstacles=tuple(obstacles),
                  doors=tuple(doors))
