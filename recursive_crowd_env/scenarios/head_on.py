"""``head_on``: two walkers on one line walking towards each other (paper Figure 7)."""

from __future__ import annotations

from .base import DEFAULT_SPEEDS, Number, Param, Range, Scenario, make_layout, speed_range


class HeadOn(Scenario):
    """Walker 0 walks +x, walker 1 walks -x; they meet in the middle unless someone yields.

    ``start_offset_range`` shifts walker 1's start along the line (m): a walker that starts
    further away arrives later, which is how asymmetric start times are expressed.
    """

    name = "head_on"
    params = {
        "distance": Param(7.0, "distance between the two starts, m", Number(1.0, 200.0, "m")),
        "goal_overshoot": Param(1.5, "how far past the other's start the goal lies, m",
                                Number(0.0, 20.0, "m")),
        "speed_range": Param(DEFAULT_SPEEDS, "each walker's speed is drawn from it, m/s",
                             speed_range()),
        "lateral_offset_range": Param((-0.1, 0.1), "lateral offset of walker 1's line, m",
                                      Range(-5.0, 5.0, "m")),
        # Walker 1 may start closer, but never within a disc's width of walker 0.
        "start_offset_range": Param((0.0, 0.0), "extra distance for walker 1's start, m",
                                    Range(lambda v: 0.5 - float(v["distance"]), 20.0, "m")),
    }

    def n_agents(self) -> int:
        return 2

    def layout(self, rng):
        v = self.values
        d = float(v["distance"])
        offset = rng.uniform(*v["lateral_offset_range"])
        shift = rng.uniform(*v["start_offset_range"])
        speeds = rng.uniform(*v["speed_range"], size=2)
        half = d / 2
        starts = [[-half, 0.0], [half + shift, offset]]
        goals = [[half + v["goal_overshoot"], 0.0], [-half - v["goal_overshoot"], offset]]
        return make_layout(starts, goals, speeds, half + shift + v["goal_overshoot"] + 3.0)
