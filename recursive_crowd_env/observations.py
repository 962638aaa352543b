"""The observation vectors: the paper's 26 dims and the ``extended`` ones (goal and nearest
neighbours), from the simulation and, for a policy handed only the 26 dims, from an ``info``."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from .gait import JOINT_LIMITS
from .obstacle_sensing import range_scan
from .state_vector import NO_PARTNER, partner_reference, rotate_to_frame

VELOCITY_BOUND = np.array([3.0, 3.0, 6.0])
"""Bound of the trunk velocity dims, (m/s, m/s, rad/s): above any speed the bodies can reach."""

PARTNER_BOUND = 50.0
"""Bound of the partner's x and y, m."""

EXTENDED_BOUND = 1000.0
"""Bound of the extended dims (goal and neighbour offsets m, velocities m/s)."""


def observation_bounds(observation: str, n_neighbours: int, n_rays: int = 0,
                       max_range: float = 5.0) -> tuple[np.ndarray, np.ndarray]:
    """``(low, high)`` float32 bounds of the ``"paper"`` or ``"extended"`` observation (with a
    range scan of ``n_rays`` rays, each in ``[0, max_range]`` m, at its end)."""
    low = np.concatenate([-VELOCITY_BOUND, JOINT_LIMITS[:, 0],
                          [-PARTNER_BOUND, -PARTNER_BOUND, -np.pi / 2]])
    high = np.concatenate([VELOCITY_BOUND, JOINT_LIMITS[:, 1],
                           [PARTNER_BOUND, PARTNER_BOUND, 1.5 * np.pi]])
    if observation == "extended":
        k = int(n_neighbours)
        big = EXTENDED_BOUND
        low = np.concatenate([low, [-big, -big], np.tile([-big, -big, -big, -big, 0.0], k)])
        high = np.concatenate([high, [big, big], np.tile([big, big, big, big, 1.0], k)])
        low = np.concatenate([low, np.zeros(int(n_rays))])
        high = np.concatenate([high, np.full(int(n_rays), float(max_range))])
    return low.astype(np.float32), high.astype(np.float32)


def partner_dims(perception, frame: str, physics, starts: np.ndarray, goals: np.ndarray,
                 idx: np.ndarray, every: bool = False, perceived=None) -> np.ndarray:
    """The partner dims (23-25) of the walkers ``idx`` in ``frame`` (``"trunk"`` or
    ``"reference"``); ``every``: ``idx`` is every walker, in order; ``perceived``: the
    partners' poses as observation noise blurs them (None: the true ones)."""
    seen, noisy = perception, perceived
    if frame == "trunk":
        trunk = seen.target_trunk if noisy is None else noisy.target_trunk
        return trunk if every else trunk.take(idx, axis=0)
    ph = physics
    has = seen.has_target[idx]
    if noisy is None:
        j = np.where(has, seen.targets[idx], idx)
        partner_position, partner_heading = ph.positions[j], ph.headings[j]
    else:
        partner_position = noisy.target_positions[idx]
        partner_heading = noisy.target_headings[idx]
    p = partner_reference(starts[idx], goals[idx], ph.positions[idx], partner_position,
                          partner_heading)
    return np.where(has[:, None], p, NO_PARTNER)


def extended_dims(physics, idx: np.ndarray, goals: np.ndarray, k: int, sensing_radius: float,
                  perception, sparse: bool, n_rays: int = 0,
                  max_range: float = 5.0) -> list[np.ndarray]:
    """The extended dims of the walkers ``idx`` of the parallel environment: goal in the
    trunk frame, the ``k`` nearest neighbours (from the sensing pairs of ``perception`` when
    ``sparse``, else from the distance matrix) and, with ``n_rays``, the range scan."""
    ph = physics
    goal = rotate_to_frame(goals[idx] - ph.positions[idx], ph.headings[idx])
    neigh = np.zeros((len(idx), 5 * k))
    if k and sparse:
        neighbours_from_pairs(ph, idx, k, perception.src, perception.dst, perception.dist, neigh)
    elif k:
        neighbours_from_distances(ph, idx, k, sensing_radius, neigh)
    if not n_rays:
        return [goal, neigh]
    return [goal, neigh, range_scan(ph.space, ph.positions[idx], ph.headings[idx], n_rays,
                                    max_range)]


def neighbours_from_distances(physics, idx: np.ndarray, k: int, sensing_radius: float,
                              neigh: np.ndarray) -> None:
    """Write into ``neigh`` (len(idx), 5k) the ``k`` nearest walkers within ``sensing_radius``
    of each walker ``idx`` as (x, y, vx, vy, 1) in its trunk frame, from the distance matrix."""
    ph = physics
    dist = ph.distances()[idx]
    dist[:, ~ph.alive] = np.inf
    order = np.argsort(dist, axis=1)[:, :k]
    # The walkers' own rows once, not once per slot; take: the same rows as fancy indexing at a
    # fraction of its cost.
    own, heading = ph.positions.take(idx, axis=0), ph.headings[idx]
    for slot in range(min(k, order.shape[1])):
        j = order[:, slot]
        present = dist[np.arange(len(idx)), j] < sensing_radius
        rel = rotate_to_frame(ph.positions.take(j, axis=0) - own, heading)
        vel = rotate_to_frame(ph.velocities.take(j, axis=0), heading)
        block = np.concatenate([rel, vel, np.ones((len(idx), 1))], axis=1)
        neigh[:, 5 * slot:5 * slot + 5] = np.where(present[:, None], block, 0.0)


def neighbours_from_pairs(physics, idx: np.ndarray, k: int, src: np.ndarray, dst: np.ndarray,
                          dist: np.ndarray, neigh: np.ndarray) -> None:
    """:func:`neighbours_from_distances` from the sensing pairs alone (linear time); exact
    distance ties go to the lower index, where the matrix's argsort leaves them unspecified."""
    ph = physics
    if not src.size:
        return
    order = np.lexsort((dst, dist, src))
    src, dst = src[order], dst[order]
    start = np.searchsorted(src, src)
    slot = np.arange(src.size) - start
    keep = slot < k
    src, dst, slot = src[keep], dst[keep], slot[keep]
    row = np.searchsorted(idx, src)
    heading = ph.headings[src]
    rel = rotate_to_frame(ph.positions[dst] - ph.positions[src], heading)
    vel = rotate_to_frame(ph.velocities[dst], heading)
    cols = 5 * slot[:, None] + np.arange(5)
    neigh[row[:, None], cols] = np.concatenate([rel, vel, np.ones((src.size, 1))], axis=1)


def neighbours_in_worlds(physics, idx: np.ndarray, k: int, n_agents: int,
                         sensing_radius: float, neigh: np.ndarray) -> None:
    """:func:`neighbours_from_distances` for a batch of worlds of ``n_agents`` rows each
    (:class:`~recursive_crowd_env.batch_physics.BatchPhysics`): every world's distance rows,
    sorted as one world's are, so that distance ties fall the same way."""
    ph, n = physics, n_agents
    p = ph.positions.reshape(-1, n, 2)
    diff = p[:, :, None, :] - p[:, None, :, :]
    dist = np.sqrt(np.einsum("eijk,eijk->eij", diff, diff))
    dist[:, np.arange(n), np.arange(n)] = np.inf
    dist = np.where(ph.alive.reshape(-1, 1, n), dist, np.inf).reshape(-1, n)[idx]
    order = np.argsort(dist, axis=1)[:, :k]
    base = idx - idx % n
    own, heading = ph.positions.take(idx, axis=0), ph.headings[idx]
    rows = np.arange(len(idx))
    for slot in range(min(k, order.shape[1])):
        j = order[:, slot]
        present = dist[rows, j] < sensing_radius
        other = base + j
        rel = rotate_to_frame(ph.positions.take(other, axis=0) - own, heading)
        vel = rotate_to_frame(ph.velocities.take(other, axis=0), heading)
        block = np.concatenate([rel, vel, np.ones((len(idx), 1))], axis=1)
        neigh[:, 5 * slot:5 * slot + 5] = np.where(present[:, None], block, 0.0)


def extended_observation(paper: np.ndarray, info: Mapping[str, Any],
                         n_neighbours: int) -> np.ndarray:
    """The ``observation="extended"`` vector rebuilt from the paper's 26 dims and the walker's
    ``info``: goal in the trunk frame, then the ``n_neighbours`` nearest walkers of
    ``info["neighbours"]`` (all within the sensing radius) as (x, y, vx, vy, 1), nearest
    first, zero-padded; float64, unclipped except to :data:`EXTENDED_BOUND`.

    For a policy trained on the extended observation that an environment hands only the
    paper's dims (the crowd of :class:`~recursive_crowd_env.SingleRobotEnv`, the benchmark)."""
    position = np.asarray(info["position"], dtype=np.float64)
    c, s = math.cos(float(info["heading"])), math.sin(float(info["heading"]))

    def to_frame(v):
        v = np.asarray(v, dtype=np.float64)
        return np.array([c * v[0] + s * v[1], -s * v[0] + c * v[1]])

    goal = to_frame(np.asarray(info["goal"], dtype=np.float64) - position)
    rows = []
    for name, other in info.get("neighbours", {}).items():
        offset = np.asarray(other["position"], dtype=np.float64) - position
        rows.append((float(np.hypot(*offset)), _agent_order(name), offset, other["velocity"]))
    rows.sort(key=lambda r: (r[0], r[1]))
    neigh = np.zeros(5 * n_neighbours)
    for slot, (_, _, offset, velocity) in enumerate(rows[:n_neighbours]):
        neigh[5 * slot:5 * slot + 5] = [*to_frame(offset), *to_frame(velocity), 1.0]
    extra = np.clip(np.concatenate([goal, neigh]), -EXTENDED_BOUND, EXTENDED_BOUND)
    return np.concatenate([np.asarray(paper, dtype=np.float64), extra])


def _agent_order(name: str) -> tuple[int, str]:
    # Distance ties go to the lower agent index, as the environment breaks them.
    head, _, tail = name.rpartition("_")
    return (int(tail), head) if tail.isdigit() else (1 << 30, name)
