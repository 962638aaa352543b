"""ORCA half-planes of static obstacles, as RVO2 builds them (``Agent::computeNewVelocity``,
the obstacle part), in scalar Python.

An obstacle edge comes as the environment's ``info["obstacle_edges"]`` rows: ``[previous
vertex, start, end, next vertex]`` of a counter-clockwise polygon (a wall segment is a polygon
of two vertices), m. The edges are those the walker stands outside of, nearest first, as RVO2's
obstacle k-d tree hands them out. Obstacles do not move, so the walker takes the whole
avoidance (no reciprocity) within ``time_horizon`` s, and the lines stay hard constraints when
the linear program has to relax the agents' ones.
"""

from __future__ import annotations

import math

from .halfplanes import EPSILON, Line
from .halfplanes import det as _det


def _left_of(a, b, c) -> float:
    return _det(a[0] - c[0], a[1] - c[1], b[0] - a[0], b[1] - a[1])


def _unit(x: float, y: float) -> tuple[float, float]:
    n = math.hypot(x, y)
    return (x / n, y / n) if n > 0.0 else (0.0, 0.0)


def _leg(rx: float, ry: float, dist_sq: float, r: float, left: bool) -> tuple[float, float]:
    leg = math.sqrt(max(dist_sq - r * r, 0.0))
    if left:
        return ((rx * leg - ry * r) / dist_sq, (rx * r + ry * leg) / dist_sq)
    return ((rx * leg + ry * r) / dist_sq, (-rx * r + ry * leg) / dist_sq)


def obstacle_lines(position, velocity, edges, radius: float,
                   time_horizon: float) -> list[Line]:
    """RVO2's obstacle ORCA lines of the ``edges`` (rows ``[prev, start, end, next]``, m) for a
    disc of ``radius`` (m) at ``position`` (m) moving at ``velocity`` (m/s)."""
    px, py = float(position[0]), float(position[1])
    vx, vy = float(velocity[0]), float(velocity[1])
    inv = 1.0 / time_horizon
    r_sq = radius * radius
    lines: list[Line] = []
    for prev, p1, p2, nxt in edges:
        prev, p1, p2, nxt = (tuple(map(float, q)) for q in (prev, p1, p2, nxt))
        dir1 = _unit(p2[0] - p1[0], p2[1] - p1[1])
        dir2 = _unit(nxt[0] - p2[0], nxt[1] - p2[1])
        dir_prev = _unit(p1[0] - prev[0], p1[1] - prev[1])
        convex1 = _left_of(prev, p1, p2) >= 0.0
        convex2 = _left_of(p1, p2, nxt) >= 0.0
        r1 = (p1[0] - px, p1[1] - py)
        r2 = (p2[0] - px, p2[1] - py)
        # Already covered by the lines built so far: both cut-off points are admissible.
        if any(_det(inv * r1[0] - lx, inv * r1[1] - ly, dx, dy) - inv * radius >= -EPSILON and
               _det(inv * r2[0] - lx, inv * r2[1] - ly, dx, dy) - inv * radius >= -EPSILON
               for lx, ly, dx, dy in lines):
            continue
        d1, d2 = r1[0] ** 2 + r1[1] ** 2, r2[0] ** 2 + r2[1] ** 2
        ox, oy = p2[0] - p1[0], p2[1] - p1[1]
        s = (-r1[0] * ox - r1[1] * oy) / (ox * ox + oy * oy)
        dist_line = (-r1[0] - s * ox) ** 2 + (-r1[1] - s * oy) ** 2
        if s < 0.0 and d1 <= r_sq:  # collision with the left vertex
            if convex1:
                lines.append((0.0, 0.0, *_unit(-r1[1], r1[0])))
            continue
        if s > 1.0 and d2 <= r_sq:  # collision with the right vertex
            if convex2 and _det(r2[0], r2[1], dir2[0], dir2[1]) >= 0.0:
                lines.append((0.0, 0.0, *_unit(-r2[1], r2[0])))
            continue
        if 0.0 <= s <= 1.0 and dist_line <= r_sq:  # collision with the edge
            lines.append((0.0, 0.0, -dir1[0], -dir1[1]))
            continue
        same = False
        q1, q2, c2 = p1, p2, convex2
        if s < 0.0 and dist_line <= r_sq:  # seen obliquely: the left vertex alone
            if not convex1:
                continue
            same, q2, c2 = True, p1, convex1
            left, right = _leg(*r1, d1, radius, True), _leg(*r1, d1, radius, False)
        elif s > 1.0 and dist_line <= r_sq:  # seen obliquely: the right vertex alone
            if not convex2:
                continue
            same, q1 = True, p2
            left, right = _leg(*r2, d2, radius, True), _leg(*r2, d2, radius, False)
        else:
            left = _leg(*r1, d1, radius, True) if convex1 else (-dir1[0], -dir1[1])
            right = _leg(*r2, d2, radius, False) if convex2 else dir1
        # The obstacle's own neighbouring edges: a leg never points into the obstacle.
        left_neighbour = dir_prev if not (same and q1 == p2) else dir1
        right_next = dir2 if not (same and q2 == p1) else dir1
        left_foreign = right_foreign = False
        if (convex1 if q1 == p1 else convex2) and _det(*left, -left_neighbour[0],
                                                        -left_neighbour[1]) >= 0.0:
            left, left_foreign = (-left_neighbour[0], -left_neighbour[1]), True
        if c2 and _det(*right, *right_next) <= 0.0:
            right, right_foreign = right_next, True
        lc = (inv * (q1[0] - px), inv * (q1[1] - py))
        rc = (inv * (q2[0] - px), inv * (q2[1] - py))
        cx, cy = rc[0] - lc[0], rc[1] - lc[1]
        t = 0.5 if same else ((vx - lc[0]) * cx + (vy - lc[1]) * cy) / (cx * cx + cy * cy)
        t_left = (vx - lc[0]) * left[0] + (vy - lc[1]) * left[1]
        t_right = (vx - rc[0]) * right[0] + (vy - rc[1]) * right[1]
        if (t < 0.0 and t_left < 0.0) or (same and t_left < 0.0 and t_right < 0.0):
            ux, uy = _unit(vx - lc[0], vy - lc[1])  # project on the left cut-off circle
            lines.append((lc[0] + radius * inv * ux, lc[1] + radius * inv * uy, uy, -ux))
            continue
        if t > 1.0 and t_right < 0.0:
            ux, uy = _unit(vx - rc[0], vy - rc[1])  # project on the right cut-off circle
            lines.append((rc[0] + radius * inv * ux, rc[1] + radius * inv * uy, uy, -ux))
            continue
        inf = math.inf
        cut = inf if (t < 0.0 or t > 1.0 or same) else \
            (vx - lc[0] - t * cx) ** 2 + (vy - lc[1] - t * cy) ** 2
        d_left = inf if t_left < 0.0 else \
            (vx - lc[0] - t_left * left[0]) ** 2 + (vy - lc[1] - t_left * left[1]) ** 2
        d_right = inf if t_right < 0.0 else \
            (vx - rc[0] - t_right * right[0]) ** 2 + (vy - rc[1] - t_right * right[1]) ** 2
        if cut <= d_left and cut <= d_right:  # project on the cut-off line
            dx, dy = -dir1[0], -dir1[1]
            lines.append((lc[0] + radius * inv * -dy, lc[1] + radius * inv * dx, dx, dy))
        elif d_left <= d_right:  # project on the left leg
            if not left_foreign:
                lines.append((lc[0] + radius * inv * -left[1], lc[1] + radius * inv * left[0],
                              *left))
        elif not right_foreign:  # project on the right leg
            dx, dy = -right[0], -right[1]
            lines.append((rc[0] + radius * inv * -dy, rc[1] + radius * inv * dx, dx, dy))
    return lines
