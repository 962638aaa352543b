"""The paper's 26-dimensional state vector, ``x = [v (3), q (20), p (3)]`` (docs/method.md,
section 2).

- ``v``: forward speed (m/s), lateral speed (m/s, positive to the left) and yaw rate (rad/s,
  counter-clockwise positive) of the walker, in its own trunk frame;
- ``q``: 20 joint angles (rad) from :mod:`recursive_crowd_env.gait`;
- ``p``: the attended partner, in one of two frames:

  * ``trunk`` (the paper's, the environment's default): the partner's position (m) in the
    walker's trunk frame and its heading relative to the walker's heading;
  * ``reference``: relative to the walker's reference line, the straight line from its start
    towards its goal: the partner's progress along that line minus the walker's own (m), the
    partner's signed offset from the line (m, positive to the left) and the partner's heading
    relative to the line's direction.

  Relative headings are wrapped to (-pi/2, 3pi/2], so that head-on (pi) sits far from the wrap.

Every function here is vectorised over leading axes and used, unchanged, by the environment for
its observations and by the demonstration generator for the primitives' training data.
"""

from __future__ import annotations

import numpy as np

from .constants import OBS_DIM, SENSING_RADIUS

PARTNER_FRAMES = ("trunk", "reference")

NO_PARTNER = np.array([0.0, 2.0 * SENSING_RADIUS, 0.0])
"""What ``p`` holds when no partner is attended: a walker 5 m to the left, walking the same way,
a configuration that never leads to contact (unlike zeros, which would read as a collision).
``infos[agent]["has_target"]`` is False then."""


# 0-d float64 arrays rather than Python floats: numpy converts a Python float operand anew on
# every call, which on a few walkers costs about as much as the operation itself.
_PI, _THREE_HALVES_PI, _TWO_PI = np.array(np.pi), np.array(1.5 * np.pi), np.array(2.0 * np.pi)


def wrap_angle(angle):
    """Wrap to (-pi, pi]."""
    return _PI - np.mod(_PI - np.asarray(angle, dtype=float), _TWO_PI)


def wrap_relative_heading(angle):
    """Wrap to (-pi/2, 3pi/2], the range of relative headings in the state vector."""
    return _THREE_HALVES_PI - np.mod(_THREE_HALVES_PI - np.asarray(angle, dtype=float), _TWO_PI)


def rotate_to_frame(vector, heading):
    """Express world vectors (..., 2) in frames rotated by ``heading`` (...,) rad."""
    vector = np.asarray(vector, dtype=float)
    c, s = np.cos(heading), np.sin(heading)
    return np.stack([c * vector[..., 0] + s * vector[..., 1],
                     -s * vector[..., 0] + c * vector[..., 1]], axis=-1)


def rotate_to_world(vector, heading):
    """Inverse of :func:`rotate_to_frame`."""
    vector = np.asarray(vector, dtype=float)
    c, s = np.cos(heading), np.sin(heading)
    return np.stack([c * vector[..., 0] - s * vector[..., 1],
                     s * vector[..., 0] + c * vector[..., 1]], axis=-1)


_XXYY = np.array([0, 0, 1, 1])  # x, x, y, y of a vector: see to_frame
_XYXY = np.array([0, 1, 0, 1])  # x, y, x, y: see to_world


def heading_rotation(heading):
    """(N, 4) ``[cos, -sin, sin, cos]`` of headings (N,) rad, for :func:`to_frame` and
    :func:`to_world`: a crowd's cosines and sines, taken once per step and shared."""
    c, s = np.cos(heading), np.sin(heading)
    return np.array([c, -s, s, c]).T.copy()


def to_frame(vector, rotation):
    """:func:`rotate_to_frame` of (N, 2) vectors with :func:`heading_rotation` rows (N, 4).

    ``[x cos + y sin, x (-sin) + y cos]``, summing halves of ``[x, x, y, y] * rotation``:
    element by element the products and sums of :func:`rotate_to_frame`, so the results are
    the same to the bit, in three numpy calls without broadcasting (which, on arrays this
    small, costs more than the arithmetic)."""
    p = vector.take(_XXYY, axis=1) * rotation
    return p[:, :2] + p[:, 2:]


def to_world(vector, rotation):
    """:func:`rotate_to_world` of (N, 2) vectors with :func:`heading_rotation` rows (N, 4):
    ``[x cos + y (-sin), x sin + y cos]``, summing pairs of ``[x, y, x, y] * rotation``."""
    p = vector.take(_XYXY, axis=1) * rotation
    return p[:, 0::2] + p[:, 1::2]


def trunk_velocity(heading, velocity, yaw_rate):
    """(..., 3) forward, lateral (m/s) and yaw rate (rad/s) from world velocity (..., 2)."""
    planar = rotate_to_frame(velocity, heading)
    return np.concatenate([planar, np.asarray(yaw_rate, dtype=float)[..., None]], axis=-1)


def partner_trunk(position, heading, partner_position, partner_heading):
    """(..., 3) the partner in the walker's trunk frame: x, y (m), relative heading (rad)."""
    offset = rotate_to_frame(np.asarray(partner_position, float) - position, heading)
    rel = wrap_relative_heading(np.asarray(partner_heading, float) - heading)
    return np.concatenate([offset, rel[..., None]], axis=-1)


def reference_line(start, goal):
    """Unit direction (..., 2) and heading (...,) of the line from ``start`` towards ``goal``."""
    delta = np.asarray(goal, dtype=float) - np.asarray(start, dtype=float)
    norm = np.linalg.norm(delta, axis=-1, keepdims=True)
    direction = delta / np.where(norm > 1e-9, norm, 1.0)
    direction = np.where(norm > 1e-9, direction, np.array([1.0, 0.0]))
    return direction, np.arctan2(direction[..., 1], direction[..., 0])


def partner_reference(start, goal, position, partner_position, partner_heading,
                      own_progress=None):
    """(..., 3) the partner relative to the walker's reference line (start towards goal).

    x: the partner's progress along the line minus the walker's own (m); y: the partner's offset
    from the line (m, positive to the left of the direction of travel); heading of the partner
    relative to the line (rad). ``own_progress`` (m along the line) overrides the walker's own
    progress, which is how a predicted partner path is set against one's own straight-line
    extrapolation.
    """
    start = np.asarray(start, dtype=float)
    direction, line_heading = reference_line(start, goal)
    normal = np.stack([-direction[..., 1], direction[..., 0]], axis=-1)
    rel = np.asarray(partner_position, dtype=float) - start
    partner_progress = np.sum(rel * direction, axis=-1)
    if own_progress is None:
        own_progress = np.sum((np.asarray(position, dtype=float) - start) * direction, axis=-1)
    lateral = np.sum(rel * normal, axis=-1)
    heading = wrap_relative_heading(np.asarray(partner_heading, float) - line_heading)
    return np.stack([partner_progress - own_progress, lateral, heading], axis=-1)


def build_state_vector(trunk_vel, joints, partner):
    """Concatenate ``[v (3), q (20), p (3)]`` into (..., 26)."""
    out = np.concatenate([np.asarray(trunk_vel, float), np.asarray(joints, float),
                          np.asarray(partner, float)], axis=-1)
    assert out.shape[-1] == OBS_DIM
    return out


def neck_yaw_towards(position, heading, partner_position):
    """Bearing (rad) of the partner in the trunk frame: where the neck turns to look."""
    offset = rotate_to_frame(np.asarray(partner_position, float) - position, heading)
    return np.arctan2(offset[..., 1], offset[..., 0])
