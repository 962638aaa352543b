"""``paper_case1``: paper section 5.1 case 1: one walker, a crosser from its left, then a
walker coming head-on from afar."""

from __future__ import annotations

from .base import DEFAULT_SPEEDS, Number, Param, Scenario, make_layout, speed_range


class PaperCase1(Scenario):
    """Walker 0 (the paper's robot A) walks +x. Walker 1 (B) crosses in front of it from its
    left; walker 2 (C) starts far ahead on A's line and walks towards it."""

    name = "paper_case1"
    params = {
        # B starts crossing_at times the speed ratio (at most 20) from A's line.
        "crossing_at": Param(3.0, "x of the point where B crosses A's line, m",
                             Number(0.5, 10.0, "m")),
        # C starts beyond the crossing point, never on top of B.
        "head_on_distance": Param(11.0, "initial distance from A to C, m",
                                  Number(lambda v: float(v["crossing_at"]) + 0.5, 200.0, "m")),
        "speed_range": Param(DEFAULT_SPEEDS, "each walker's speed is drawn from it, m/s",
                             speed_range()),
        "lateral_jitter": Param(0.1, "random lateral offset of C's line, m",
                                Number(0.0, 5.0, "m")),
    }

    def n_agents(self) -> int:
        return 3

    def layout(self, rng):
        v = self.values
        speeds = rng.uniform(*v["speed_range"], size=3)
        xc = float(v["crossing_at"])
        # B reaches A's line when A does: same travel time to the crossing point.
        b_dist = xc / speeds[0] * speeds[1] + rng.uniform(-0.2, 0.2)
        c_off = rng.uniform(-1, 1) * v["lateral_jitter"]
        far = float(v["head_on_distance"])
        starts = [[0.0, 0.0], [xc, b_dist], [far, c_off]]
        goals = [[far + 1.5, 0.0], [xc, -b_dist - 2.0], [-1.5, c_off]]
        half = max(far, b_dist) + 3.0
        return make_layout(starts, goals, speeds, half, roles=("A", "B", "C"))
