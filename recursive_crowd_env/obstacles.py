"""Static obstacles: convex polygons and wall segments inside the walled world.

An obstacle is a list of vertices in metres: two vertices make a wall segment of thickness
:data:`SEGMENT_THICKNESS`, three or more a convex polygon (any winding; it is stored
counter-clockwise). The physics adds them to its pymunk space as static shapes; this module
also measures the walkers against them (contacts, nearest points) with numpy, so that no
per-walker pymunk query is needed for what every step reports. A step measures each walker
against the edges of the obstacles whose bounding circle, grown by the reach it needs, holds
the walker (:meth:`ObstacleMap.proximity`), and against no other: an edge farther away can
neither touch the walker nor be sensed by it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import pymunk

from .constants import WALKER_RADIUS

SEGMENT_THICKNESS = 0.1
"""Thickness of a two-vertex wall, m (the world's own walls are as thick)."""

OBSTACLE_CATEGORY = 0b10
"""pymunk shape category of the obstacles (and of the world's walls): a range scan queries
this category alone, so walkers do not block it."""

WALKER_FILTER = pymunk.ShapeFilter(categories=0b1)
"""pymunk shape filter of the walkers' discs: outside :data:`OBSTACLE_CATEGORY`, colliding
with everything."""

CONTACT_RELEASE_MARGIN = 0.02
"""A contact with an obstacle ends only once the walker's disc is this much (m) clear of it, so
that a walker sliding along a wall counts one contact, not many."""

MAX_VERTICES = 64
"""Most vertices one obstacle may have."""

MAX_OBSTACLES = 256
"""Most obstacles one world may hold."""

_CULL_MARGIN = 1e-6
"""Margin (m) added to every bounding circle, so that rounding never culls an edge the exact
distance would keep."""

CULL_SLACK = 0.2
"""m: the step's measurement keeps the pairs of its bounding-circle test, grown by this much,
until some walker has moved this far from where it stood at the test, so that most steps skip
the test and the gathers of the edges' constants."""


class Proximity(NamedTuple):
    """What :meth:`ObstacleMap.proximity` measured: the obstacles near each point and, for each
    such pair, every edge of the obstacle (rows padded to the most edges an obstacle has by
    repeating its first edge, see ``ObstacleMap.padded``), pairs in ``(point, obstacle)`` order.
    """

    n: int
    """Points measured."""
    reach: float
    """m: every edge nearer than this to a point is among the pairs."""
    pair_row: np.ndarray
    """(P,) the point of each pair."""
    pair_obstacle: np.ndarray
    """(P,) the obstacle of each pair."""
    edge: np.ndarray
    """(P, V) the edges of the pair's obstacle."""
    edge_row: np.ndarray
    """(P, V) the point of each of those edges."""
    t: np.ndarray
    """(P, V) as :meth:`ObstacleMap.geometry` gives it for the point and the edge."""
    gap: np.ndarray
    """(P, V) likewise."""
    side: np.ndarray
    """(P, V) likewise."""
    may_be_inside: bool
    """Whether some point lies within the bounding circle of a polygon (else none is inside
    one)."""


def polygon_problem(vertices, half_size: float | None = None) -> str | None:
    """What is wrong with one obstacle (None: nothing), as "must be ..." text.

    ``vertices``: a list of ``[x, y]`` points, m: two for a wall segment of non-zero length,
    3 to :data:`MAX_VERTICES` for a convex polygon with non-zero area and no repeated vertex;
    every coordinate finite and, with ``half_size``, inside ``[-half_size, half_size]``.
    """
    try:
        arr = np.asarray(vertices, dtype=float)
    except (TypeError, ValueError):
        return "must be a list of [x, y] vertices, m"
    if arr.ndim != 2 or arr.shape[1] != 2 or not 2 <= arr.shape[0] <= MAX_VERTICES:
        return f"must be a list of 2 to {MAX_VERTICES} [x, y] vertices, m"
    if not np.all(np.isfinite(arr)):
        return "must have finite coordinates"
    if half_size is not None and np.any(np.abs(arr) > half_size):
        return f"must lie inside the world, every coordinate in [{-half_size:.6g}, " \
               f"{half_size:.6g}] m"
    edges = np.roll(arr, -1, axis=0) - arr
    if np.any(np.hypot(edges[:, 0], edges[:, 1]) < 1e-6):
        return "must not repeat a vertex (or have a zero-length wall)"
    if arr.shape[0] == 2:
        return None
    turn = edges[:, 0] * np.roll(edges[:, 1], -1) - edges[:, 1] * np.roll(edges[:, 0], -1)
    scale = float(np.max(np.abs(arr))) + 1.0
    if not (np.all(turn > 1e-9 * scale) or np.all(turn < -1e-9 * scale)):
        return "must be a convex polygon, its vertices in order, no three on a line " \
               "(split a concave one into convex pieces)"
    return None


def counter_clockwise(vertices) -> np.ndarray:
    """``vertices`` as a float array, reversed if they wind clockwise."""
    arr = np.asarray(vertices, dtype=float).reshape(-1, 2)
    if arr.shape[0] >= 3:
        x, y = arr[:, 0], arr[:, 1]
        if np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)) < 0:
            arr = arr[::-1].copy()
    return arr


class _Pairs(NamedTuple):
    """The pairs of a bounding-circle test and the edge constants of their obstacles."""

    n: int
    reach: float
    slack: float
    z: np.ndarray  # the points at the test
    row: np.ndarray
    obstacle: np.ndarray
    edge: np.ndarray
    edge_row: np.ndarray
    start: np.ndarray
    vector_conj: np.ndarray
    inv_length_sq: np.ndarray
    vector: np.ndarray
    inflation: np.ndarray | None
    may_be_inside: bool


class ObstacleMap:
    """The obstacles of one world and the geometry the environment asks of them.

    Attributes:
        polygons: tuple of (V, 2) counter-clockwise vertex arrays, m.
        edges: (E, 4, 2) every edge as ``[previous vertex, start, end, next vertex]`` of its
            polygon (a wall segment has two edges, one each way), m.
        owner: (E,) index of the polygon each edge belongs to.
        inflation: (E,) half thickness of each edge, m (0 for polygons).
        padded: (K, V) the edges of each obstacle, V the most edges an obstacle has, a row
            padded by repeating the obstacle's first edge.
        contacts: the ``(walker, obstacle)`` contacts that have begun and not yet ended.
    """

    def __init__(self, polygons: Sequence = ()):
        self.polygons = tuple(counter_clockwise(p) for p in polygons)
        rows, owner, inflation = [], [], []
        for k, poly in enumerate(self.polygons):
            v = len(poly)
            for i in range(v):
                rows.append([poly[i - 1], poly[i], poly[(i + 1) % v], poly[(i + 2) % v]])
                owner.append(k)
                inflation.append(SEGMENT_THICKNESS / 2 if v == 2 else 0.0)
        self.edges = np.array(rows, dtype=float).reshape(-1, 4, 2)
        self.owner = np.array(owner, dtype=np.intp)
        self.inflation = np.array(inflation, dtype=float)
        self._convex = np.array([len(p) >= 3 for p in self.polygons], dtype=bool)
        self._convex_list = self._convex.tolist()
        # Each polygon's edges are contiguous: reduceat over these starts folds them.
        self._first = np.array([0, *np.cumsum([len(p) for p in self.polygons])[:-1]],
                               dtype=np.intp) if self.polygons else np.zeros(0, np.intp)
        self._start, self._end = self.edges[:, 1], self.edges[:, 2]
        self._vector = self._end - self._start
        self._start_c = self._start[:, 0] + 1j * self._start[:, 1]
        self._vector_c = self._vector[:, 0] + 1j * self._vector[:, 1]
        self._vector_conj = np.conj(self._vector_c)
        self._inv_length_sq = 1.0 / np.maximum(
            np.einsum("ij,ij->i", self._vector, self._vector), 1e-12)
        self._pad_tables()
        self.contacts: set[tuple[int, int]] = set()
        self.last: Proximity | None = None

    def _pad_tables(self) -> None:
        """Per obstacle, its edges and their constants as rows of the same length, so that the
        edges of the obstacles near the walkers come out of one gather per constant."""
        counts = np.array([len(p) for p in self.polygons], dtype=np.intp)
        width = int(counts.max(initial=0))
        slot = np.arange(width)
        self._padded_real = slot < counts[:, None]
        self.padded = self._first[:, None] + np.where(self._padded_real, slot, 0)
        self._uniform = bool(self._padded_real.all())
        self._start_p = self._start_c[self.padded]
        self._vector_conj_p = self._vector_conj[self.padded]
        self._vector_p = self._vector_c[self.padded]
        self._inv_length_sq_p = self._inv_length_sq[self.padded]
        self._inflation_p = self.inflation[self.padded] if self.inflation.any() else None
        # Bounding circles: a point within ``reach`` of an edge's surface lies within
        # ``reach + extent`` of the centre of its obstacle's box.
        lo = np.array([p.min(axis=0) for p in self.polygons]).reshape(-1, 2)
        hi = np.array([p.max(axis=0) for p in self.polygons]).reshape(-1, 2)
        grow = np.where(counts == 2, SEGMENT_THICKNESS / 2, 0.0)
        centre = (lo + hi) / 2
        self._centre_c = centre[:, 0] + 1j * centre[:, 1]
        self._extent = np.hypot(*((hi - lo) / 2 + grow[:, None]).T).reshape(-1) + _CULL_MARGIN
        self._inner_extent = np.where(counts >= 3, self._extent, -np.inf)  # walls hold no point
        self._kept: _Pairs | None = None
        self._rows = np.arange(1)

    def __len__(self) -> int:
        return len(self.polygons)

    def add_to(self, space: pymunk.Space) -> None:
        """Add every obstacle to ``space`` as a static, frictionless shape."""
        shape_filter = pymunk.ShapeFilter(categories=OBSTACLE_CATEGORY)
        for poly in self.polygons:
            if len(poly) == 2:
                shape = pymunk.Segment(space.static_body, tuple(poly[0]), tuple(poly[1]),
                                       SEGMENT_THICKNESS / 2)
            else:
                shape = pymunk.Poly(space.static_body, [tuple(p) for p in poly])
            shape.friction = 0.0
            shape.elasticity = 0.0
            shape.filter = shape_filter
            space.add(shape)

    # -- distances ---------------------------------------------------------------------------
    def geometry(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For every point (N, 2) and edge: ``(t, gap, side)`` (N, E), where along the edge
        (0 to 1) its centre line comes nearest, the distance from the point to the edge's
        surface (m), and which side of the edge the point is on (> 0: its left, inside a
        counter-clockwise polygon)."""
        # Complex numbers: a handful of numpy calls on (N, E) arrays this small cost less
        # than the dozens the same arithmetic takes on x and y apart.
        rel = (points[:, 0] + 1j * points[:, 1])[:, None] - self._start_c
        along = rel * self._vector_conj  # real: projection on the edge, imag: its side
        t = np.minimum(np.maximum(along.real * self._inv_length_sq, 0.0), 1.0)
        return t, np.abs(rel - t * self._vector_c) - self.inflation, along.imag

    def measure(self, points: np.ndarray) -> tuple[tuple, np.ndarray]:
        """The :meth:`geometry` of ``points`` (N, 2) and their :meth:`clearance` (N, K)."""
        t, gap, side = self.geometry(points)
        n = points.shape[0]
        # One reduction over both: a polygon's least gap, and its least side (> 0: inside).
        least = np.minimum.reduceat(np.concatenate([gap, side]), self._first, axis=1)
        clear = np.where((least[n:] > 0.0) & self._convex, 0.0, least[:n])
        return (t, gap, side), np.maximum(clear, 0.0)

    def clearance(self, points: np.ndarray) -> np.ndarray:
        """(N, K) distance from each point to each obstacle, m; 0 inside a polygon."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        if not self.edges.size:
            return np.full((points.shape[0], 0), np.inf)
        return self.measure(points)[1]

    def inside(self, points: np.ndarray) -> np.ndarray:
        """(N, K) bool: the point lies strictly inside polygon k (never for wall segments)."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        if not self.edges.size:
            return np.zeros((points.shape[0], 0), dtype=bool)
        side = self.geometry(points)[2]
        return np.logical_and.reduceat(side > 0.0, self._first, axis=1) & self._convex

    def proximity(self, points: np.ndarray, reach: float, keep: bool = False) -> Proximity:
        """Measure ``points`` (N, 2) against every edge of the obstacles whose bounding circle,
        grown by ``reach`` (m), holds them: the same ``(t, gap, side)`` as :meth:`geometry`, for
        those pairs alone (and so every pair of a point and an edge nearer than ``reach``).

        ``keep``: reuse the pairs of the last call with ``keep`` (of as many points and the
        same reach) while no point has moved :data:`CULL_SLACK` from where it was then; the
        pairs may then include more obstacles, never fewer."""
        z = points[:, 0] + 1j * points[:, 1]  # as :meth:`geometry` has it, for the same floats
        pairs = self._kept if keep else None
        if pairs is None or pairs.n != z.size or pairs.reach != reach or (
                z.size and np.maximum.reduce(np.abs(z - pairs.z)) >= CULL_SLACK - _CULL_MARGIN):
            pairs = self._pairs(z, reach, CULL_SLACK if keep else 0.0)
            if keep:
                self._kept = pairs
        # The arithmetic of :meth:`geometry`, on the pairs' own rows of the edge constants.
        rel = z.take(pairs.row)[:, None] - pairs.start
        along = rel * pairs.vector_conj
        t = np.minimum(np.maximum(along.real * pairs.inv_length_sq, 0.0), 1.0)
        gap = np.abs(rel - t * pairs.vector)
        if pairs.inflation is not None:
            gap -= pairs.inflation
        return Proximity(z.size, reach, pairs.row, pairs.obstacle, pairs.edge, pairs.edge_row,
                         t, gap, along.imag, pairs.may_be_inside)

    def _pairs(self, z: np.ndarray, reach: float, slack: float) -> _Pairs:
        """The bounding-circle test of the points ``z`` (complex, m) at ``reach + slack``."""
        away = np.abs(z[:, None] - self._centre_c)
        row, k = np.nonzero(away <= self._extent + (reach + slack))
        inner = bool(np.count_nonzero(away <= self._inner_extent + slack))
        return _Pairs(z.size, reach, slack, z, row, k, self.padded.take(k, axis=0),
                      np.repeat(row, self.padded.shape[1]).reshape(-1, self.padded.shape[1]),
                      self._start_p.take(k, axis=0), self._vector_conj_p.take(k, axis=0),
                      self._inv_length_sq_p.take(k, axis=0), self._vector_p.take(k, axis=0),
                      None if self._inflation_p is None else self._inflation_p.take(k, axis=0),
                      inner)

    def sensed(self, proximity: Proximity, radius: float):
        """Per point of a :meth:`proximity` (of a reach of at least ``radius``), the edges within
        ``radius`` (m) that face it, nearest first: ``(points (M, 2), edges (M, 4, 2), bounds
        (N + 1,))``, the nearest point of each edge's centre line and the edge (as in
        :attr:`edges`), the rows of point ``i`` being ``bounds[i]:bounds[i + 1]``."""
        p = proximity
        if radius > p.reach:
            raise ValueError(f"radius {radius} m is beyond the reach {p.reach} m measured")
        # An edge faces the walker when it stands on its outer (right) side: of a wall
        # segment's two edges, one each way, the one on the walker's side.
        facing = (p.side <= 0.0) & (p.gap < radius)
        if not self._uniform:
            facing &= self._padded_real.take(p.pair_obstacle, axis=0)
        at = np.flatnonzero(facing)
        row = p.edge_row.take(at)
        if at.size > 1:  # nearest first, ties in edge order as the pairs come
            order = np.lexsort((p.gap.take(at), row))
            at, row = at.take(order), row.take(order)
        col = p.edge.take(at)
        if self._rows.size != p.n + 1:
            self._rows = np.arange(p.n + 1)
        bounds = row.searchsorted(self._rows)
        nearest = self._start.take(col, axis=0) + p.t.take(at)[:, None] * \
            self._vector.take(col, axis=0)
        return nearest, self.edges.take(col, axis=0), bounds

    def nearest_points(self, position: np.ndarray, radius: float
                       ) -> tuple[np.ndarray, np.ndarray]:
        """The edges within ``radius`` (m) of ``position`` that face it, nearest first:
        ``(points (M, 2), edges (M, 4, 2))``, as :meth:`sensed` gives them."""
        if not self.edges.size:
            return np.zeros((0, 2)), np.zeros((0, 4, 2))
        point = np.asarray(position, dtype=float).reshape(1, 2)
        points, edges, _ = self.sensed(self.proximity(point, radius), radius)
        return points, edges

    # -- contacts ----------------------------------------------------------------------------
    def reset_contacts(self, n: int) -> None:
        """Forget every contact and measurement, for a new episode of ``n`` walkers."""
        self.contacts = set()
        self.last = None
        self._kept = None

    def update_contacts(self, positions: np.ndarray, live: np.ndarray,
                        radius: float = WALKER_RADIUS, reach: float = 0.0
                        ) -> list[tuple[int, int]]:
        """Track the walkers ``live`` (centres ``positions[live]``) against every obstacle and
        return the ``(walker, obstacle)`` contacts that began, in that order: a contact begins
        when a disc of ``radius`` touches an obstacle and ends once it is
        :data:`CONTACT_RELEASE_MARGIN` clear. :attr:`last` keeps the :meth:`proximity` of the
        live walkers, of a reach of at least ``reach`` (m), for the infos of the step."""
        if not len(self.polygons) or not live.size:
            self.last = None
            return []
        every = live.size == len(positions)
        release = radius + CONTACT_RELEASE_MARGIN
        self.last = p = self.proximity(positions if every else positions[live],
                                       max(reach, release), keep=True)
        # A walker outside every grown circle is beyond the release distance of every
        # obstacle. Of the pairs measured, only those within it (or inside a polygon: every
        # side > 0) can be in contact after the step; there are few, so Python takes them.
        if not self.contacts and not p.may_be_inside and (  # the usual step: none near
                not p.gap.size or np.minimum.reduce(p.gap, axis=None) > release):
            return []
        gap = np.minimum.reduce(p.gap, axis=1)
        side = np.minimum.reduce(p.side, axis=1)
        close = np.flatnonzero((gap <= release) | (side > 0.0)).tolist()
        if not close and not self.contacts:  # the usual step: no contact, none begins
            return []
        rows, obstacles = p.pair_row.tolist(), p.pair_obstacle.tolist()
        walkers = live.tolist()  # the walker of each row
        convex = self._convex_list
        was, now, began = self.contacts, set(), []
        for i in close:
            key = (walkers[rows[i]], obstacles[i])
            # The clearance is 0 inside a polygon, else the least gap.
            clear = 0.0 if side[i] > 0.0 and convex[key[1]] else max(float(gap[i]), 0.0)
            touching = clear < radius
            if key in was:
                if clear <= release:
                    now.add(key)
            elif touching:
                now.add(key)
                began.append(key)
        self.contacts = now
        return began

    def release(self, index: int) -> None:
        """Forget the contacts of a walker that left the world."""
        self.contacts = {key for key in self.contacts if key[0] != index}
