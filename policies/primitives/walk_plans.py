"""A walker's planned motion, and the commands that replay it exactly in the environment.

A plan is a forward speed and a lateral offset from the walker's reference line over time; the
heading follows the path tangent (people turn rather than side-step) and the forward speed is
the planned speed. :func:`commands_from_path` turns the path into a command sequence (forward
m/s, lateral m/s, yaw rate rad/s) for the environment's own command model, and
:func:`within_bounds` accepts it only when every command is inside the action bounds and every
change inside ``MAX_LINEAR_ACCEL`` and ``MAX_YAW_ACCEL``, with a margin, so that the commands
replay exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from recursive_crowd_env.constants import (
    ACTION_HIGH,
    ACTION_LOW,
    MAX_LINEAR_ACCEL,
    MAX_YAW_ACCEL,
    MAX_YAW_RATE,
)
from recursive_crowd_env.state_vector import rotate_to_frame, wrap_angle

__all__ = [
    "LINEAR_ACCEL_LIMIT",
    "WalkPlan",
    "YAW_ACCEL_LIMIT",
    "YAW_RATE_LIMIT",
    "commands_from_path",
    "minimum_jerk",
    "plan_to_world",
    "pulse",
    "smooth_noise",
    "swerve_profile",
    "within_bounds",
]

# Margins below the environment's bounds, so that noise never reaches the clamp.
YAW_RATE_LIMIT = 0.8 * MAX_YAW_RATE
YAW_ACCEL_LIMIT = 0.8 * MAX_YAW_ACCEL
LINEAR_ACCEL_LIMIT = 0.8 * MAX_LINEAR_ACCEL
_LATERAL_SPEED_SHARE = 0.65  # peak lateral rate / forward speed: heading within about 40 deg


def minimum_jerk(tau):
    """Minimum-jerk rise from 0 to 1 over ``tau`` in [0, 1] (clipped outside)."""
    tau = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    return tau ** 3 * (10.0 + tau * (-15.0 + 6.0 * tau))


def pulse(t, start, rise, end, fall):
    """0 -> 1 (minimum jerk over ``rise`` s from ``start``) -> 0 (over ``fall`` s from ``end``)."""
    return minimum_jerk((t - start) / rise) - minimum_jerk((t - end) / fall)


def smooth_noise(rng, t, amplitude, freq_range, n=3):
    """Sum of ``n`` sinusoids (std about ``amplitude``), faded in over the first second.

    The fade keeps frame 0 (walking straight at the nominal speed, yaw rate 0) continuous with
    the frames after it: without it the first step would need a jump in yaw rate.
    """
    out = np.zeros_like(t)
    for _ in range(n):
        f = rng.uniform(*freq_range)
        out += rng.uniform(0.5, 1.5) * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi))
    return amplitude * np.sqrt(2.0 / n) * out * minimum_jerk(t / 1.0)


def _walk(t, along_speed, lateral):
    """Positions (T, 2) in a walker's line frame from its along-line speed and lateral offset."""
    x = np.concatenate([[0.0], np.cumsum(along_speed[1:]) * (t[1] - t[0])])
    return np.stack([x, lateral], axis=-1)


@dataclass
class WalkPlan:
    """A walker's planned motion in its line frame: forward speed s(t) and lateral offset y(t)."""

    speed: np.ndarray
    lateral: np.ndarray

    def along(self, dt):
        lateral_rate = np.gradient(self.lateral, dt)
        return np.sqrt(np.maximum(self.speed ** 2 - lateral_rate ** 2, 0.0))


def plan_to_world(plan: WalkPlan, t, origin, heading):
    """World positions (T, 2) of a plan whose line starts at ``origin`` with ``heading``."""
    local = _walk(t, plan.along(t[1] - t[0]), plan.lateral)
    c, s = np.cos(heading), np.sin(heading)
    return origin + local @ np.array([[c, s], [-s, c]])


def commands_from_path(positions, line_heading, initial_speed, dt):
    """Commands (T-1, 3) that drive a walker exactly along ``positions`` (T, 2).

    The environment's step sets the velocity, then moves by velocity * dt and turns by yaw
    rate * dt; so the velocity at frame k+1 is the finite difference of the path, the heading
    its direction, and the command at step k that velocity in the frame of heading k.
    """
    v = np.empty_like(positions)
    v[0] = initial_speed * np.array([np.cos(line_heading), np.sin(line_heading)])
    v[1:] = np.diff(positions, axis=0) / dt
    heading = np.empty(len(positions))
    heading[0] = line_heading
    direction = np.arctan2(v[1:, 1], v[1:, 0])
    heading[1:] = line_heading + np.cumsum(wrap_angle(np.diff(np.concatenate(
        [[line_heading], direction]))))
    yaw = np.concatenate([[0.0], np.diff(heading) / dt])
    planar = rotate_to_frame(v[1:], heading[:-1])
    commands = np.concatenate([planar, yaw[1:, None]], axis=1)
    return commands, v, heading, yaw


def within_bounds(commands, v, yaw, dt):
    """True when the commands are reached exactly under the environment's bounds, with margin."""
    if np.any(commands < ACTION_LOW + 1e-6) or np.any(commands > ACTION_HIGH - 1e-6):
        return False
    if np.max(np.abs(yaw)) > YAW_RATE_LIMIT:
        return False
    if np.max(np.abs(np.diff(yaw))) / dt > YAW_ACCEL_LIMIT:
        return False
    return np.max(np.hypot(*np.diff(v, axis=0).T)) / dt <= LINEAR_ACCEL_LIMIT


def swerve_profile(t, amplitude_needed, t_on, t_meet, speed, rng):
    """Lateral offset (T,) of a swerve reaching ``amplitude_needed`` m by ``t_meet`` s.

    The rise duration starts at 1.0-1.25 times the time to the meeting and grows until the peak
    lateral rate, acceleration and jerk fit a walker at ``speed`` m/s (turning, not crabbing).
    """
    lead = t_meet - t_on
    rise = rng.uniform(1.0, 1.25) * lead
    for _ in range(60):
        amplitude = amplitude_needed / max(float(minimum_jerk(lead / rise)), 1e-3)
        ok = (1.875 * amplitude / rise <= _LATERAL_SPEED_SHARE * speed
              and 5.77 * amplitude / rise ** 2 <= 0.8 * min(YAW_RATE_LIMIT * speed,
                                                            LINEAR_ACCEL_LIMIT)
              and 60.0 * amplitude / rise ** 3 <= 0.8 * YAW_ACCEL_LIMIT * speed)
        if ok:
            break
        rise *= 1.06
    return amplitude, rise
