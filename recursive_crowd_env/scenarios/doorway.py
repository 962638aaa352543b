"""``doorway``: a wall with one door, walkers crossing it from both sides."""

from __future__ import annotations

import numpy as np

from .base import MAX_HALF_SIZE, Number, Param, make_layout
from .walls import WALL_THICKNESS, WalledScenario, block, block_depth, box, speed_param, split

ROOM_WIDTH = 8.0
"""Least width of the world along the wall (y), m."""


def _width(values) -> float:
    return max(ROOM_WIDTH, float(values["door_width"]) + 2.0)


def _max_agents(values) -> int:
    # Each side's block must fit in the largest world.
    width, distance = float(values["door_width"]), float(values["distance"])
    k = 1
    while k < 100 and block_depth(k + 1, width) <= MAX_HALF_SIZE - distance - 2.0:
        k += 1
    return 2 * k


class Doorway(WalledScenario):
    """A wall along ``x = 0`` (0.2 m thick) with a door ``door_width`` m wide centred on
    ``y = 0``; half the walkers (the first one more when ``n_agents`` is odd) start on the left
    and walk to the right, the others the other way, all through the door.

    Each side's walkers start in rows as wide as the door (so that every straight path to a
    goal runs through it; one file for a door under 1.55 m), the nearest row ``distance`` m
    from the wall and the next ones behind, and their goals lie ``distance`` m beyond the wall,
    at the lateral offset they started with. The door itself is the door line of the
    benchmark's throughput.
    """

    name = "doorway"
    params = {
        "door_width": Param(1.6, "width of the door, m", Number(0.6, 5.0, "m")),
        "distance": Param(3.0, "distance from the wall to the nearest starts and to the goals, m",
                          Number(1.5, 50.0, "m")),
        "n_agents": Param(10, "number of walkers, both sides together",
                          Number(2, _max_agents, integer=True)),
        "speed_range": speed_param(),
    }

    def layout(self, rng):
        v = self.values
        door, distance, n = float(v["door_width"]), float(v["distance"]), self.n_agents()
        width = _width(v)
        starts, goals = [], []
        for k, sign in zip(split(n, 2), (1.0, -1.0), strict=True):
            offsets = block(rng, k, door)
            starts.append(np.stack([-sign * (distance - offsets[:, 0]), offsets[:, 1]], axis=1))
            goals.append(np.stack([np.full(k, sign * distance), offsets[:, 1]], axis=1))
        starts, goals = np.concatenate(starts), np.concatenate(goals)
        speeds = rng.uniform(*v["speed_range"], size=n)
        depth = float(np.max(np.abs(starts[:, 0])))
        half = min(MAX_HALF_SIZE, max(depth + 1.0, width / 2))
        t = WALL_THICKNESS / 2
        walls = [box(-t, door / 2, t, half), box(-t, -half, t, -door / 2)]
        return make_layout(starts, goals, speeds, half, obstacles=walls,
                           doors=[((0.0, -door / 2), (0.0, door / 2))])
