"""The half-planes ("ORCA lines") the ORCA linear programs take, shared by the agents' and the
obstacles' constructions.

A line is a point ``p`` and a unit direction ``d``; the admissible velocities ``v`` lie on its
left: ``det(d, v - p) >= 0``. Velocities in m/s, world frame.
"""

from __future__ import annotations

#: Tolerance of the linear programs (RVO_EPSILON of RVO2).
EPSILON = 1e-5

Line = tuple[float, float, float, float]  # (point x, point y, direction x, direction y)


def det(ax: float, ay: float, bx: float, by: float) -> float:
    """The 2-D cross product ``a x b``."""
    return ax * by - ay * bx
