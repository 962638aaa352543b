"""How a velocity command moves a walker, shared by the physics and the demonstration generator.

A walker asks for a trunk velocity (forward, lateral, yaw rate). Its planar velocity moves
towards the commanded one by at most ``MAX_LINEAR_ACCEL * dt`` per step and its yaw rate by at
most ``MAX_YAW_ACCEL * dt``: the bounded accelerations a person produces, which keep motion
smooth. The environment applies :func:`command_to_velocity` and lets pymunk integrate positions
and resolve contacts; :func:`integrate_commands` does the same integration without contacts, so
that a recorded command sequence replays in the environment to the same poses.
"""

from __future__ import annotations

import numpy as np

from .constants import ACTION_HIGH, ACTION_LOW, DT, MAX_LINEAR_ACCEL, MAX_YAW_ACCEL
from .gait import gait_sequence
from .state_vector import (
    build_state_vector,
    heading_rotation,
    neck_yaw_towards,
    partner_reference,
    partner_trunk,
    to_world,
    trunk_velocity,
)

_ACTION_LOW = ACTION_LOW.astype(float)
_ACTION_HIGH = ACTION_HIGH.astype(float)
_BOUNDS: dict[int, tuple[np.ndarray, np.ndarray]] = {}


def _action_bounds(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The action bounds repeated for ``n`` walkers (read-only): on arrays this small, numpy's
    same-shape loops cost half of its broadcasting ones."""
    bounds = _BOUNDS.get(n)
    if bounds is None:
        if len(_BOUNDS) > 64:
            _BOUNDS.clear()
        bounds = _BOUNDS[n] = (np.tile(_ACTION_LOW, (n, 1)), np.tile(_ACTION_HIGH, (n, 1)))
        for b in bounds:
            b.flags.writeable = False
    return bounds


def command_to_velocity(heading, velocity, yaw_rate, command, dt=DT,
                        max_linear_accel=MAX_LINEAR_ACCEL, max_yaw_accel=MAX_YAW_ACCEL, *,
                        rotation=None):
    """New world velocity (N, 2) and yaw rate (N,) after one step towards ``command`` (N, 3).

    The command is clipped to the action bounds first; the planar change is limited in norm,
    so a walker turns its velocity and brakes at the same bounded rate in every direction.
    ``rotation``, the :func:`state_vector.heading_rotation` (N, 4) of ``heading``, may be
    passed instead of ``heading`` when it is at hand (as the physics has it every step).
    """
    # np.maximum/np.minimum rather than np.clip: the same floats, at a fraction of the cost.
    command = np.asarray(command, dtype=float).reshape(-1, 3)
    low, high = _action_bounds(command.shape[0])
    command = np.minimum(np.maximum(command, low), high)
    if rotation is None:
        rotation = heading_rotation(np.asarray(heading, dtype=float).reshape(-1))
    velocity = np.asarray(velocity, dtype=float).reshape(-1, 2)
    change = to_world(command[:, :2], rotation) - velocity
    norm = np.hypot(change[:, 0], change[:, 1])
    limit = max_linear_accel * dt
    if 1e-12 <= limit < np.inf:
        # The same floats as the general form below, in two numpy calls instead of four:
        # limit / limit is exactly 1, and fmax ignores a NaN norm as the comparison does.
        scale = limit / np.fmax(norm, limit)
    else:
        scale = np.where(norm > limit, limit / np.maximum(norm, 1e-12), 1.0)
    new_velocity = velocity + change * scale[:, None]
    yaw_limit = max_yaw_accel * dt
    yaw_rate = np.asarray(yaw_rate, float).reshape(-1)
    new_yaw = yaw_rate + np.minimum(np.maximum(command[:, 2] - yaw_rate, -yaw_limit), yaw_limit)
    return new_velocity, new_yaw


def integrate_commands(position, heading, velocity, yaw_rate, commands, dt=DT):
    """Poses of one walker driven by ``commands`` (T, 3) from the given state, without contacts.

    Returns ``(positions (T+1, 2), headings (T+1,), velocities (T+1, 2), yaw_rates (T+1,))``
    with row 0 the initial state; headings are not wrapped (as pymunk keeps them).
    """
    commands = np.asarray(commands, dtype=float).reshape(-1, 3)
    n = commands.shape[0]
    positions = np.empty((n + 1, 2))
    headings = np.empty(n + 1)
    velocities = np.empty((n + 1, 2))
    yaws = np.empty(n + 1)
    positions[0], headings[0] = position, heading
    velocities[0], yaws[0] = velocity, yaw_rate
    for t in range(n):
        v, w = command_to_velocity(headings[t], velocities[t], yaws[t], commands[t], dt)
        velocities[t + 1], yaws[t + 1] = v[0], w[0]
        positions[t + 1] = positions[t] + velocities[t + 1] * dt
        headings[t + 1] = headings[t] + yaws[t + 1] * dt
    return positions, headings, velocities, yaws


def lateral_acceleration(trunk_velocities, dt=DT):
    """Finite-difference lateral acceleration (T,) of a trunk-velocity series, 0 at frame 0."""
    lateral = np.asarray(trunk_velocities, dtype=float)[:, 1]
    out = np.zeros_like(lateral)
    out[1:] = np.diff(lateral) / dt
    return out


def state_sequence(positions, headings, velocities, yaw_rates, partner_positions,
                   partner_headings, dt=DT, frame="trunk", start=None, goal=None,
                   attended=None, phase0=0.0):
    """The (T, 26) state vectors of one walker over a recorded motion with one partner.

    ``attended`` (T,) bool says at which frames the partner is attended (the neck turns to it);
    by default always. Partner dims are those of ``frame`` ("trunk" or "reference", the latter
    needing the walker's ``start`` and ``goal``). The environment computes its observations with
    the same functions, step by step.
    """
    positions = np.asarray(positions, float)
    headings = np.asarray(headings, float)
    v = trunk_velocity(headings, velocities, yaw_rates)
    neck = neck_yaw_towards(positions, headings, partner_positions)
    if attended is not None:
        neck = np.where(attended, neck, 0.0)
    joints = gait_sequence(v, lateral_acceleration(v, dt), neck, dt, phase0=phase0)
    if frame == "trunk":
        partner = partner_trunk(positions, headings, partner_positions, partner_headings)
    elif frame == "reference":
        if start is None or goal is None:
            raise ValueError("frame='reference' needs the walker's start and goal")
        partner = partner_reference(start, goal, positions, partner_positions, partner_headings)
    else:
        raise ValueError(f"unknown partner frame {frame!r}; expected 'trunk' or 'reference'")
    return build_state_vector(v, joints, partner)
