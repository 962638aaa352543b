"""``bottleneck``: a room emptying through a narrowing exit (where crowds clog)."""

from __future__ import annotations

import numpy as np

from .base import MAX_HALF_SIZE, Number, Param, make_layout
from .walls import SPACING, WALL_THICKNESS, WalledScenario, block, block_depth, box, speed_param

GOAL_DISTANCE = 2.0
"""How far beyond the exit the goals lie, m."""


def _max_agents(values) -> int:
    width, length = float(values["room_width"]), float(values["room_length"])
    k = 1
    while k < 400 and block_depth(k + 1, width) <= length - 2 * SPACING:
        k += 1
    return k


class Bottleneck(WalledScenario):
    """A room ``room_length`` x ``room_width`` m (``x`` in ``[-room_length, 0]``) whose
    right side narrows over ``funnel_length`` m, between two slanted walls, to an exit
    ``exit_width`` m wide at ``x = funnel_length``; every walker starts in the room (in rows
    across it, from its right side backwards) and walks out.

    The goals lie :data:`GOAL_DISTANCE` m beyond the exit, spread across a band as wide as the
    room, at the lateral offsets the walkers started with (shrunk to the exit's width plus
    2 m). The exit is the door line of the benchmark's throughput.
    """

    name = "bottleneck"
    params = {
        "room_width": Param(6.0, "width of the room, m", Number(2.0, 40.0, "m")),
        "room_length": Param(5.0, "length of the room, m", Number(2.0, 40.0, "m")),
        "exit_width": Param(1.0, "width of the exit, m (at most the room's)",
                            Number(0.6, lambda v: float(v["room_width"]), "m")),
        "funnel_length": Param(2.0, "length of the narrowing part, m", Number(0.5, 20.0, "m")),
        "n_agents": Param(16, "number of walkers (at most as many as fill the room less 1.5 m)",
                          Number(1, _max_agents, integer=True)),
        "speed_range": speed_param(),
    }

    def layout(self, rng):
        v = self.values
        rw, rl = float(v["room_width"]), float(v["room_length"])
        ew, fl = float(v["exit_width"]), float(v["funnel_length"])
        n = self.n_agents()
        offsets = block(rng, n, rw)
        starts = np.stack([-SPACING + offsets[:, 0], offsets[:, 1]], axis=1)
        spread = min(1.0, (ew + 2.0) / rw)
        goals = np.stack([np.full(n, fl + GOAL_DISTANCE), offsets[:, 1] * spread], axis=1)
        speeds = rng.uniform(*v["speed_range"], size=n)
        w, t, e = rw / 2, WALL_THICKNESS, ew / 2
        walls = [box(-rl - t, w, 0.0, w + t), box(-rl - t, -w - t, 0.0, -w),
                 box(-rl - t, -w, -rl, w),
                 [[0.0, w], [fl, e], [fl, e + t], [0.0, w + t]],
                 [[0.0, -w - t], [fl, -e - t], [fl, -e], [0.0, -w]]]
        half = min(MAX_HALF_SIZE, max(rl + t + 1.0, fl + GOAL_DISTANCE + 1.5, w + t + 1.0))
        return make_layout(starts, goals, speeds, half, obstacles=walls,
                           doors=[((fl, -e), (fl, e))])
