"""Leaving an ORCA deadlock: a sidestep of the preferred velocity once a walker is stuck.

Reciprocal avoidance has standstills in which every agent's ORCA velocity is nearly zero while
none is at its goal: two flows meeting in a door and holding each other there, a walker pressed
against the wall its straight line to the goal runs into. RVO2's examples add a tiny random
vector to every preferred velocity at every step ("Perturb a little to avoid deadlocks due to
perfect symmetry"); that breaks an exact symmetry, not a standoff held by neighbours and walls.
Here the perturbation is large and rare: once a walker has been slower than ``stuck_speed`` for
``stuck_time`` s away from its goal, its preferred velocity turns by ``escape_angle`` for
``escape_time`` s. By default (``escape_side="right_then_random"``) the first turn is to the
walker's right, the keep-right rule of pedestrian traffic: two walkers stuck face to face step
apart, where sides drawn for each of them would send them into each other half the time. When a
walker is stuck again no nearer its goal (by :data:`STUCK_GOAL_DISTANCE`) than at its previous
sidestep, keeping right has not freed it (a door too narrow for two, where one of them has to
give way) and the side is drawn from the policy's seeded generator. ``"right"``, ``"left"`` and
``"random"`` always take that side or always draw it. A walker that is never stuck walks exactly
as plain ORCA and draws nothing from the generator.
"""

from __future__ import annotations

import math

import numpy as np

#: Within this distance of its goal (m) a slow walker is arriving, not stuck.
STUCK_GOAL_DISTANCE = 0.5

#: Where a sidestep turns (see :class:`DeadlockEscape`).
ESCAPE_SIDES = ("right_then_random", "right", "left", "random")


class DeadlockEscape:
    """The stuck detector and sidestep of one ORCA walker.

    Parameters
    ----------
    stuck_speed : float
        Speed (m/s) under which the walker counts as stopped.
    stuck_time : float
        How long (s) it must stay stopped, farther than :data:`STUCK_GOAL_DISTANCE` from its
        goal, before it sidesteps.
    escape_time : float
        How long (s) the sidestep lasts; then the walker heads for its goal again and the stuck
        clock restarts.
    escape_angle : float
        Angle (degrees, in (0, 180]) by which the preferred velocity turns.
    escape_side : {"right_then_random", "right", "left", "random"}
        Where it turns: to the walker's right, then to a side drawn with equal probability for
        each further sidestep that finds it no nearer its goal; always to its right; always to
        its left; always a drawn side.
    time_step : float
        Control period (s): the time that passes between two calls of :meth:`preferred`.
    """

    def __init__(self, stuck_speed: float = 0.1, stuck_time: float = 1.0,
                 escape_time: float = 1.0, escape_angle: float = 60.0,
                 escape_side: str = "right_then_random", time_step: float = 0.01) -> None:
        for name, value in (("stuck_speed", stuck_speed), ("stuck_time", stuck_time),
                            ("escape_time", escape_time), ("time_step", time_step)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        if not (isinstance(escape_angle, (int, float)) and 0 < escape_angle <= 180):
            raise ValueError(f"escape_angle must be in (0, 180] degrees, got {escape_angle!r}")
        if escape_side not in ESCAPE_SIDES:
            raise ValueError(f"escape_side must be one of {ESCAPE_SIDES}, got {escape_side!r}")
        self.escape_side = escape_side
        self.stuck_speed = float(stuck_speed)
        self.stuck_steps = max(1, round(stuck_time / time_step))
        self.escape_steps = max(1, round(escape_time / time_step))
        self.escape_angle = math.radians(escape_angle)
        self.reset()

    def reset(self) -> None:
        """Forget the stuck clock and any sidestep under way (a new episode)."""
        self._slow_steps = 0
        self._escape_left = 0
        self._rotation = (1.0, 0.0)  # cos, sin of the sidestep's turn
        self._last_escape_distance = math.inf  # distance to the goal at the latest sidestep

    @property
    def escaping(self) -> bool:
        """Whether a sidestep is under way."""
        return self._escape_left > 0

    def preferred(self, preferred: np.ndarray, velocity: np.ndarray, distance_to_goal: float,
                  rng: np.random.Generator) -> np.ndarray:
        """The preferred velocity (m/s, (2,)) to hand to ORCA on this step.

        ``preferred`` is the velocity straight at the goal (m/s), ``velocity`` the walker's
        current one (m/s), ``distance_to_goal`` in m; ``rng`` draws the side of a sidestep
        whose side is drawn. Returns ``preferred`` itself unless a sidestep is under way.
        """
        if self._escape_left == 0:
            slow = (math.hypot(float(velocity[0]), float(velocity[1])) < self.stuck_speed
                    and distance_to_goal > STUCK_GOAL_DISTANCE)
            self._slow_steps = self._slow_steps + 1 if slow else 0
            if self._slow_steps <= self.stuck_steps:
                return preferred
            draw = self.escape_side == "random" or (
                self.escape_side == "right_then_random"
                and distance_to_goal > self._last_escape_distance - STUCK_GOAL_DISTANCE)
            self._last_escape_distance = distance_to_goal
            if draw:
                side = 1.0 if rng.random() < 0.5 else -1.0
            else:
                side = 1.0 if self.escape_side == "left" else -1.0  # +1: counter-clockwise
            self._rotation = (math.cos(self.escape_angle), side * math.sin(self.escape_angle))
            self._escape_left = self.escape_steps
            self._slow_steps = 0
        self._escape_left -= 1
        c, s = self._rotation
        px, py = float(preferred[0]), float(preferred[1])
        return np.array([c * px - s * py, s * px + c * py])
