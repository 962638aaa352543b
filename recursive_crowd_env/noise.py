"""Observation noise: what a walker perceives of the others, blurred by tracking errors.

With ``observation_noise`` (position standard deviation in m, heading standard deviation in
rad) every walker sees every other walker in its sensing radius at a perceived pose, the true
one plus independent Gaussian errors drawn afresh at every step for every (observer, observed)
pair. The perceived pose is what the observation's partner dims and the neighbour entries of
``infos`` describe (the neighbour's velocity turns with its perceived heading, since a tracker
reads the direction of motion from the same body); the walker's own states, ``state()``, target
selection and the physics stay exact.

A realistic setting is ``observation_noise=(0.02, 0.02)``: position errors of the order of 2 cm,
as a pedestrian tracker's, and headings to about a degree. The default, 0, is exact perception.

The errors come from their own stream of the episode seed, so an episode with noise repeats bit
for bit, and the noise-free default draws nothing and changes nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .perception import Perception
from .state_vector import (
    NO_PARTNER,
    partner_trunk,
    rotate_to_frame,
    wrap_angle,
    wrap_relative_heading,
)

NOISE_STREAM = 7919
"""Spawn key of the noise's generator under the episode seed: a stream the layout never uses."""


def check_observation_noise(value) -> tuple[float, float]:
    """``(position m, heading rad)`` from a number (position only) or a pair; ``ValueError``
    unless both are finite and >= 0."""
    if isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool):
        pair = (float(value), 0.0)
    elif isinstance(value, (tuple, list)) and len(value) == 2 and not any(
            isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating))
            for v in value):
        pair = (float(value[0]), float(value[1]))
    else:
        raise ValueError(f"observation_noise={value!r} must be a number (position m) or a pair "
                         "(position m, heading rad)")
    if not all(np.isfinite(v) and v >= 0 for v in pair):
        raise ValueError(f"observation_noise={value!r}: both parts must be finite and >= 0")
    return pair


@dataclass(frozen=True)
class Perceived:
    """One step's perceived poses, per sensing pair of a :class:`~.perception.Perception`
    (row ``r``: how ``src[r]`` perceives ``dst[r]``) and per walker (its target).

    Attributes:
        positions, headings, velocities: (pairs, ...) the perceived pose and velocity of
            ``dst`` (m, rad in (-pi, pi], m/s, world frame).
        seen: (pairs, 3) ``src`` in the perceived ``dst``'s trunk frame: the partner dims of
            the neighbour's state vector in ``src``'s infos.
        target_positions, target_headings: (n, ...) each walker's target as it perceives it
            (its own position and heading where it has none).
        target_trunk: (n, 3) the same in the walker's trunk frame (:data:`NO_PARTNER` without
            a target): the trunk-frame observation's partner dims.
    """

    positions: np.ndarray
    headings: np.ndarray
    velocities: np.ndarray
    seen: np.ndarray
    target_positions: np.ndarray
    target_headings: np.ndarray
    target_trunk: np.ndarray


class ObservationNoise:
    """Draws the perceived poses of one episode (see the module docstring).

    Args:
        position: standard deviation of a perceived position, m, per axis.
        heading: standard deviation of a perceived heading, rad.
    """

    def __init__(self, position: float, heading: float):
        self.position = float(position)
        self.heading = float(heading)
        self.rng = np.random.default_rng()

    @property
    def active(self) -> bool:
        return self.position > 0 or self.heading > 0

    def reset(self, seed: int | None) -> None:
        """A fresh generator for the episode of ``seed`` (None: unseeded)."""
        if seed is None:
            self.rng = np.random.default_rng()
        else:
            self.rng = np.random.default_rng(np.random.SeedSequence(seed,
                                                                    spawn_key=(NOISE_STREAM,)))

    def perceive(self, perception: Perception, positions: np.ndarray,
                 headings: np.ndarray, velocities: np.ndarray) -> Perceived:
        """The perceived poses of this step for ``perception`` of the walkers at ``positions``
        (n, 2), ``headings`` (n,) and ``velocities`` (n, 2)."""
        src, dst = perception.src, perception.dst
        m, n = src.size, positions.shape[0]
        dp = self.rng.normal(0.0, self.position, (m, 2)) if self.position > 0 \
            else np.zeros((m, 2))
        dh = self.rng.normal(0.0, self.heading, m) if self.heading > 0 else np.zeros(m)
        seen_pos = positions[dst] + dp
        raw_heading = headings[dst] + dh
        c, s = np.cos(dh), np.sin(dh)
        v = velocities[dst]
        seen_vel = np.stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1]], axis=1)
        offset = rotate_to_frame(positions[src] - seen_pos, raw_heading)
        seen = np.concatenate([offset, wrap_relative_heading(headings[src] - raw_heading)
                               [:, None]], axis=1)
        target_pos, target_head = positions.copy(), np.asarray(headings, float).copy()
        target_trunk = np.tile(NO_PARTNER, (n, 1))
        has = perception.has_target
        if m and has.any():
            keys = src * n + dst
            order = np.argsort(keys)
            walkers = np.flatnonzero(has)
            rows = order[np.searchsorted(keys[order], walkers * n + perception.targets[walkers])]
            target_pos[walkers] = seen_pos[rows]
            target_head[walkers] = raw_heading[rows]
            target_trunk[walkers] = partner_trunk(positions[walkers], headings[walkers],
                                                  seen_pos[rows], raw_heading[rows])
        return Perceived(seen_pos, wrap_angle(raw_heading), seen_vel, seen, target_pos,
                         target_head, target_trunk)
