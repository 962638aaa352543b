"""What each walker perceives: the walkers in its sensing radius, its target among them, and
how it sees them (docs/method.md, section 6)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import constants as C
from .state_vector import NO_PARTNER, to_frame, wrap_relative_heading
from .targets import pair_collision_times, select_targets_from_pairs

_SWAP = np.array([1, 0])


@dataclass(frozen=True)
class Perception:
    """One step's perception of the whole crowd, indexed by walker.

    Attributes:
        src, dst, dist: both directions of every pair within the sensing radius, sorted by
            ``src`` then ``dst``; ``dist`` in m.
        seen: (pairs, 3) each ``src`` as its ``dst`` sees it, ``(x m, y m, relative heading
            rad)`` in the ``dst``'s trunk frame (:func:`state_vector.partner_trunk`).
        targets: (n,) index of each walker's target, -1 for none.
        target_times: (n,) predicted time to contact with the target, s (inf: none within the
            target horizon).
        has_target: (n,) bool, ``targets >= 0``.
        neck: (n,) bearing of the target in the trunk frame, rad (0 with no target), which the
            neck turns to.
        target_trunk: (n, 3) the target in the walker's trunk frame, :data:`NO_PARTNER` when
            there is none: the trunk-frame observation's partner dims.

    The arrays are shared between steps and must not be written into: every step replaces
    them instead.
    """

    src: np.ndarray
    dst: np.ndarray
    dist: np.ndarray
    seen: np.ndarray
    targets: np.ndarray
    target_times: np.ndarray
    has_target: np.ndarray
    neck: np.ndarray
    target_trunk: np.ndarray


def pair_radius(sensing_radius: float, personal_space: float) -> float:
    """The centre distance (m) within which the physics lists pairs: every pair any rule looks
    at (sensing, personal space, contacts) is closer."""
    # The small excess keeps float rounding at the boundary from dropping a pair.
    need = max(sensing_radius, C.COLLISION_DISTANCE + float(personal_space))
    return need * (1.0 + 1e-9) + 1e-6


def nobody_seen(n: int) -> Perception:
    """The perception of ``n`` walkers none of which sees another, read-only; made once per
    episode, as :func:`perceive` hands it out whenever no pair is in range."""
    empty = np.zeros(0, dtype=int)
    arrays = (np.full(n, -1), np.full(n, np.inf), np.zeros(n, dtype=bool), np.zeros(n),
              np.tile(NO_PARTNER, (n, 1)))
    for array in arrays:
        array.flags.writeable = False
    return Perception(empty, empty, np.zeros(0), np.zeros((0, 3)), *arrays)


def perceive(physics, sensing_radius: float, target_horizon: float,
             nobody: Perception) -> Perception:
    """Each live walker's neighbours within ``sensing_radius`` (m), its target (the earliest
    predicted contact within ``target_horizon`` s, else the nearest) and how it sees them.

    ``physics`` is the :class:`~recursive_crowd_env.physics.CrowdPhysics` of the episode and
    ``nobody`` its :func:`nobody_seen`."""
    ph = physics
    i, j, dist = ph.pairs
    if i.size:
        visible = dist < sensing_radius
        if not visible.all():
            i, j, dist = i[visible], j[visible], dist[visible]
    if not i.size:
        return nobody
    n = nobody.targets.shape[0]
    # Both directions of every pair in range, sorted by walker then neighbour (keys ascending):
    # what the targets, the extended observation and the infos' neighbours all read.
    src, dst = np.concatenate([i, j]), np.concatenate([j, i])
    dist = np.concatenate([dist, dist])
    # Pairs that share no walker (one pair always), the most common case in a small crowd:
    # each walker then has just one other in range, its target under any rule, and the
    # predicted collision time (the same floats both ways round) is needed once per pair.
    disjoint = i.size == 1 or np.bincount(src).max() == 1
    if disjoint:
        t = pair_collision_times(ph.positions, ph.velocities, i, j, C.COLLISION_DISTANCE)
        t = np.where(t <= target_horizon, t, np.inf)
        targets = nobody.targets.copy()
        targets[src] = dst
        target_times = nobody.target_times.copy()
        target_times[src] = t if i.size == 1 else np.concatenate([t, t])
    if i.size > 1:  # (one pair: (i, j) then (j, i) is in order)
        keys = src * n + dst
        order = np.argsort(keys)
        keys, src, dst, dist = keys[order], src[order], dst[order], dist[order]
    if not disjoint:
        targets, target_times = select_targets_from_pairs(
            n, src, dst, dist, ph.positions, ph.velocities, C.COLLISION_DISTANCE,
            target_horizon)
    rot = ph.rotation.take(dst, axis=0)
    offset = to_frame(ph.positions.take(src, axis=0) - ph.positions.take(dst, axis=0), rot)
    rel = wrap_relative_heading(ph.headings[src] - ph.headings[dst])
    seen = np.concatenate([offset, rel[:, None]], axis=1)
    has = targets >= 0
    if i.size == 1:  # each walker's target is the other one: rows (j, i) and (i, j)
        # A copy, not seen[::-1]: numpy's arctan2 rounds differently on negative strides.
        target = seen.take(_SWAP, axis=0)
        neck = nobody.neck.copy()
        neck[src] = np.arctan2(target[:, 1], target[:, 0])
        target_trunk = nobody.target_trunk.copy()
        target_trunk[src] = target
    else:
        # The pair (target, walker); a walker without one (target -1, so a negative key)
        # picks row 0, masked below.
        target = seen.take(np.searchsorted(keys, targets * n + np.arange(n)), axis=0)
        neck = np.where(has, np.arctan2(target[:, 1], target[:, 0]), nobody.neck)
        target_trunk = np.where(has[:, None], target, nobody.target_trunk)
    return Perception(src, dst, dist, seen, targets, target_times, has, neck, target_trunk)


def world_perception(perception: Perception, rows: slice) -> Perception:
    """The part of a batch's perception (:class:`~recursive_crowd_env.batch_physics.
    BatchPhysics` rows, pairs only within a world) that concerns the world of ``rows``,
    indexed from 0 as that world alone would be."""
    base = rows.start
    lo, hi = np.searchsorted(perception.src, [base, rows.stop])
    targets = perception.targets[rows]
    return Perception(perception.src[lo:hi] - base, perception.dst[lo:hi] - base,
                      perception.dist[lo:hi], perception.seen[lo:hi],
                      np.where(targets >= 0, targets - base, -1), perception.target_times[rows],
                      perception.has_target[rows], perception.neck[rows],
                      perception.target_trunk[rows])


def trunk_velocities(physics) -> np.ndarray:
    """:func:`state_vector.trunk_velocity` of every walker of ``physics`` (one world or a
    batch), from the rotation it already holds."""
    return np.concatenate([to_frame(physics.velocities, physics.rotation),
                           physics.yaw_rates[:, None]], axis=1)
