"""``crossing``: two walkers on perpendicular lines, walker 1 from walker 0's left or right."""

from __future__ import annotations

from .base import DEFAULT_SPEEDS, Number, Param, Scenario, make_layout, one_of, speed_range


class Crossing(Scenario):
    """Walker 0 walks +x through the origin; walker 1 crosses its path at the origin."""

    name = "crossing"
    params = {
        "side": Param("random", "where walker 1 comes from, seen by walker 0",
                      one_of("left", "right", "random")),
        "distance": Param(3.5, "distance of each start from the crossing point, m",
                          Number(0.5, 100.0, "m")),
        "goal_overshoot": Param(3.0, "how far past the crossing the goals lie, m",
                                Number(0.0, 50.0, "m")),
        "speed_range": Param(DEFAULT_SPEEDS, "each walker's speed is drawn from it, m/s",
                             speed_range()),
        # At most half the distance: walker 1 still comes from the side it was given.
        "timing_jitter": Param(0.3, "random shift of walker 1's start along its line, m",
                               Number(0.0, lambda v: float(v["distance"]) / 2, "m")),
    }

    def n_agents(self) -> int:
        return 2

    def layout(self, rng):
        v = self.values
        side = v["side"] if v["side"] != "random" else ("left", "right")[int(rng.integers(2))]
        sign = 1.0 if side == "left" else -1.0
        d = float(v["distance"])
        speeds = rng.uniform(*v["speed_range"], size=2)
        d1 = d + rng.uniform(-1, 1) * v["timing_jitter"]
        starts = [[-d, 0.0], [0.0, sign * d1]]
        goals = [[v["goal_overshoot"], 0.0], [0.0, -sign * v["goal_overshoot"]]]
        return make_layout(starts, goals, speeds, max(d, d1) + v["goal_overshoot"] + 2.0)
