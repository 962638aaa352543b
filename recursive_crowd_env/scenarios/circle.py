"""``circle``: N walkers on a circle, each walking to the antipodal point (as ORCA is tested)."""

from __future__ import annotations

import numpy as np

from .base import DEFAULT_SPEEDS, MAX_HALF_SIZE, Number, Param, Scenario, make_layout, speed_range

MIN_ARC = 0.6
"""Least distance along the circle between two neighbouring starts, m (a gap between discs)."""

MAX_AGENTS = 800
"""Most walkers: the default radius, 0.3 m per walker, then still fits the largest world."""


def _radius(values) -> float:
    r = values["radius"]
    return max(4.0, 0.3 * int(values["n_agents"])) if r is None else float(r)


def _max_jitter(values) -> float:
    # Each angle moves by at most this, so two neighbours stay MIN_ARC apart along the circle.
    n = int(values["n_agents"])
    return max(0.0, (2 * np.pi / n - MIN_ARC / _radius(values)) / 2)


class Circle(Scenario):
    """N walkers evenly spaced on a circle, goals diametrically opposite."""

    name = "circle"
    params = {
        "n_agents": Param(10, "number of walkers", Number(2, MAX_AGENTS, integer=True)),
        "radius": Param(None, "radius of the circle, m (default max(4, 0.3 N))",
                        Number(lambda v: max(0.5, MIN_ARC * int(v["n_agents"]) / (2 * np.pi)),
                               MAX_HALF_SIZE - 2.0, "m", open_low=True, optional=True)),
        "speed_range": Param(DEFAULT_SPEEDS, "each walker's speed is drawn from it, m/s",
                             speed_range()),
        "angle_jitter": Param(0.02, "random shift of each walker's angle, rad (at most half "
                              "the spacing less 0.6 m of arc)", Number(0.0, _max_jitter, "rad")),
    }

    def n_agents(self) -> int:
        return int(self.values["n_agents"])

    def layout(self, rng):
        n = self.n_agents()
        r = _radius(self.values)
        angles = np.arange(n) * 2 * np.pi / n + rng.uniform(-1, 1, n) * self.values["angle_jitter"]
        starts = r * np.stack([np.cos(angles), np.sin(angles)], axis=1)
        speeds = rng.uniform(*self.values["speed_range"], size=n)
        return make_layout(starts, -starts, speeds, r + 2.0)
