"""A deterministic gait model: the 20 whole-body joint angles of a walking disc.

Disc bodies have no joints, yet the paper's state vector carries 20 joint angles. This model
produces them from a walker's motion so that the same function serves the environment's
observations and the demonstrations the interaction primitives learn from (docs/method.md,
section 2):

- a gait phase advances with a cadence that grows with speed (stride frequency
  ``0.35 + 0.45 * speed`` Hz: 0.94 Hz, i.e. 1.9 steps/s, at 1.3 m/s, as measured in adults);
- stride amplitudes grow with speed (scale ``speed / 1.3``, capped at 1.25) and vanish at rest,
  where every joint returns to the neutral pose;
- the left and right legs are half a cycle apart, the arms swing in counter-phase to the legs;
- the trunk leans into lateral acceleration and turns (``atan(a_lat / g)``, capped at 15 deg),
  and forward with speed;
- the neck turns towards the attended partner (capped at 60 deg).

Ranges at 1.3 m/s follow published sagittal-plane gait curves (Winter, *Biomechanics and Motor
Control of Human Movement*): hip flexion -10..+30 deg, knee 0..60, ankle -15..+10, shoulder
flexion +-15, elbow 20..45.
"""

from __future__ import annotations

import numpy as np

JOINT_NAMES: tuple[str, ...] = (
    "trunk_lean_lateral",     # roll, positive leaning to the left
    "trunk_lean_forward",     # pitch, positive leaning forward
    "trunk_rotation",         # yaw of thorax against pelvis
    "pelvis_rotation",        # yaw of pelvis against the heading
    "neck_yaw",               # positive looking left
    "neck_pitch",             # positive looking down
    "left_hip_flexion",
    "left_hip_abduction",
    "left_knee_flexion",
    "left_ankle_dorsiflexion",
    "right_hip_flexion",
    "right_hip_abduction",
    "right_knee_flexion",
    "right_ankle_dorsiflexion",
    "left_shoulder_flexion",
    "left_shoulder_abduction",
    "left_elbow_flexion",
    "right_shoulder_flexion",
    "right_shoulder_abduction",
    "right_elbow_flexion",
)
N_JOINTS = len(JOINT_NAMES)

_LIMITS_DEG = {
    "trunk_lean_lateral": (-15, 15), "trunk_lean_forward": (-10, 15),
    "trunk_rotation": (-8, 8), "pelvis_rotation": (-8, 8),
    "neck_yaw": (-60, 60), "neck_pitch": (-10, 10),
    "left_hip_flexion": (-15, 40), "left_hip_abduction": (-8, 8),
    "left_knee_flexion": (0, 75), "left_ankle_dorsiflexion": (-20, 15),
    "right_hip_flexion": (-15, 40), "right_hip_abduction": (-8, 8),
    "right_knee_flexion": (0, 75), "right_ankle_dorsiflexion": (-20, 15),
    "left_shoulder_flexion": (-20, 20), "left_shoulder_abduction": (0, 10),
    "left_elbow_flexion": (15, 55),
    "right_shoulder_flexion": (-20, 20), "right_shoulder_abduction": (0, 10),
    "right_elbow_flexion": (15, 55),
}
JOINT_LIMITS = np.deg2rad(np.array([_LIMITS_DEG[n] for n in JOINT_NAMES], dtype=float))
"""(20, 2) lower and upper bound of every joint, rad: the model never leaves them."""

NEUTRAL_POSE = np.deg2rad(np.array(
    [20.0 if n.endswith("elbow_flexion") else 0.0 for n in JOINT_NAMES], dtype=float))
"""Joint angles at rest, rad: upright, arms hanging with relaxed elbows."""

REFERENCE_SPEED = 1.3
"""Speed at which the stride amplitudes equal the published curves, m/s."""

GRAVITY = 9.81
"""m/s^2."""

_MAX_AMPLITUDE = 1.25
_MAX_LEAN = np.deg2rad(15.0)
_MAX_NECK = np.deg2rad(60.0)
_D = np.deg2rad


def stride_frequency(speed: np.ndarray) -> np.ndarray:
    """Strides per second (one stride = a left and a right step) at ``speed`` m/s."""
    return 0.35 + 0.45 * np.minimum(speed, 2.5)


def gait_step(phase, trunk_velocity, lateral_accel, neck_yaw, dt):
    """Advance the gait phase of N walkers by ``dt`` s and return their joint angles.

    Args:
        phase: (N,) gait phase, rad.
        trunk_velocity: (N, 3) forward m/s, lateral m/s, yaw rate rad/s.
        lateral_accel: (N,) lateral acceleration in the trunk frame, m/s^2 (without the
            centripetal part, which is added here from speed and yaw rate).
        neck_yaw: (N,) bearing of the attended partner in the trunk frame, rad (0 when none).
        dt: step, s.

    Returns:
        ``(new_phase (N,), joints (N, 20))``, the joints in ``JOINT_NAMES`` order, rad.
    """
    phase = np.asarray(phase, dtype=float)
    v = np.asarray(trunk_velocity, dtype=float).reshape(-1, 3)
    speed = np.hypot(v[:, 0], v[:, 1])
    new_phase = np.mod(phase + _TWO_PI * stride_frequency(speed) * dt, _TWO_PI)
    return new_phase, _joint_angles(new_phase.reshape(-1), v, speed, lateral_accel, neck_yaw)


def joint_angles(phase, trunk_velocity, lateral_accel, neck_yaw):
    """The 20 joint angles (N, 20), rad, of walkers at gait ``phase`` moving as given."""
    v = np.asarray(trunk_velocity, dtype=float).reshape(-1, 3)
    phase = np.asarray(phase, dtype=float).reshape(-1)
    return _joint_angles(phase, v, np.hypot(v[:, 0], v[:, 1]), lateral_accel, neck_yaw)


# The joints, in JOINT_NAMES order, each of the form
#     base + (gain * a) * (offset + slope * f(phase + shift)),   f = cos, sin or 1,
# with the left leg at ``L = phase`` and the right one at ``R = L + pi`` (the arms swing against
# the legs). The table is written so that every element goes through the products and sums of
# its joint's own formula (a factor 1 or a term -0.0 changes no float), which lets all of them
# be one array expression. In degrees:
#   trunk_rotation     -4 a cos L          pelvis_rotation      4 a cos L
#   hip flexion        a (10 + 20 cos)     hip abduction        4 a sin
#   knee flexion       30 a (1 - cos(. - 1.2))   ankle          a (-2.5 + 12.5 sin(. + 0.4))
#   shoulder flexion   15 a cos            elbow flexion        20 + 12.5 a (1 - cos)
#   trunk forward lean, neck pitch, shoulder abduction: 3 a
# (hips, knees and ankles at their own leg's phase, shoulders and elbows at the other leg's).
# The lateral lean and the neck are set apart, then clipped.
_LEGS = np.array([-0.0, np.pi] * 3)                  # L, R, L, R, L, R plus
_SHIFT = np.array([-0.0, -0.0, -1.2, -1.2, 0.4, 0.4])  # these; f = [cos of them, sin of them, 1]
_COS_L, _COS_R, _COS_L_KNEE, _COS_R_KNEE = 0, 1, 2, 3
_SIN_L, _SIN_R, _SIN_L_ANKLE, _SIN_R_ANKLE = 6, 7, 10, 11
_ONE = 12
_Z = -0.0
_TABLE = np.array([
    # base      gain      offset    slope     f
    [_Z,        1.0,      _Z,       1.0,      _ONE],          # trunk_lean_lateral (apart)
    [_Z,        _D(3.0),  _Z,       1.0,      _ONE],          # trunk_lean_forward
    [_Z,        -_D(4.0), _Z,       1.0,      _COS_L],        # trunk_rotation
    [_Z,        _D(4.0),  _Z,       1.0,      _COS_L],        # pelvis_rotation
    [_Z,        1.0,      _Z,       1.0,      _ONE],          # neck_yaw (apart)
    [_Z,        _D(3.0),  _Z,       1.0,      _ONE],          # neck_pitch
    [_Z,        1.0,      _D(10.0), _D(20.0), _COS_L],        # left_hip_flexion
    [_Z,        _D(4.0),  _Z,       1.0,      _SIN_L],        # left_hip_abduction
    [_Z,        _D(30.0), 1.0,      -1.0,     _COS_L_KNEE],   # left_knee_flexion
    [_Z,        1.0,      _D(-2.5), _D(12.5), _SIN_L_ANKLE],  # left_ankle_dorsiflexion
    [_Z,        1.0,      _D(10.0), _D(20.0), _COS_R],        # right_hip_flexion
    [_Z,        _D(4.0),  _Z,       1.0,      _SIN_R],        # right_hip_abduction
    [_Z,        _D(30.0), 1.0,      -1.0,     _COS_R_KNEE],   # right_knee_flexion
    [_Z,        1.0,      _D(-2.5), _D(12.5), _SIN_R_ANKLE],  # right_ankle_dorsiflexion
    [_Z,        _D(15.0), _Z,       1.0,      _COS_R],        # left_shoulder_flexion
    [_Z,        _D(3.0),  _Z,       1.0,      _ONE],          # left_shoulder_abduction
    [_D(20.0),  _D(12.5), 1.0,      -1.0,     _COS_R],        # left_elbow_flexion
    [_Z,        _D(15.0), _Z,       1.0,      _COS_L],        # right_shoulder_flexion
    [_Z,        _D(3.0),  _Z,       1.0,      _ONE],          # right_shoulder_abduction
    [_D(20.0),  _D(12.5), 1.0,      -1.0,     _COS_L],        # right_elbow_flexion
])
_BASE, _GAIN, _OFFSET, _SLOPE = _TABLE[:, :4].T.copy()
_F = _TABLE[:, 4].astype(np.intp)
# The clipped joints' bounds (no bound on the others: max(x, -inf) is x).
_LOW, _HIGH = np.full(N_JOINTS, -np.inf), np.full(N_JOINTS, np.inf)
_LOW[[0, 4]], _HIGH[[0, 4]] = (-_MAX_LEAN, -_MAX_NECK), (_MAX_LEAN, _MAX_NECK)
# The scalars of the step as 0-d float64 arrays: numpy converts a Python float operand anew on
# every call, which on a few walkers costs about as much as the operation itself.
_REFERENCE_SPEED, _AMPLITUDE_CAP, _GRAVITY, _TWO_PI = (
    np.array(x) for x in (REFERENCE_SPEED, _MAX_AMPLITUDE, GRAVITY, 2.0 * np.pi))
_TILED: dict[int, tuple[np.ndarray, ...]] = {}


def _tiled(n: int) -> tuple[np.ndarray, ...]:
    """The table's constants repeated for ``n`` walkers (read-only): numpy's same-shape loops
    cost a fraction of its broadcasting ones on arrays this small."""
    tiles = _TILED.get(n)
    if tiles is None:
        if len(_TILED) > 64:
            _TILED.clear()
        tiles = tuple(np.tile(c, (n, 1)) for c in (_SHIFT, _BASE, _OFFSET, _SLOPE, _LOW, _HIGH)
                      ) + (np.ones((n, 1)),)
        for t in tiles:
            t.flags.writeable = False
        _TILED[n] = tiles
    return tiles


def _joint_angles(phase, v, speed, lateral_accel, neck_yaw):
    """:func:`joint_angles` from flat ``phase`` (N,), ``v`` (N, 3) and ``speed`` (N,).

    One array expression for all joints instead of a few numpy calls per joint: a small crowd's
    step is mostly the fixed cost of numpy calls."""
    shift, base, offset, slope, low, high, one = _tiled(phase.shape[0])
    a = np.minimum(speed / _REFERENCE_SPEED, _AMPLITUDE_CAP)
    lateral = np.asarray(lateral_accel, dtype=float).reshape(-1) + v[:, 0] * v[:, 2]
    angle = (phase[:, None] + _LEGS) + shift
    f = np.concatenate([np.cos(angle), np.sin(angle), one], axis=1).take(_F, axis=1)
    q = base + (a[:, None] * _GAIN) * (offset + slope * f)
    q[:, 0] = np.arctan(lateral / _GRAVITY)
    q[:, 4] = np.asarray(neck_yaw, dtype=float).reshape(-1)
    return np.minimum(np.maximum(q, low), high)


def gait_sequence(trunk_velocities, lateral_accels, neck_yaws, dt, phase0=0.0):
    """Joint angles (T, 20) of one walker over a recorded motion, by repeated ``gait_step``.

    Frame 0 is the pose at ``phase0`` (the environment's reset); every later frame advances the
    phase by one ``gait_step``, the loop the environment runs step by step, so the angles are
    those of a walker that moves the same way in the environment.
    """
    v = np.asarray(trunk_velocities, dtype=float).reshape(-1, 3)
    lat = np.asarray(lateral_accels, dtype=float).reshape(-1)
    neck = np.asarray(neck_yaws, dtype=float).reshape(-1)
    out = np.empty((v.shape[0], N_JOINTS))
    phase = np.array([phase0], dtype=float)
    if v.shape[0]:
        out[0] = joint_angles(phase, v[:1], lat[:1], neck[:1])[0]
    for t in range(1, v.shape[0]):
        phase, out[t] = gait_step(phase, v[t:t + 1], lat[t:t + 1], neck[t:t + 1], dt)
    return out
