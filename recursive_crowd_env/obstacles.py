"""Static obstacles: convex polygons and wall segments inside the walled world.

An obstacle is a list of vertices in metres: two vertices make a wall segment of thickness
:data:`SEGMENT_THICKNESS`, three or more a convex polygon (any winding; it is stored
counter-clockwise). The physics adds them to its pymunk space as static shapes; this module
also measures the walkers against them (contacts, nearest points) with numpy, so that no
per-walker pymunk query is needed for what every step reports.
"""

from __future__ import annotations

from collections.abc import Sequence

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


class ObstacleMap:
    """The obstacles of one world and the geometry the environment asks of them.

    Attributes:
        polygons: tuple of (V, 2) counter-clockwise vertex arrays, m.
        edges: (E, 4, 2) every edge as ``[previous vertex, start, end, next vertex]`` of its
            polygon (a wall segment has two edges, one each way), m.
        owner: (E,) index of the polygon each edge belongs to.
        inflation: (E,) half thickness of each edge, m (0 for polygons).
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
        self.contacts = np.zeros((0, len(self.polygons)), dtype=bool)
        self.last = None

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

    def sensed(self, geometry: tuple, radius: float):
        """Per point of a :meth:`geometry`, the edges within ``radius`` (m) that face it,
        nearest first: ``(points (M, 2), edges (M, 4, 2), bounds (N + 1,))``, the nearest
        point of each edge's centre line and the edge (as in :attr:`edges`), the rows of point
        ``i`` being ``bounds[i]:bounds[i + 1]``."""
        t, gap, side = geometry
        # An edge faces the walker when it stands on its outer (right) side: of a wall
        # segment's two edges, one each way, the one on the walker's side.
        row, col = np.nonzero((side <= 0.0) & (gap < radius))
        if row.size > 1:
            order = np.lexsort((gap[row, col], row))
            row, col = row[order], col[order]
        bounds = np.searchsorted(row, np.arange(t.shape[0] + 1))
        nearest = self._start[col] + t[row, col][:, None] * self._vector[col]
        return nearest, self.edges[col], bounds

    def nearest_points(self, position: np.ndarray, radius: float
                       ) -> tuple[np.ndarray, np.ndarray]:
        """The edges within ``radius`` (m) of ``position`` that face it, nearest first:
        ``(points (M, 2), edges (M, 4, 2))``, as :meth:`sensed` gives them."""
        if not self.edges.size:
            return np.zeros((0, 2)), np.zeros((0, 4, 2))
        point = np.asarray(position, dtype=float).reshape(1, 2)
        points, edges, _ = self.sensed(self.geometry(point), radius)
        return points, edges

    # -- contacts ----------------------------------------------------------------------------
    def reset_contacts(self, n: int) -> None:
        self.contacts = np.zeros((n, len(self.polygons)), dtype=bool)
        self.last = None

    def update_contacts(self, positions: np.ndarray, live: np.ndarray,
                        radius: float = WALKER_RADIUS) -> list[tuple[int, int]]:
        """Track the walkers ``live`` (centres ``positions[live]``) against every obstacle and
        return the ``(walker, obstacle)`` contacts that began: a contact begins when a disc of
        ``radius`` touches an obstacle and ends once it is
        :data:`CONTACT_RELEASE_MARGIN` clear. :attr:`last` keeps the :meth:`geometry` of the
        live walkers for the infos of the step."""
        if not len(self.polygons) or not live.size:
            self.last = None
            return []
        every = live.size == self.contacts.shape[0]
        self.last, gap = self.measure(positions if every else positions[live])
        was = self.contacts if every else self.contacts[live]
        touching = gap < radius
        began = touching & ~was
        now = (was | touching) & (gap <= radius + CONTACT_RELEASE_MARGIN)
        if every:
            self.contacts = now
        else:
            self.contacts[live] = now
        if not began.any():  # the usual step: no contact begins
            return []
        walker, obstacle = np.nonzero(began)
        return list(zip(live[walker].tolist(), obstacle.tolist(), strict=True))

    def release(self, index: int) -> None:
        """Forget the contacts of a walker that left the world."""
        if self.contacts.size:
            self.contacts[index] = False
