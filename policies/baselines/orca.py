"""Optimal Reciprocal Collision Avoidance (ORCA), in scalar Python arithmetic.

J. van den Berg, S. J. Guy, M. Lin and D. Manocha, "Reciprocal n-body collision avoidance",
Robotics Research (ISRR 2009), Springer Tracts in Advanced Robotics 70, 2011, pp. 3-19. The
half-plane construction and the linear programs follow the authors' RVO2 library
(``Agent::computeNewVelocity``, ``linearProgram1/2/3``); the static obstacles' half-planes are
built in :mod:`.orca_obstacles`.

A half-plane ("ORCA line") is a point ``p`` and a unit direction ``d``; the admissible
velocities ``v`` lie on its left: ``det(d, v - p) >= 0``. All velocities are in m/s, world frame.

The arithmetic is scalar Python on purpose: with at most a dozen neighbours, numpy's per-call
overhead on 2-vectors would dominate.
"""

from __future__ import annotations

import math

import numpy as np

from recursive_crowd_env.infos import WalkerInfo

from ..base import BasePolicy
from ._command import neighbour_arrays, preferred_velocity, velocity_command
from .halfplanes import EPSILON, Line, det
from .orca_deadlock import DeadlockEscape
from .orca_obstacles import obstacle_lines

_det = det


def _as_lines(points: np.ndarray, directions: np.ndarray) -> list[Line]:
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    directions = np.asarray(directions, dtype=float).reshape(-1, 2)
    if len(points) != len(directions):
        raise ValueError("points and directions must have the same length")
    return [(float(p[0]), float(p[1]), float(d[0]), float(d[1]))
            for p, d in zip(points, directions, strict=True)]


def _lp1(lines: list[Line], line_no: int, radius: float, opt: tuple[float, float],
         direction_opt: bool) -> tuple[float, float] | None:
    """Optimum on line ``line_no`` subject to lines ``< line_no`` and the disc; None if empty."""
    px, py, dx, dy = lines[line_no]
    dot = px * dx + py * dy
    discriminant = dot * dot + radius * radius - (px * px + py * py)
    if discriminant < 0.0:
        return None
    sqrt_disc = math.sqrt(discriminant)
    t_left = -dot - sqrt_disc
    t_right = -dot + sqrt_disc
    for i in range(line_no):
        qx, qy, ex, ey = lines[i]
        denominator = _det(dx, dy, ex, ey)
        numerator = _det(ex, ey, px - qx, py - qy)
        if abs(denominator) <= EPSILON:
            # Parallel lines: either line i keeps all of this line or none of it.
            if numerator < 0.0:
                return None
            continue
        t = numerator / denominator
        if denominator >= 0.0:
            t_right = min(t_right, t)
        else:
            t_left = max(t_left, t)
        if t_left > t_right:
            return None
    if direction_opt:
        t = t_right if opt[0] * dx + opt[1] * dy > 0.0 else t_left
    else:
        t = dx * (opt[0] - px) + dy * (opt[1] - py)
        t = min(max(t, t_left), t_right)
    return (px + t * dx, py + t * dy)


def _lp2(lines: list[Line], radius: float, opt: tuple[float, float], direction_opt: bool,
         result: tuple[float, float]) -> tuple[int, tuple[float, float]]:
    """Incremental 2-D LP; returns (index of the first infeasible line or len(lines), result)."""
    if direction_opt:
        # opt is a unit direction here: the optimum is the disc's extreme point along it.
        result = (opt[0] * radius, opt[1] * radius)
    else:
        norm_sq = opt[0] * opt[0] + opt[1] * opt[1]
        if norm_sq > radius * radius:
            norm = math.sqrt(norm_sq)
            result = (opt[0] / norm * radius, opt[1] / norm * radius)
        else:
            result = opt
    for i, (px, py, dx, dy) in enumerate(lines):
        if _det(dx, dy, px - result[0], py - result[1]) > 0.0:
            new = _lp1(lines, i, radius, opt, direction_opt)
            if new is None:
                return i, result
            result = new
    return len(lines), result


def _lp3(lines: list[Line], begin_line: int, radius: float,
         result: tuple[float, float], n_fixed: int = 0) -> tuple[float, float]:
    """3-D LP: the velocity in the disc that minimises the largest violation of the lines,
    the first ``n_fixed`` of which (the obstacles') are kept whole."""
    distance = 0.0
    for i in range(begin_line, len(lines)):
        px, py, dx, dy = lines[i]
        if _det(dx, dy, px - result[0], py - result[1]) <= distance:
            continue
        projected: list[Line] = list(lines[:n_fixed])
        for j in range(n_fixed, i):
            qx, qy, ex, ey = lines[j]
            determinant = _det(dx, dy, ex, ey)
            if abs(determinant) <= EPSILON:
                if dx * ex + dy * ey > 0.0:
                    # Same direction: line j is never the binding one next to line i.
                    continue
                point = (0.5 * (px + qx), 0.5 * (py + qy))
            else:
                t = _det(ex, ey, px - qx, py - qy) / determinant
                point = (px + t * dx, py + t * dy)
            ux, uy = ex - dx, ey - dy
            norm = math.hypot(ux, uy)
            projected.append((point[0], point[1], ux / norm, uy / norm))
        previous = result
        failed, result = _lp2(projected, radius, (-dy, dx), True, result)
        if failed < len(projected):
            # Only reachable through round-off: the projected LP is feasible in exact arithmetic.
            result = previous
        distance = _det(dx, dy, px - result[0], py - result[1])
    return result


def linear_program(
    points: np.ndarray, directions: np.ndarray, max_speed: float, preferred: np.ndarray,
    fixed: list[Line] = (),
) -> tuple[np.ndarray, bool]:
    """Velocity closest to ``preferred`` inside all half-planes and the disc ``|v| <= max_speed``.

    ``points`` (K, 2) and unit ``directions`` (K, 2) define the half-planes
    ``det(d_k, v - p_k) >= 0`` (m/s). Runs RVO2's linearProgram2; when the half-planes and the
    disc have no common point it falls back to linearProgram3, which returns the velocity in the
    disc minimising the largest signed distance (m/s) by which a half-plane is violated.
    ``fixed``: further half-planes ``(px, py, dx, dy)`` (the obstacles') that linearProgram3
    never relaxes. Returns ``(velocity (2,), feasible)``.
    """
    lines = list(fixed) + _as_lines(points, directions)
    opt = (float(preferred[0]), float(preferred[1]))
    failed, result = _lp2(lines, float(max_speed), opt, False, (0.0, 0.0))
    feasible = failed >= len(lines)
    if not feasible:
        result = _lp3(lines, failed, float(max_speed), result, len(fixed))
    return np.array(result, dtype=float), feasible


def orca_lines(
    position: np.ndarray,
    velocity: np.ndarray,
    neighbours_pos: np.ndarray,
    neighbours_vel: np.ndarray,
    combined_radius: float,
    time_horizon: float,
    time_step: float,
    responsibility: float = 0.5,
) -> tuple[np.ndarray, np.ndarray]:
    """ORCA half-planes (points (K, 2) m/s, unit directions (K, 2)) induced by each neighbour.

    ``combined_radius`` (m) is the sum of the two discs' radii (plus any margin);
    ``time_horizon`` (s) how far ahead collisions are avoided; ``time_step`` (s) the control
    period, used when the discs already overlap; ``responsibility`` the share of the avoidance
    this agent takes (1/2 for reciprocal ORCA).
    """
    ox, oy = float(position[0]), float(position[1])
    vx, vy = float(velocity[0]), float(velocity[1])
    inv_horizon = 1.0 / time_horizon
    r = combined_radius
    r_sq = r * r
    points, directions = [], []
    for (nx, ny), (nvx, nvy) in zip(np.asarray(neighbours_pos, float).reshape(-1, 2),
                                    np.asarray(neighbours_vel, float).reshape(-1, 2),
                                    strict=True):
        rel_px, rel_py = float(nx) - ox, float(ny) - oy
        rel_vx, rel_vy = vx - float(nvx), vy - float(nvy)
        dist_sq = rel_px * rel_px + rel_py * rel_py
        if dist_sq > r_sq:
            # w: relative velocity seen from the centre of the truncating circle.
            wx, wy = rel_vx - inv_horizon * rel_px, rel_vy - inv_horizon * rel_py
            w_len_sq = wx * wx + wy * wy
            dot1 = wx * rel_px + wy * rel_py
            if dot1 < 0.0 and dot1 * dot1 > r_sq * w_len_sq:
                # Nearest boundary point is on the cut-off circle.
                w_len = math.sqrt(w_len_sq)
                ux_, uy_ = wx / w_len, wy / w_len
                dx, dy = uy_, -ux_
                scale = r * inv_horizon - w_len
                ux, uy = scale * ux_, scale * uy_
            else:
                # Nearest boundary point is on one of the cone's legs.
                leg = math.sqrt(dist_sq - r_sq)
                if _det(rel_px, rel_py, wx, wy) > 0.0:
                    dx = (rel_px * leg - rel_py * r) / dist_sq
                    dy = (rel_px * r + rel_py * leg) / dist_sq
                else:
                    dx = -(rel_px * leg + rel_py * r) / dist_sq
                    dy = -(-rel_px * r + rel_py * leg) / dist_sq
                dot2 = rel_vx * dx + rel_vy * dy
                ux, uy = dot2 * dx - rel_vx, dot2 * dy - rel_vy
        else:
            # Already overlapping: get apart within one control period.
            inv_step = 1.0 / time_step
            wx, wy = rel_vx - inv_step * rel_px, rel_vy - inv_step * rel_py
            w_len = math.hypot(wx, wy)
            if w_len < 1e-12:
                # Same position and velocity: no separating direction exists, pick one.
                wx, wy, w_len = -1.0, 0.0, 1.0
            ux_, uy_ = wx / w_len, wy / w_len
            dx, dy = uy_, -ux_
            scale = r * inv_step - w_len
            ux, uy = scale * ux_, scale * uy_
        points.append((vx + responsibility * ux, vy + responsibility * uy))
        directions.append((dx, dy))
    return np.array(points, dtype=float).reshape(-1, 2), np.array(directions).reshape(-1, 2)


def orca_velocity(
    position: np.ndarray,
    velocity: np.ndarray,
    preferred_velocity: np.ndarray,
    neighbours_pos: np.ndarray,
    neighbours_vel: np.ndarray,
    *,
    radius: float = 0.25,
    safety_margin: float = 0.05,
    neighbor_dist: float = 2.5,
    max_neighbors: int = 10,
    time_horizon: float = 2.0,
    time_step: float = 0.01,
    max_speed: float = 1.5,
    responsibility: float = 0.5,
    obstacle_edges=None,
    obstacle_margin: float = 0.1,
    time_horizon_obst: float = 2.0,
) -> np.ndarray:
    """New world velocity (m/s, (2,)) of one ORCA agent.

    ``position`` (m), ``velocity`` and ``preferred_velocity`` (m/s) are (2,); ``neighbours_pos``
    (K, 2) m and ``neighbours_vel`` (K, 2) m/s. Only the ``max_neighbors`` nearest neighbours
    closer than ``neighbor_dist`` (m) constrain the agent. Every disc has radius ``radius`` (m);
    the ORCA cones use ``2 * radius + safety_margin`` (m). ``time_horizon`` (s), ``time_step``
    (s) and ``responsibility`` are as in :func:`orca_lines`; ``max_speed`` (m/s) bounds the
    answer. ``obstacle_edges`` (the environment's ``info["obstacle_edges"]``, m) add RVO2's
    obstacle half-planes for a disc of ``radius + obstacle_margin`` (m) over
    ``time_horizon_obst`` (s).
    """
    position = np.asarray(position, dtype=float)
    neighbours_pos = np.asarray(neighbours_pos, dtype=float).reshape(-1, 2)
    neighbours_vel = np.asarray(neighbours_vel, dtype=float).reshape(-1, 2)
    if len(neighbours_pos):
        distances = np.hypot(*(neighbours_pos - position).T)
        order = np.argsort(distances, kind="stable")
        order = order[distances[order] < neighbor_dist][:max_neighbors]
        neighbours_pos, neighbours_vel = neighbours_pos[order], neighbours_vel[order]
    points, directions = orca_lines(
        position, velocity, neighbours_pos, neighbours_vel,
        combined_radius=2.0 * radius + safety_margin, time_horizon=time_horizon,
        time_step=time_step, responsibility=responsibility,
    )
    fixed = []
    if obstacle_edges is not None and len(obstacle_edges):
        fixed = obstacle_lines(position, velocity, obstacle_edges, radius + obstacle_margin,
                               time_horizon_obst)
    new_velocity, _ = linear_program(points, directions, max_speed, preferred_velocity, fixed)
    return new_velocity


class OrcaPolicy(BasePolicy):
    """ORCA walker (van den Berg et al. 2011) on the shared policy interface.

    Reads ``position``, ``velocity``, ``heading``, ``goal``, ``preferred_speed`` and the
    neighbours' ``position``/``velocity`` from ``info``, computes the ORCA velocity with the
    preferred velocity pointing at the goal, and turns it into the trunk command.

    Parameters: ``neighbor_dist`` (m; the environment only reports walkers within its sensing
    radius, 2.5 m, anyway), ``max_neighbors``, ``time_horizon`` (s), ``max_speed`` (m/s;
    None: the walker's preferred speed), ``radius`` (m; the walker's disc, 0.25 m),
    ``safety_margin`` (m, added to the combined radius of two discs, to absorb the walker's
    acceleration limits), ``time_step`` (s; the environment's dt); with obstacles,
    ``obstacle_margin`` (m, added to the radius against them; it covers a wall segment's half
    thickness) and ``time_horizon_obst`` (s).

    ``deadlock_escape`` (default True) lets a stuck walker sidestep
    (:class:`~.orca_deadlock.DeadlockEscape`): once it has been slower than ``stuck_speed``
    (m/s) for ``stuck_time`` (s) away from its goal, its preferred velocity turns by
    ``escape_angle`` (degrees) for ``escape_time`` (s), to ``escape_side``:
    ``"right_then_random"`` (to its right, the keep-right rule, and to a side drawn from the
    policy's generator, seeded by ``reset``, when a sidestep finds it stuck no nearer its goal),
    ``"right"``, ``"left"`` or ``"random"``. A walker that is never stuck moves as with
    ``deadlock_escape=False``, plain ORCA.
    """

    name = "orca"

    def __init__(
        self,
        neighbor_dist: float = 2.5,
        max_neighbors: int = 10,
        time_horizon: float = 2.0,
        max_speed: float | None = None,
        radius: float = 0.25,
        safety_margin: float = 0.05,
        time_step: float = 0.01,
        obstacle_margin: float = 0.1,
        time_horizon_obst: float = 2.0,
        deadlock_escape: bool = True,
        stuck_speed: float = 0.1,
        stuck_time: float = 1.0,
        escape_time: float = 1.0,
        escape_angle: float = 60.0,
        escape_side: str = "right_then_random",
    ) -> None:
        super().__init__()
        if not isinstance(deadlock_escape, bool):
            raise ValueError(f"deadlock_escape must be true or false, got {deadlock_escape!r}")
        # Built (and its parameters checked) even when off, so a bad value fails either way.
        escape = DeadlockEscape(stuck_speed=stuck_speed, stuck_time=stuck_time,
                                escape_time=escape_time, escape_angle=escape_angle,
                                escape_side=escape_side, time_step=time_step)
        self.deadlock_escape = escape if deadlock_escape else None
        self.neighbor_dist = neighbor_dist
        self.max_neighbors = max_neighbors
        self.time_horizon = time_horizon
        self.max_speed = max_speed
        self.radius = radius
        self.safety_margin = safety_margin
        self.time_step = time_step
        self.obstacle_margin = obstacle_margin
        self.time_horizon_obst = time_horizon_obst

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        if self.deadlock_escape is not None:
            self.deadlock_escape.reset()

    def act(self, observation: np.ndarray, info: WalkerInfo) -> np.ndarray:
        self.explanation = None
        speed = float(info["preferred_speed"])
        max_speed = speed if self.max_speed is None else float(self.max_speed)
        preferred = preferred_velocity(info, speed)
        if self.deadlock_escape is not None:
            goal_offset = np.asarray(info["goal"], float) - np.asarray(info["position"], float)
            preferred = self.deadlock_escape.preferred(
                preferred, info["velocity"], float(np.hypot(*goal_offset)), self.rng)
        neighbours_pos, neighbours_vel = neighbour_arrays(info)
        velocity = orca_velocity(
            info["position"], info["velocity"], preferred,
            neighbours_pos, neighbours_vel,
            radius=self.radius, safety_margin=self.safety_margin,
            neighbor_dist=self.neighbor_dist, max_neighbors=self.max_neighbors,
            time_horizon=self.time_horizon, time_step=self.time_step, max_speed=max_speed,
            obstacle_edges=info.get("obstacle_edges"), obstacle_margin=self.obstacle_margin,
            time_horizon_obst=self.time_horizon_obst,
        )
        return velocity_command(velocity, float(info["heading"]))
