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

    def _points(self, rng, n, size, sep):
        pts: list[np.ndarray] = []
        for _ in range(200 * n):
            if len(pts) == n:
                break
            p = rng.uniform(-size / 2, size / 2, 2)
            if all(np.hypot(*(p - q)) >= sep for q in pts):
                pts.append(p)
        if len(pts) < n:
            raise ValueError(f"scenario 'random': cannot place {n} walkers {sep} m apart in a "
                             f"{size} m square; make 'size' larger")
        return np.array(pts)

    def layout(self, rng):
        n = self.n_agents()
        v = self.values
        size = _size(v)
        sep = float(v["min_separation"])
        starts = self._points(rng, n, size, sep)
        for _ in range(100):
            goals = self._points(rng, n, size, sep)
            if np.all(np.hypot(*(goals - starts).T) >= v["min_travel"]):
                break
        else:
            raise ValueError("scenario 'random': cannot draw goals far enough from the starts")
        speeds = rng.uniform(*v["speed_range"], size=n)
        return make_layout(starts, goals, speeds, size / 2 + 1.0)
