"""The physics core: pymunk discs driven by bounded-acceleration velocity commands.

Kept apart from the PettingZoo layer (as MPE2 splits its core from its envs) so that the
scenarios, the environment and the benchmarks all move walkers the same way.
"""

from __future__ import annotations

import numpy as np
import pymunk

from .constants import COLLISION_DISTANCE, DT, WALKER_MASS, WALKER_RADIUS
from .kinematics import command_to_velocity
from .obstacles import OBSTACLE_CATEGORY, WALKER_FILTER, ObstacleMap
from .state_vector import heading_rotation

try:  # pymunk >= 7: one C call moves the state of every body; older versions go body by body.
    from pymunk import batch as _batch

    _batch.set_space_bodies  # noqa: B018 - the setter came later than the getter
except (ImportError, AttributeError):
    _batch = None

CONTACT_RELEASE_MARGIN = 0.02
"""A contact ends only once the centres are this much (m) beyond the collision distance, so that
discs resting against each other (pymunk keeps a tiny overlap) count one collision, not many."""

COLLISION_SLOP = 0.002
"""Overlap pymunk tolerates before pushing discs apart, m (its default of 0.1 is too loose)."""

_MIN_PAIR_RADIUS = COLLISION_DISTANCE + CONTACT_RELEASE_MARGIN + 1e-6

GRID_MIN_AGENTS = 80
"""From this many live walkers on, close pairs are found through a uniform grid of cells instead
of all pairs, past the crowd size where building the grid costs less than it saves; both give
the same pairs."""


def _pair_distances(positions, i, j):
    d = positions.take(i, axis=0) - positions.take(j, axis=0)  # take: a fast row gather
    # The same einsum as ``distances``, so that pair and matrix distances agree to the bit.
    return np.sqrt(np.einsum("ij,ij->i", d, d))


_TRIU: dict[int, tuple[np.ndarray, np.ndarray]] = {}


def _all_pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    pairs = _TRIU.get(n)
    if pairs is None:
        if len(_TRIU) > 64:
            _TRIU.clear()
        pairs = _TRIU[n] = np.triu_indices(n, 1)
    return pairs


def _grid_pairs(p: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Candidate pairs (a, b), a < b, covering every pair of rows of ``p`` closer than
    ``radius``: all pairs in the same or adjacent cells of a grid of side ``radius``."""
    n = p.shape[0]
    cell = np.floor(p / radius).astype(np.int64)
    cell -= cell.min(axis=0) - 1
    rows = int(cell[:, 1].max()) + 2
    key = cell[:, 0] * rows + cell[:, 1]
    order = np.argsort(key, kind="stable")
    offsets = (np.arange(-1, 2)[:, None] * rows + np.arange(-1, 2)[None, :]).ravel()
    wanted = (key[:, None] + offsets[None, :]).ravel()
    cells = (int(cell[:, 0].max()) + 2) * rows
    if cells <= 16 * n + 4096:
        # A table over all cells beats binary search unless the walkers are very spread out.
        count = np.bincount(key, minlength=cells)
        first = np.cumsum(count) - count
        lo, count = first[wanted], count[wanted]
    else:
        sorted_key = key[order]
        lo = np.searchsorted(sorted_key, wanted, "left")
        count = np.searchsorted(sorted_key, wanted, "right") - lo
    total = int(count.sum())
    a = np.repeat(np.repeat(np.arange(n), offsets.size), count)
    start = np.repeat(lo - (np.cumsum(count) - count), count)
    b = order[np.arange(total) + start]
    keep = a < b
    a, b = a[keep], b[keep]
    flat = np.sort(a * n + b)
    return flat // n, flat % n


def close_pairs(positions: np.ndarray, index: np.ndarray, radius: float,
                method: str = "auto") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The pairs of walkers in ``index`` (ascending, no repeats) whose centres are closer than
    ``radius``.

    Returns ``(i, j, distance)``: walker indices with ``i < j``, sorted by ``(i, j)``, and their
    centre distances (m), computed as :meth:`CrowdPhysics.distances` computes them.
    ``method``: ``"all"`` tests every pair, ``"grid"`` only pairs in neighbouring cells of a
    uniform grid, ``"auto"`` the grid from :data:`GRID_MIN_AGENTS` walkers on.
    """
    index = np.asarray(index, dtype=np.intp)
    n = index.size
    if n < 2:
        empty = np.zeros(0, dtype=np.intp)
        return empty, empty, np.zeros(0)
    every = n == positions.shape[0] and index[-1] == n - 1  # index is 0, 1, ..., n - 1
    p = positions if every else positions[index]
    if method == "grid" or (method == "auto" and n >= GRID_MIN_AGENTS):
        a, b = _grid_pairs(p, radius)
    elif method in ("all", "auto"):
        a, b = _all_pairs(n)
    else:
        raise ValueError(f"unknown method {method!r}; expected 'auto', 'all' or 'grid'")
    dist = _pair_distances(p, a, b)
    close = dist < radius
    a, b, dist = a[close], b[close], dist[close]
    return (a, b, dist) if every else (index[a], index[b], dist)


def update_contacts(contacts: np.ndarray, pairs: tuple[np.ndarray, np.ndarray, np.ndarray],
                    n: int) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """The contacts after a step and the pairs whose contact began on it.

    ``contacts`` holds the keys ``i * n + j`` (ascending) of the pairs in contact before the
    step, ``pairs`` the ``(i, j, distance)`` of :meth:`CrowdPhysics.pairs` after it. Returns the
    new keys and the pairs ``(i, j)``, i < j, that came into contact."""
    i, j, dist = pairs
    if not i.size:
        return contacts[:0], []
    touching = dist < COLLISION_DISTANCE
    if not contacts.size and not touching.any():  # the usual case: nothing to do
        return contacts, []
    keys = i.astype(np.int64) * n + j
    released = dist > COLLISION_DISTANCE + CONTACT_RELEASE_MARGIN
    if contacts.size:
        at = np.minimum(np.searchsorted(contacts, keys), contacts.size - 1)
        was = contacts[at] == keys
    else:
        was = np.zeros(keys.size, dtype=bool)
    # Pairs beyond pair_radius are past the release distance, so only listed pairs stay.
    new = touching & ~was
    return keys[(was | touching) & ~released], list(zip(i[new].tolist(), j[new].tolist(),
                                                         strict=True))


class CrowdPhysics:
    """N walker discs in a walled square world, stepped at ``dt`` with bounded accelerations.

    A fresh ``pymunk.Space`` is built by every :meth:`reset`: pymunk caches contact impulses
    between steps, so reusing a space would make episodes depend on the ones before them.

    After every :meth:`reset` and :meth:`step`, :attr:`pairs` lists the live walkers closer than
    :attr:`pair_radius` (at least the contact release distance), which the environment raises to
    what it needs (its sensing radius), so that no caller has to look at all pairs again, and
    :attr:`rotation` holds the cosines and sines of the headings. Likewise every step measures
    the live walkers against the obstacles within :attr:`obstacle_reach` (m) of them, raised by
    the environment to its sensing radius, for its contacts and its infos alike
    (``obstacles.last``).
    """

    def __init__(self, dt: float = DT, radius: float = WALKER_RADIUS, mass: float = WALKER_MASS):
        self.dt = dt
        self.radius = radius
        self.mass = mass
        self.space: pymunk.Space | None = None
        self.bodies: list[pymunk.Body] = []
        self.alive = np.zeros(0, dtype=bool)
        self.pair_radius = _MIN_PAIR_RADIUS
        self.obstacle_reach = 0.0
        self.pair_method = "auto"
        self.use_batch = _batch is not None
        self._live = np.zeros(0, dtype=np.intp)
        self.obstacles = ObstacleMap()
        self.new_obstacle_contacts: list[tuple[int, int]] = []

    def reset(self, positions, headings, velocities, half_size: float,
              obstacles: ObstacleMap | None = None) -> None:
        """Place walkers (positions (N,2) m, headings (N,) rad, world velocities (N,2) m/s)
        in the square of ``half_size`` (m) with the static ``obstacles``."""
        self.space = pymunk.Space()
        self.space.collision_slop = COLLISION_SLOP
        self.space.iterations = 20
        walls = [((-half_size, -half_size), (half_size, -half_size)),
                 ((half_size, -half_size), (half_size, half_size)),
                 ((half_size, half_size), (-half_size, half_size)),
                 ((-half_size, half_size), (-half_size, -half_size))]
        for a, b in walls:
            wall = pymunk.Segment(self.space.static_body, a, b, 0.05)
            wall.friction = 0.0
            wall.elasticity = 0.0
            wall.filter = pymunk.ShapeFilter(categories=OBSTACLE_CATEGORY)
            self.space.add(wall)
        self.obstacles = obstacles if obstacles is not None else ObstacleMap()
        self.obstacles.add_to(self.space)
        self.half_size = half_size
        moment = pymunk.moment_for_circle(self.mass, 0.0, self.radius)
        self.bodies = []
        for p, h, v in zip(np.asarray(positions, float).tolist(), np.asarray(headings).tolist(),
                           np.asarray(velocities, float).tolist(), strict=False):
            body = pymunk.Body(self.mass, moment)
            body.position = tuple(p)
            body.angle = h
            body.velocity = tuple(v)
            shape = pymunk.Circle(body, self.radius)
            # Frictionless discs slide past each other instead of spinning on contact.
            shape.friction = 0.0
            shape.elasticity = 0.0
            shape.filter = WALKER_FILTER
            self.space.add(body, shape)
            self.bodies.append(body)
        n = len(self.bodies)
        self.alive = np.ones(n, dtype=bool)
        self._live = np.arange(n)
        self._contacts = np.zeros(0, dtype=np.int64)
        self.positions = np.empty((n, 2))
        self.velocities = np.empty((n, 2))
        self.headings = np.empty(n)
        self.yaw_rates = np.empty(n)
        self._native = None
        self.obstacles.reset_contacts(n)
        self.new_obstacle_contacts = []
        self._read(self._live)
        self._find_pairs()

    @property
    def rotation(self) -> np.ndarray:
        """(N, 4) ``[cos, -sin, sin, cos]`` of :attr:`headings`
        (:func:`state_vector.heading_rotation`), for ``to_frame`` and ``to_world``."""
        return self._rotation

    def __getstate__(self):
        # The batch buffers are C memory; they are rebuilt on first use after unpickling.
        state = self.__dict__.copy()
        state["_native"] = None
        return state

    @property
    def live(self) -> np.ndarray:
        """Indices of the walkers still in the world, ascending."""
        return self._live

    @property
    def in_contact(self) -> np.ndarray:
        """(N, N) bool: pairs whose contact has begun and not yet been released."""
        n = len(self.bodies)
        out = np.zeros((n, n), dtype=bool)
        i, j = np.divmod(self._contacts, max(n, 1))
        out[i, j] = out[j, i] = True
        return out

    @property
    def pairs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(i, j, distance)`` of the live pairs closer than :attr:`pair_radius`, i < j, sorted."""
        return self._pairs

    def _find_pairs(self) -> None:
        radius = max(self.pair_radius, _MIN_PAIR_RADIUS)
        self._pairs = close_pairs(self.positions, self._live, radius, self.pair_method)

    # -- reading and writing the bodies -----------------------------------------------------
    def _native_order(self):
        """Where pymunk's batch records of the live bodies go: rebuilt after a removal, since
        the space then moves its last body into the freed slot. The static body of the walls
        has a record too; it is written back unchanged."""
        if self._native is None:
            fields = _batch.BodyFields
            get = fields.BODY_ID | fields.ANGLE | fields.POSITION | fields.VELOCITY | \
                fields.ANGULAR_VELOCITY
            setting = fields.VELOCITY | fields.ANGULAR_VELOCITY
            glay, slay = _batch.get_body_layout(get), _batch.get_body_layout(setting)
            buf = _batch.Buffer()
            _batch.get_space_bodies(self.space, fields.BODY_ID | setting, buf)
            ids = np.frombuffer(buf.int_buf(), dtype=np.uintp).copy()
            records = np.frombuffer(buf.float_buf(), dtype=np.float64).reshape(
                ids.size, slay.float_stride).copy()
            where = {body.id: i for i, body in enumerate(self.bodies)}
            index = np.array([where.get(k, -1) for k in ids.tolist()], dtype=np.intp)
            ours = np.flatnonzero(index >= 0)
            index = index[ours]
            # Until a walker leaves, the records are those of all bodies in order (and the
            # walls'): then slices replace the gathers.
            if index.size == len(self.bodies) and np.array_equal(index, np.arange(index.size)) \
                    and index.size and ours[-1] - ours[0] == index.size - 1:
                ours = slice(int(ours[0]), int(ours[-1]) + 1)
                index = slice(None)
            set_buf = _batch.Buffer()
            set_buf.set_float_buf(records)
            self._native = {
                "ids": ids.tobytes(), "ours": ours, "index": index,
                "rows": slice(None) if isinstance(index, slice) else
                np.searchsorted(self._live, index),
                "get": get, "get_buf": _batch.Buffer(), "stride": glay.float_stride,
                "pos": glay[fields.POSITION][0], "angle": glay[fields.ANGLE][0],
                "vel": glay[fields.VELOCITY][0], "yaw": glay[fields.ANGULAR_VELOCITY][0],
                "set": setting, "set_buf": set_buf, "records": records,
                "set_vel": slay[fields.VELOCITY][0], "set_yaw": slay[fields.ANGULAR_VELOCITY][0],
            }
        return self._native

    def _read(self, live: np.ndarray) -> None:
        if not live.size:
            self._rotation = heading_rotation(self.headings)
            return
        if self.use_batch:
            nat = self._native_order()
            buf = nat["get_buf"]
            buf.clear()
            _batch.get_space_bodies(self.space, nat["get"], buf)
            if buf.int_buf()[:] != nat["ids"]:
                # Someone else added or removed bodies: map the records afresh.
                self._native = None
                nat = self._native_order()
            rec = np.frombuffer(buf.float_buf(), dtype=np.float64).reshape(-1, nat["stride"])
            ours = nat["ours"]
            rec = rec[ours] if isinstance(ours, slice) else rec.take(ours, axis=0)
            index = nat["index"]
            self.positions[index] = rec[:, nat["pos"]:nat["pos"] + 2]
            self.velocities[index] = rec[:, nat["vel"]:nat["vel"] + 2]
            self.headings[index] = rec[:, nat["angle"]]
            self.yaw_rates[index] = rec[:, nat["yaw"]]
        else:
            bodies = [self.bodies[i] for i in live.tolist()]
            self.positions[live] = [tuple(b.position) for b in bodies]
            self.velocities[live] = [tuple(b.velocity) for b in bodies]
            self.headings[live] = [b.angle for b in bodies]
            self.yaw_rates[live] = [b.angular_velocity for b in bodies]
        self._rotation = heading_rotation(self.headings)

    def _write(self, live: np.ndarray, velocity: np.ndarray, yaw_rate: np.ndarray) -> None:
        if self.use_batch:
            nat = self._native_order()
            rows, rec, ours = nat["rows"], nat["records"], nat["ours"]
            if not isinstance(rows, slice):  # take: a fast row gather
                velocity, yaw_rate = velocity.take(rows, axis=0), yaw_rate[rows]
            rec[ours, nat["set_vel"]:nat["set_vel"] + 2] = velocity
            rec[ours, nat["set_yaw"]] = yaw_rate
            _batch.set_space_bodies(self.space, nat["set"], nat["set_buf"])
            return
        for i, v, w in zip(live.tolist(), velocity.tolist(), yaw_rate.tolist(), strict=False):
            body = self.bodies[i]
            body.velocity = (v[0], v[1])
            body.angular_velocity = w

    def remove(self, index: int) -> None:
        """Take a walker out of the world (it reached its goal); its last state is kept."""
        if self.alive[index]:
            body = self.bodies[index]
            self.space.remove(body, *body.shapes)
            self.alive[index] = False
            self._live = np.flatnonzero(self.alive)
            self._native = None
            self.velocities[index] = 0.0
            self.yaw_rates[index] = 0.0
            n = max(len(self.bodies), 1)
            i, j = np.divmod(self._contacts, n)
            self._contacts = self._contacts[(i != index) & (j != index)]
            i, j, d = self._pairs
            keep = (i != index) & (j != index)
            self._pairs = (i[keep], j[keep], d[keep])
            self.obstacles.release(index)

    def step(self, commands: np.ndarray) -> list[tuple[int, int]]:
        """Apply trunk-velocity commands (N, 3) of the live walkers for one step.

        Returns the pairs (i, j), i < j, whose discs came into contact during this step;
        :attr:`new_obstacle_contacts` holds the ``(walker, obstacle)`` contacts that began.
        """
        live = self._live
        if live.size == len(self.bodies):
            new_v, new_w = command_to_velocity(None, self.velocities, self.yaw_rates,
                                               commands, self.dt, rotation=self._rotation)
            self._write(live, new_v, new_w)
        elif live.size:
            new_v, new_w = command_to_velocity(
                None, self.velocities.take(live, axis=0), self.yaw_rates[live],
                commands.take(live, axis=0), self.dt, rotation=self._rotation.take(live, axis=0))
            self._write(live, new_v, new_w)
        self.space.step(self.dt)
        self._read(live)
        self._find_pairs()
        if len(self.obstacles):
            self.new_obstacle_contacts = self.obstacles.update_contacts(
                self.positions, live, reach=self.obstacle_reach)
        return self._update_contacts()

    def _update_contacts(self) -> list[tuple[int, int]]:
        self._contacts, new = update_contacts(self._contacts, self._pairs, len(self.bodies))
        return new

    def distances(self, index: np.ndarray | None = None) -> np.ndarray:
        """Centre distances (n, n) between the walkers in ``index`` (default: all), m."""
        p = self.positions if index is None else self.positions[index]
        diff = p[:, None, :] - p[None, :, :]
        dist = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
        np.fill_diagonal(dist, np.inf)
        return dist
