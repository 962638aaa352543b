"""Whom each walker attends to: the earliest predicted collision, else the nearest (paper 4.2).

Everything is vectorised over pairs; there is no Python loop over walkers. ``select_targets``
takes every pair; ``select_targets_from_pairs`` only the close pairs a neighbour search found,
and gives the same answer.
"""

from __future__ import annotations

import numpy as np


def _first_collision(a, b, c):
    """Time to first contact from the quadratic ``a t^2 + b t + c = 0`` of a pair's gap."""
    disc = b * b - 4.0 * a * c
    approaching = (a > 1e-12) & (disc >= 0.0) & (b < 0.0)
    # Dividing only where approaching: no 0/0 to silence, and cheaper than np.errstate.
    t = np.divide(-b - np.sqrt(np.maximum(disc, 0.0)), 2.0 * a, out=np.full(a.shape, np.inf),
                  where=approaching)
    return np.where(c <= 0.0, 0.0, t)


def collision_times(positions, velocities, collision_distance):
    """(N, N) time (s) until walkers i and j come within ``collision_distance`` if both keep
    their current velocity; 0 when already that close, ``inf`` when they never do."""
    d = positions[None, :, :] - positions[:, None, :]
    w = velocities[None, :, :] - velocities[:, None, :]
    a = np.einsum("ijk,ijk->ij", w, w)
    b = 2.0 * np.einsum("ijk,ijk->ij", d, w)
    c = np.einsum("ijk,ijk->ij", d, d) - collision_distance ** 2
    return _first_collision(a, b, c)


def pair_collision_times(positions, velocities, i, j, collision_distance):
    """:func:`collision_times` for the pairs ``(i[k], j[k])`` only, (P,) s; the same values."""
    # take: the same rows as fancy indexing, gathered at a fraction of its cost.
    d = positions.take(j, axis=0) - positions.take(i, axis=0)
    w = velocities.take(j, axis=0) - velocities.take(i, axis=0)
    a = np.einsum("ij,ij->i", w, w)
    b = 2.0 * np.einsum("ij,ij->i", d, w)
    c = np.einsum("ij,ij->i", d, d) - collision_distance ** 2
    return _first_collision(a, b, c)


def select_targets(positions, velocities, alive, sensing_radius, collision_distance, horizon):
    """Target index of every walker (-1 for none) and the predicted collision time (s).

    Among the live walkers within ``sensing_radius``, the target is the one with the earliest
    predicted collision within ``horizon`` s under constant velocities; when no collision is
    predicted, the nearest one; when none is in range, -1 (collision time ``inf``).
    """
    n = positions.shape[0]
    target = np.full(n, -1, dtype=int)
    t_hit = np.full(n, np.inf)
    if n < 2:
        return target, t_hit
    diff = positions[None, :, :] - positions[:, None, :]
    dist = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
    visible = (dist < sensing_radius) & alive[:, None] & alive[None, :]
    np.fill_diagonal(visible, False)
    times = collision_times(positions, velocities, collision_distance)
    times = np.where(visible & (times <= horizon), times, np.inf)
    earliest = np.argmin(times, axis=1)
    t_min = times[np.arange(n), earliest]
    nearest = np.argmin(np.where(visible, dist, np.inf), axis=1)
    any_visible = visible.any(axis=1)
    target = np.where(np.isfinite(t_min), earliest, np.where(any_visible, nearest, -1))
    return target, t_min


def select_targets_from_pairs(n, src, dst, distance, positions, velocities, collision_distance,
                              horizon):
    """:func:`select_targets` from the pairs in sensing range only, in time linear in their
    number.

    ``src``, ``dst`` (P,) list every ordered pair of live walkers within the sensing radius (so
    each pair appears twice, once each way), ``distance`` (P,) their centre distances as
    :func:`select_targets` computes them. Ties go to the lower index, as ``argmin`` over a row
    does.
    """
    target = np.full(n, -1, dtype=int)
    t_hit = np.full(n, np.inf)
    if not src.size:
        return target, t_hit
    times = pair_collision_times(positions, velocities, src, dst, collision_distance)
    times = np.where(times <= horizon, times, np.inf)
    by_time = np.lexsort((dst, times, src))
    by_distance = np.lexsort((dst, distance, src))
    walker = src[by_time]
    first = np.ones(walker.size, dtype=bool)
    first[1:] = walker[1:] != walker[:-1]
    walker = walker[first]
    t_min = times[by_time[first]]
    t_hit[walker] = t_min
    target[walker] = np.where(np.isfinite(t_min), dst[by_time[first]],
                              dst[by_distance[first]])
    return target, t_hit
