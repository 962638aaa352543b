"""``six_agents``: the paper's six walkers of section 5.3 moving among each other."""

from __future__ import annotations

import numpy as np

from .base import DEFAULT_SPEEDS, Number, Param, Scenario, make_layout, speed_range


class SixAgents(Scenario):
    """Six walkers (roles A-F) whose paths meet in pairs at different moments.

    A and B walk east on two lanes ``lane_spacing`` apart (3 m); C and F walk west on the same
    lanes (C meets A, F meets B head-on); D walks north and crosses A's lane after A has met C;
    E walks south and crosses B's lane after B has met F. At 3 m the lanes are farther apart
    than the sensing radius, so each walker deals with one partner at a time, as in the
    paper's description of its six robots; closer lanes make the encounters overlap. In the
    paper A and B estimate their targets' levels.
    """

    name = "six_agents"
    params = {
        "speed_range": Param(DEFAULT_SPEEDS, "each walker's speed is drawn from it, m/s",
                             speed_range()),
        # At most 0.5 m: the closest starts (3 m apart) then stay well over a disc apart.
        "jitter": Param(0.15, "random offset of every start and lane, m", Number(0.0, 0.5, "m")),
        # At least 1 m: closer lanes put B's start onto A's; the world widens for wide lanes.
        "lane_spacing": Param(3.0, "distance between A's and B's lanes, m",
                              Number(1.0, 20.0, "m")),
    }

    def n_agents(self) -> int:
        return 6

    def layout(self, rng):
        j = float(self.values["jitter"])
        speeds = rng.uniform(*self.values["speed_range"], size=6)
        e = rng.uniform(-j, j, size=(6, 2))
        lane_a, lane_b = 0.0, float(self.values["lane_spacing"])
        starts = np.array([
            [-4.0, lane_a], [-4.5, lane_b],      # A, B east
            [3.5, lane_a], [4.0, -6.5],          # C west, D north
            [-2.0, 10.0], [4.0, lane_b],         # E south, F west
        ]) + e
        goals = np.array([
            [7.0, lane_a], [7.0, lane_b],
            [-7.0, lane_a], [4.0, 7.0],
            [-2.0, -4.0], [-7.0, lane_b],
        ]) + e * np.array([[0.0, 1.0]] * 6)
        return make_layout(starts, goals, speeds, 11.0, roles=("A", "B", "C", "D", "E", "F"))
