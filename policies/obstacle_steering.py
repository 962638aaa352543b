"""Keeping the reference agents off the obstacles they sense, when they walk to their goal and
when they follow a plan.

Two rules, both from what a walker senses (its goal and ``info["obstacle_edges"]``, never a
map), both inactive when it senses no obstacle:

- **The goal-seeking command.** When the straight line to the goal comes within ``clearance``
  of a sensed obstacle over the next ``lookahead`` m, the walker heads instead for the
  direction nearest the goal's (in steps of ``step_deg`` either side) whose line stays clear,
  keeping the side it chose for as long as the goal stays blocked: it walks along the
  obstacle's free side, as the goal's direction projected on the wall would, and turns round
  the wall's end. With the line clear the command is the plain one of
  :func:`policies.base.goal_velocity`.
- **The approach limit.** Whatever the command (a plan's or the goal-seeking one), its planar
  velocity towards each sensed obstacle is cut to the speed the walker can still brake from
  before its disc is within ``reach`` of the obstacle, ``sqrt(2 decel (d - reach))`` at a
  distance ``d``: a plan that leads into a wall slides along it instead, as ORCA's obstacle
  half-planes make a walker do (RVO2 takes them as hard constraints too). The walker's
  acceleration bound (3 m/s^2) is more than ``decel`` so that it can follow the limit.

A walker with ``kinematics="unicycle"`` loses the lateral part of the command, so the limit
holds for it only once it has turned.
"""

from __future__ import annotations

import math

import numpy as np

from recursive_crowd_env.constants import (
    ACTION_HIGH,
    ACTION_LOW,
    MAX_YAW_RATE,
    WALKER_RADIUS,
)

from .base import goal_velocity
from .obstacle_constraints import ObstacleConstraint


class ObstacleSteering:
    """The two rules above for one walker (it keeps the side of its detour between steps).

    Args:
        clearance: m from an obstacle's surface (a wall segment's centre line less its half
            thickness) the walker's centre keeps on its way to the goal.
        lookahead: m of the line to the goal that must be clear (less where the goal is
            nearer).
        step_deg: degrees between the headings tried either side of the goal's direction.
        reach: m from an obstacle's surface inside which the walker's centre may not move
            towards it.
        decel: m/s^2, the braking the approach limit allows for.
        recovery: 1/s, the speed (per m inside ``reach``, at most 0.3 m/s) at which a walker
            found inside ``reach`` moves back out.
    """

    def __init__(self, clearance: float = WALKER_RADIUS + 0.2, lookahead: float = 1.5,
                 step_deg: float = 15.0, reach: float = WALKER_RADIUS + 0.15,
                 decel: float = 2.0, recovery: float = 5.0):
        self.clearance = float(clearance)
        self.lookahead = float(lookahead)
        self.reach = float(reach)
        self.decel = float(decel)
        self.recovery = float(recovery)
        k = np.arange(1, int(180 // step_deg) + 1)
        self.offsets = np.deg2rad(step_deg) * k  # either side of the goal's direction
        self.side = 0

    def reset(self) -> None:
        self.side = 0

    def command(self, info, obstacles: ObstacleConstraint, command=None) -> np.ndarray:
        """The trunk command (3,) for the walker of ``info`` among ``obstacles``: ``command``
        (a plan's) or the goal-seeking one when None, under the approach limit."""
        if command is None:
            command = self.goal_command(info, obstacles)
        return self.limit(command, info, obstacles)

    def goal_command(self, info, obstacles: ObstacleConstraint) -> np.ndarray:
        """Walk to the goal, along the free side of an obstacle in the way."""
        position = np.asarray(info["position"], dtype=float)
        delta = np.asarray(info["goal"], dtype=float) - position
        distance = float(np.hypot(*delta))
        if distance < 1e-9:
            return goal_velocity(info)
        goal_angle = math.atan2(delta[1], delta[0])
        length = min(self.lookahead, distance)
        here = float(obstacles.distance(position))
        need = min(self.clearance, here)  # a walker already closer may not come closer
        s = np.linspace(0.05, 1.0, 12) * length
        if self._clearances(obstacles, position, np.array([goal_angle]), s)[0] >= need:
            self.side = 0
            return goal_velocity(info)
        sides = (1, -1) if self.side >= 0 else (-1, 1)
        angles = goal_angle + np.concatenate([side * self.offsets for side in sides])
        gaps = self._clearances(obstacles, position, angles, s)
        clear = np.flatnonzero(gaps >= need)
        if len(clear):
            # The least deviation from the goal's direction; once a side is chosen, the other
            # only from a deviation 45 degrees larger, so that a walker facing a wall square
            # on does not swing between its ends.
            n = len(self.offsets)
            switch = np.deg2rad(45.0) if self.side else 0.0
            deviation = np.concatenate([self.offsets, self.offsets + switch])
            k = int(clear[np.argmin(deviation[clear])])
            self.side = sides[0] if k < n else sides[1]
        else:
            k = int(np.argmax(gaps))
        return self._heading_command(info, float(angles[k]))

    @staticmethod
    def _clearances(obstacles, position, angles, s) -> np.ndarray:
        """Smallest distance (m) to ``obstacles`` along each straight line from ``position``
        at ``angles`` (A,) over the distances ``s`` (S,)."""
        directions = np.stack([np.cos(angles), np.sin(angles)], axis=-1)
        points = position + directions[:, None, :] * s[None, :, None]
        return obstacles.distance(points).min(axis=-1)

    @staticmethod
    def _heading_command(info, angle: float) -> np.ndarray:
        """Walk at the preferred speed towards ``angle`` (rad, world frame), turning to it."""
        speed = float(info["preferred_speed"])
        bearing = (angle - float(info["heading"]) + math.pi) % (2 * math.pi) - math.pi
        forward = speed * max(math.cos(bearing), 0.0)
        lateral = speed * math.sin(bearing)
        yaw = float(np.clip(2.0 * bearing, -MAX_YAW_RATE, MAX_YAW_RATE))
        return np.array([forward, lateral, yaw], dtype=np.float32)

    def limit(self, command, info, obstacles: ObstacleConstraint) -> np.ndarray:
        """``command`` with its planar velocity towards each obstacle cut to what the walker
        can brake from before it is within ``reach``; unchanged when nothing is cut."""
        position = np.asarray(info["position"], dtype=float)
        heading = float(info["heading"])
        c, s = math.cos(heading), math.sin(heading)
        forward, lateral = float(command[0]), float(command[1])
        velocity = np.array([c * forward - s * lateral, s * forward + c * lateral])
        away, distance = obstacles.away(position)
        # Inside ``reach`` (pushed there by a neighbour) the walker steps back out of it.
        allowed = np.where(distance >= self.reach,
                           np.sqrt(2.0 * self.decel * np.maximum(distance - self.reach, 0.0)),
                           -np.minimum(self.recovery * (self.reach - distance), 0.5))
        cut = False
        for k in np.argsort(distance, kind="stable").tolist():
            toward = -float(velocity @ away[k])
            if toward > allowed[k]:
                velocity = velocity + (toward - allowed[k]) * away[k]
                cut = True
        if not cut:
            return np.asarray(command, dtype=np.float32)
        trunk = np.array([c * velocity[0] + s * velocity[1], -s * velocity[0] + c * velocity[1]])
        clipped = np.clip(trunk, ACTION_LOW[:2], ACTION_HIGH[:2])
        # The action bounds may undo part of the cut: then the whole velocity is scaled down,
        # which keeps its direction and brings every approach under its limit (a step back
        # out of ``reach`` is left to the next steps).
        world = np.array([c * clipped[0] - s * clipped[1], s * clipped[0] + c * clipped[1]])
        toward = -(away @ world)
        limit = np.maximum(allowed, 0.0)
        over = toward > limit + 1e-9
        if over.any():
            clipped = clipped * float(np.min(limit[over] / toward[over]))
        return np.array([clipped[0], clipped[1], command[2]], dtype=np.float32)
