"""Physical constants of the crowd, with units (docs/method.md, section 1)."""

from __future__ import annotations

import numpy as np

DT = 0.01
"""Simulation step, s (the paper's motion capture ran at 100 Hz)."""

WALKER_RADIUS = 0.25
"""Radius of a walker's disc, m."""

WALKER_MASS = 70.0
"""Mass of a walker, kg."""

COLLISION_DISTANCE = 2 * WALKER_RADIUS
"""Centre distance below which two walkers are in contact, m (the paper's 0.5 m threshold)."""

SENSING_RADIUS = 2.5
"""Walkers closer than this are observed, m (the paper's capture region)."""

MAX_FORWARD_SPEED = 2.0
"""Fastest forward walking speed a command may ask for, m/s (a brisk walk)."""

MAX_BACKWARD_SPEED = 0.5
"""Fastest backward step, m/s."""

MAX_LATERAL_SPEED = 0.5
"""Fastest side step, m/s."""

MAX_YAW_RATE = 2.0
"""Fastest turn, rad/s (about 115 degrees per second)."""

MAX_LINEAR_ACCEL = 3.0
"""Bound on the change of planar velocity, m/s^2 (a person stops from 1.3 m/s in about 0.45 s)."""

MAX_YAW_ACCEL = 10.0
"""Bound on the change of yaw rate, rad/s^2."""

ACTION_LOW = np.array([-MAX_BACKWARD_SPEED, -MAX_LATERAL_SPEED, -MAX_YAW_RATE], dtype=np.float32)
"""Lower bounds of an action ``(forward m/s, lateral m/s, yaw rate rad/s)``."""
ACTION_HIGH = np.array([MAX_FORWARD_SPEED, MAX_LATERAL_SPEED, MAX_YAW_RATE], dtype=np.float32)
"""Upper bounds of an action ``(forward m/s, lateral m/s, yaw rate rad/s)``."""

OBS_DIM = 26
"""Dimensions of the paper's state vector (unitless count)."""
N_JOINTS = 20
"""Joint angles in the state vector (count; each in rad)."""
VELOCITY_DIMS = slice(0, 3)
"""The state vector's trunk velocity ``v``: forward m/s, lateral m/s, yaw rate rad/s."""
JOINT_DIMS = slice(3, 23)
"""The state vector's joint angles ``q``, rad."""
SELF_DIMS = slice(0, 23)
"""The walker's own dims, ``[v, q]``."""
PARTNER_DIMS = slice(23, 26)
"""The partner dims ``p``: x m, y m, relative heading rad."""
