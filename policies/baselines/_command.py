"""Shared plumbing of the holonomic baselines: preferred velocity and world-to-trunk command.

The baselines plan a world-frame velocity as if the walker were a holonomic disc. The walker
itself takes a trunk-frame command ``(forward m/s, lateral m/s, yaw rate rad/s)``, so the planned
velocity is split along the walker's heading and its left, and the heading is steered towards
the direction of travel so that the walker ends up walking forwards rather than crabbing.
"""

from __future__ import annotations

import numpy as np

from recursive_crowd_env.infos import WalkerInfo
from recursive_crowd_env.state_vector import wrap_angle

#: Gain of the heading controller, 1/s (same gain as ``policies.base.goal_velocity``).
YAW_GAIN = 2.0
#: Below this planned speed (m/s) the direction of travel is not meaningful: hold the heading.
TURN_SPEED = 0.05
#: Time constant (s) of the approach to the goal: the preferred speed falls to ``d / ARRIVAL_TIME``
#: inside ``preferred_speed * ARRIVAL_TIME`` of the goal, so a walker settles on its goal instead
#: of overshooting and circling it.
ARRIVAL_TIME = 0.5


def preferred_velocity(
    info: WalkerInfo, speed: float | None = None, arrival_time: float = ARRIVAL_TIME
) -> np.ndarray:
    """World-frame velocity (m/s, (2,)) straight at the goal at the preferred speed.

    ``speed`` overrides ``info["preferred_speed"]`` (m/s). Within ``speed * arrival_time`` (m)
    of the goal the speed is ``distance / arrival_time`` so the walker decelerates onto it.
    """
    position = np.asarray(info["position"], dtype=float)
    goal = np.asarray(info["goal"], dtype=float)
    speed = float(info["preferred_speed"] if speed is None else speed)
    delta = goal - position
    distance = float(np.hypot(delta[0], delta[1]))
    if distance < 1e-9:
        return np.zeros(2)
    return delta / distance * min(speed, distance / arrival_time)


def velocity_command(
    velocity_world: np.ndarray, heading: float, yaw_gain: float = YAW_GAIN
) -> np.ndarray:
    """Trunk command (float32 (3,): forward m/s, lateral m/s, yaw rate rad/s) for a world velocity.

    The forward and lateral components are ``velocity_world`` (m/s) projected on the heading
    (rad) and on its left normal; the yaw rate is ``yaw_gain`` (1/s) times the bearing of the
    velocity relative to the heading, and zero when the planned speed is below ``TURN_SPEED``.
    The environment clips the command to its action bounds.
    """
    vx, vy = float(velocity_world[0]), float(velocity_world[1])
    c, s = np.cos(heading), np.sin(heading)
    forward = c * vx + s * vy
    lateral = -s * vx + c * vy
    speed = np.hypot(vx, vy)
    yaw_rate = 0.0
    if speed > TURN_SPEED:
        yaw_rate = yaw_gain * float(wrap_angle(np.arctan2(vy, vx) - heading))
    return np.array([forward, lateral, yaw_rate], dtype=np.float32)


def neighbour_arrays(info: WalkerInfo) -> tuple[np.ndarray, np.ndarray]:
    """Positions (K, 2) m and velocities (K, 2) m/s of the neighbours listed in ``info``."""
    neighbours = info.get("neighbours") or {}
    if not neighbours:
        return np.zeros((0, 2)), np.zeros((0, 2))
    items = [neighbours[name] for name in sorted(neighbours)]
    positions = np.array([np.asarray(n["position"], dtype=float) for n in items]).reshape(-1, 2)
    velocities = np.array([np.asarray(n["velocity"], dtype=float) for n in items]).reshape(-1, 2)
    return positions, velocities
