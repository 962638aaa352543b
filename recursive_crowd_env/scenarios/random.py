"""``random``: N walkers with random non-overlapping starts and goals in a square."""

from __future__ import annotations

import numpy as np

from .base import DEFAULT_SPEEDS, Number, Param, Scenario, make_layout, speed_range

MAX_FILL = 0.25
"""Largest share of the square the discs of diameter ``min_separation`` around the starts
(or the goals) may cover: well below where random placement jams, so a layout is always found."""

MAX_SIZE = 400.0
"""Largest side of the square, m."""


def _size(values) -> float:
    s = values["size"]
    return 2.5 * np.sqrt(int(values["n_agents"])) + 4.0 if s is None else float(s)


def _min_size(values) -> float:
    n, sep = int(values["n_agents"]), float(values["min_separation"])
    return max(2.0, sep * float(np.sqrt(n * np.pi / (4 * MAX_FILL))))


def _size_check(value, values) -> str | None:
    lo = _min_size(values)
    problem = (f"must be in ({lo:.6g}, {MAX_SIZE:.6g}] m for {int(values['n_agents'])} walkers "
               f"{float(values['min_separation']):.6g} m apart")
    if value is not None and (isinstance(value, bool)
                              or not isinstance(value, int | float | np.integer | np.floating)):
        return problem
    size = _size(values)
    return None if np.isfinite(size) and lo < size <= MAX_SIZE else problem


MAX_STALLED_ROUNDS = 50
"""Rounds of redraws without placing a single walker after which the placement starts over
(it takes a crowded corner to get there, and a fresh start gets out of it)."""


def scatter(rng: np.random.Generator, n: int, size: float, sep: float,
            avoid: np.ndarray | None = None, min_travel: float = 0.0) -> np.ndarray:
    """``n`` points uniform in the square of side ``size`` centred on the origin, every two at
    least ``sep`` apart and, with ``avoid``, point ``i`` at least ``min_travel`` from
    ``avoid[i]``.

    Every walker draws a candidate at once; a candidate too close to a placed point, to a
    lower-numbered candidate of the same round or to its own ``avoid`` point is redrawn alone,
    the others keep theirs. Within the bounds of :class:`RandomCrowd` the rounds place all.
    """
    # imported here: scipy costs more to import than the whole environment, and only a reset of
    # this scenario needs it
    from scipy.spatial import cKDTree

    half = size / 2
    points = np.empty((n, 2))
    for _ in range(100):
        placed = np.zeros(n, dtype=bool)
        stalled = 0
        while not placed.all() and stalled < MAX_STALLED_ROUNDS:
            todo = np.flatnonzero(~placed)
            cand = rng.uniform(-half, half, (todo.size, 2))
            ok = np.ones(todo.size, dtype=bool)
            if avoid is not None:
                ok &= np.hypot(*(cand - avoid[todo]).T) >= min_travel
            if placed.any():
                nearest, _ = cKDTree(points[placed]).query(cand, distance_upper_bound=sep)
                ok &= nearest >= sep
            pairs = cKDTree(cand).query_pairs(sep, output_type="ndarray")
            if pairs.size:
                # Of two candidates too close, the higher-numbered one is redrawn: the other
                # may then stand (when nothing else rules it out).
                close = np.hypot(*(cand[pairs[:, 0]] - cand[pairs[:, 1]]).T) < sep
                ok[pairs[close].max(axis=1)] = False
            points[todo[ok]] = cand[ok]
            placed[todo[ok]] = True
            stalled = 0 if ok.any() else stalled + 1
        if placed.all():
            return points
    raise ValueError(f"scenario 'random': cannot place {n} walkers {sep} m apart in a "
                     f"{size} m square; make 'size' larger")


class RandomCrowd(Scenario):
    """Starts and goals drawn uniformly in a square, at least ``min_separation`` apart."""

    name = "random"
    params = {
        "n_agents": Param(10, "number of walkers", Number(1, 10_000, integer=True)),
        "min_separation": Param(1.0, "minimum distance between two starts or two goals, m",
                                Number(0.5, 5.0, "m")),
        "size": Param(None, "side of the square, m (default 2.5 sqrt(N) + 4)", _size_check),
        # From any start, some of the square then lies at least this far.
        "min_travel": Param(3.0, "minimum distance from a start to its goal, m",
                            Number(0.0, lambda v: _size(v) / 2, "m")),
        "speed_range": Param(DEFAULT_SPEEDS, "each walker's speed is drawn from it, m/s",
                             speed_range()),
    }

    def n_agents(self) -> int:
        return int(self.values["n_agents"])

    def layout(self, rng):
        n = self.n_agents()
        v = self.values
        size = _size(v)
        sep = float(v["min_separation"])
        starts = scatter(rng, n, size, sep)
        goals = scatter(rng, n, size, sep, avoid=starts, min_travel=float(v["min_travel"]))
        speeds = rng.uniform(*v["speed_range"], size=n)
        return make_layout(starts, goals, speeds, size / 2 + 1.0)
