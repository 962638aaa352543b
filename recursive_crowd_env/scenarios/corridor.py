"""``corridor``: two opposing flows along a walled corridor (where lanes form)."""

from __future__ import annotations

import numpy as np

from .base import MAX_HALF_SIZE, Number, Param, make_layout
from .walls import WALL_THICKNESS, WalledScenario, block, block_depth, box, speed_param, split

END_GAP = 0.5
"""Distance from a corridor end to the first row of starts (and to the goals beyond), m."""


def _max_agents(values) -> int:
    # Each flow's block may fill at most a third of the corridor, so the flows start apart.
    width, length = float(values["width"]), float(values["length"])
    k = 1
    while k < 200 and block_depth(k + 1, width) <= length / 3 - END_GAP:
        k += 1
    return 2 * k


class Corridor(WalledScenario):
    """Two groups walk towards each other through a corridor along x.

    The corridor is ``length`` m long and ``width`` m wide between its walls (boxes
    0.2 m thick at ``y = +-width / 2``), open at both ends. Half the walkers (the first one
    more when ``n_agents`` is odd) start in rows across the corridor near its left end and walk
    to the right end, the others the other way; each walker's goal lies at the other end, at
    the lateral offset it started with. The door line, through which the benchmark counts
    the throughput, is the corridor's middle cross-section ``x = 0``.
    """

    name = "corridor"
    params = {
        "width": Param(3.0, "width between the walls, m", Number(1.0, 20.0, "m")),
        "length": Param(12.0, "length of the corridor, m", Number(4.0, 100.0, "m")),
        "n_agents": Param(12, "number of walkers, both flows together (at most as many as "
                          "fill a third of the corridor each)",
                          Number(2, _max_agents, integer=True)),
        "speed_range": speed_param(),
    }

    def layout(self, rng):
        v = self.values
        width, length, n = float(v["width"]), float(v["length"]), self.n_agents()
        end = length / 2 - END_GAP
        starts, goals = [], []
        for k, sign in zip(split(n, 2), (1.0, -1.0), strict=True):
            offsets = block(rng, k, width)
            starts.append(np.stack([-sign * (end + offsets[:, 0]), offsets[:, 1]], axis=1))
            goals.append(np.stack([np.full(k, sign * (end + END_GAP)), offsets[:, 1]], axis=1))
        starts, goals = np.concatenate(starts), np.concatenate(goals)
        speeds = rng.uniform(*v["speed_range"], size=n)
        w, t = width / 2, WALL_THICKNESS
        walls = [box(-length / 2, w, length / 2, w + t), box(-length / 2, -w - t, length / 2, -w)]
        half = min(MAX_HALF_SIZE, max(length / 2 + 1.5, w + t + 1.0))
        return make_layout(starts, goals, speeds, half, obstacles=walls,
                           doors=[((0.0, -w), (0.0, w))])
