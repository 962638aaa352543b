"""``intersection``: two walled corridors crossing, a flow along each arm."""

from __future__ import annotations

import numpy as np

from .base import MAX_HALF_SIZE, Number, Param, make_layout
from .walls import WALL_THICKNESS, WalledScenario, block, block_depth, box, speed_param, split

END_GAP = 0.5
"""Distance from an arm's end to its first row of starts (and to the goals), m."""


def _max_agents(values) -> int:
    # Each flow's block may fill at most half of its arm outside the crossing.
    width, arm = float(values["width"]), float(values["arm_length"])
    k = 1
    while k < 100 and block_depth(k + 1, width) <= (arm - width / 2) / 2 - END_GAP:
        k += 1
    return 4 * k


class Intersection(WalledScenario):
    """Two corridors ``width`` m wide, one along x and one along y, crossing at the origin;
    each of the four arms reaches ``arm_length`` m from the centre and is open at its end.

    The walkers form four flows, one from each arm's end to the opposite arm's end (flow 0
    from the west, then south, east and north; the first flows one walker larger when
    ``n_agents`` is not a multiple of four), each in rows across its arm, goals at the lateral
    offsets they started with. The crossing's two centre lines are the door lines of the
    benchmark's throughput.
    """

    name = "intersection"
    params = {
        "width": Param(2.5, "width of each corridor, m", Number(1.0, 20.0, "m")),
        "arm_length": Param(6.0, "length of each arm from the centre, m",
                            Number(lambda v: float(v["width"]) / 2 + 2.0, 100.0, "m")),
        "n_agents": Param(12, "number of walkers, all four flows together",
                          Number(4, _max_agents, integer=True)),
        "speed_range": speed_param(),
    }

    def layout(self, rng):
        v = self.values
        width, arm, n = float(v["width"]), float(v["arm_length"]), self.n_agents()
        end = arm - END_GAP
        starts, goals = [], []
        for k, angle in zip(split(n, 4), (0.0, 0.5 * np.pi, np.pi, 1.5 * np.pi), strict=True):
            offsets = block(rng, k, width)
            c, s = np.cos(angle), np.sin(angle)
            along, across = -(end + offsets[:, 0]), offsets[:, 1]
            starts.append(np.stack([c * along - s * across, s * along + c * across], axis=1))
            goals.append(np.stack([c * arm - s * across, s * arm + c * across], axis=1))
        starts, goals = np.concatenate(starts), np.concatenate(goals)
        starts, goals = np.round(starts, 12), np.round(goals, 12)
        speeds = rng.uniform(*v["speed_range"], size=n)
        w, t = width / 2, WALL_THICKNESS
        walls = []
        for sx in (1.0, -1.0):
            for sy in (1.0, -1.0):
                x0, x1 = sorted((sx * w, sx * arm))
                y0, y1 = sorted((sy * w, sy * (w + t)))
                walls.append(box(x0, y0, x1, y1))
                x0, x1 = sorted((sx * w, sx * (w + t)))
                y0, y1 = sorted((sy * (w + t), sy * arm))
                walls.append(box(x0, y0, x1, y1))
        half = min(MAX_HALF_SIZE, arm + 1.5)
        return make_layout(starts, goals, speeds, half, obstacles=walls,
                           doors=[((0.0, -w), (0.0, w)), ((-w, 0.0), (w, 0.0))])
