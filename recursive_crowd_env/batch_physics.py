"""Many walled worlds of walkers stepped as one batch.

Every world keeps its own pymunk ``Space``, built by :meth:`CrowdPhysics.reset` itself, so that
its contacts are resolved in the same order and to the same floats as in a parallel environment
of one world: pymunk orders a space's contacts by its spatial index, which other worlds in the
same space would change. What the batch shares is everything around the spaces: one buffer
reads the bodies of all worlds, one record array writes them, and the numpy work (commands,
pairs, contacts) runs once over every world's walkers.
"""

from __future__ import annotations

import numpy as np

from .constants import DT, WALKER_RADIUS
from .kinematics import command_to_velocity
from .physics import _MIN_PAIR_RADIUS, CrowdPhysics, _batch, _pair_distances, update_contacts
from .state_vector import heading_rotation

__all__ = ["BatchPhysics", "WorldView"]


class BatchPhysics:
    """``num_worlds`` worlds of ``n_agents`` walker slots each, indexed as one crowd: slot ``k``
    of world ``e`` is row ``e * n_agents + k`` of every array.

    The attributes mirror :class:`~recursive_crowd_env.physics.CrowdPhysics`: ``positions``
    (N, 2) m, ``velocities`` (N, 2) m/s, ``headings`` (N,) rad, ``yaw_rates`` (N,) rad/s,
    ``alive``, :attr:`live`, :attr:`rotation` and :attr:`pairs`, the latter only ever pairing
    walkers of the same world. A world's rows after :meth:`reset_world` and every
    :meth:`step` hold the same floats as a ``CrowdPhysics`` given that world's commands.
    """

    def __init__(self, num_worlds: int, n_agents: int, pair_radius: float = _MIN_PAIR_RADIUS,
                 dt: float = DT):
        self.num_worlds, self.n_agents, self.dt = int(num_worlds), int(n_agents), dt
        self.radius = WALKER_RADIUS
        self.pair_radius = pair_radius
        n_total = self.num_worlds * self.n_agents
        self.worlds = [CrowdPhysics(dt) for _ in range(self.num_worlds)]
        self.positions = np.zeros((n_total, 2))
        self.velocities = np.zeros((n_total, 2))
        self.headings = np.zeros(n_total)
        self.yaw_rates = np.zeros(n_total)
        self.alive = np.zeros(n_total, dtype=bool)
        self._live = np.zeros(0, dtype=np.intp)
        self._rotation = heading_rotation(self.headings)
        i, j = np.triu_indices(self.n_agents, 1)
        base = (np.arange(self.num_worlds) * self.n_agents)[:, None]
        # Every same-world pair, world by world: sorted by (i, j) as CrowdPhysics lists them.
        self._candidates = ((base + i).ravel().astype(np.intp), (base + j).ravel().astype(np.intp))
        self._contacts = np.zeros(0, dtype=np.int64)
        self._pairs = (np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp), np.zeros(0))
        self._slot_of: list[dict[int, int]] = [{} for _ in range(self.num_worlds)]
        self._records: list[np.ndarray | None] = [None] * self.num_worlds
        self._gather = None
        self.use_batch = _batch is not None
        if self.use_batch:
            fields = _batch.BodyFields
            self._get = fields.ANGLE | fields.POSITION | fields.VELOCITY | \
                fields.ANGULAR_VELOCITY
            self._set = fields.VELOCITY | fields.ANGULAR_VELOCITY
            glay, slay = _batch.get_body_layout(self._get), _batch.get_body_layout(self._set)
            self._stride = glay.float_stride
            self._cols = (glay[fields.POSITION][0], glay[fields.VELOCITY][0],
                          glay[fields.ANGLE][0], glay[fields.ANGULAR_VELOCITY][0],
                          slay[fields.VELOCITY][0], slay[fields.ANGULAR_VELOCITY][0])
            # One block of records per world, room for its walkers and the walls' static
            # body; a world's records fill the front of its block in pymunk's order.
            self._rows_per_world = self.n_agents + 1
            self._set_records = np.zeros((self.num_worlds * self._rows_per_world,
                                          slay.float_stride))
            self._set_bufs = []
            for e in range(self.num_worlds):
                buf = _batch.Buffer()
                lo = e * self._rows_per_world
                buf.set_float_buf(self._set_records[lo:lo + self._rows_per_world])
                self._set_bufs.append(buf)
            self._read_buf = _batch.Buffer()

    @property
    def live(self) -> np.ndarray:
        """Rows of the walkers still in their worlds, ascending."""
        return self._live

    @property
    def rotation(self) -> np.ndarray:
        """(N, 4) ``[cos, -sin, sin, cos]`` of :attr:`headings`."""
        return self._rotation

    @property
    def pairs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(i, j, distance)`` of the live same-world pairs closer than :attr:`pair_radius`,
        i < j, sorted."""
        return self._pairs

    def world_rows(self, world: int) -> slice:
        """The rows of ``world``'s slots."""
        return slice(world * self.n_agents, (world + 1) * self.n_agents)

    def world_view(self, world: int) -> WorldView:
        """``world``'s rows, read as a :class:`CrowdPhysics` of that world alone is read."""
        return WorldView(self, self.world_rows(world))

    # -- episodes ----------------------------------------------------------------------------
    def reset_world(self, world: int, positions, headings, velocities, half_size: float) -> None:
        """Place ``world``'s walkers as :meth:`CrowdPhysics.reset` does; call :meth:`refresh`
        once every world to be reset is."""
        ph = self.worlds[world]
        ph.reset(positions, headings, velocities, half_size)
        if len(ph.bodies) != self.n_agents:
            raise ValueError(f"a layout of {len(ph.bodies)} walkers in a batch of "
                             f"{self.n_agents} walker slots per world")
        rows = self.world_rows(world)
        self.positions[rows] = ph.positions
        self.velocities[rows] = ph.velocities
        self.headings[rows] = ph.headings
        self.yaw_rates[rows] = ph.yaw_rates
        self.alive[rows] = True
        n_total = self.alive.size
        if self._contacts.size:
            self._contacts = self._contacts[self._contacts // n_total // self.n_agents != world]
        self._slot_of[world] = {b.id: rows.start + k for k, b in enumerate(ph.bodies)}
        self._records[world] = None
        self._gather = None

    def refresh(self) -> None:
        """Recompute the live rows, rotations and pairs after worlds were reset."""
        self._live = np.flatnonzero(self.alive)
        self._rotation = heading_rotation(self.headings)
        self._find_pairs()

    def remove(self, rows: np.ndarray) -> None:
        """Take the walkers ``rows`` out of their worlds; their last state is kept (speeds
        zeroed), as :meth:`CrowdPhysics.remove` keeps it."""
        rows = np.asarray(rows, dtype=np.intp)
        rows = rows[self.alive[rows]]
        if not rows.size:
            return
        n = self.n_agents
        for row in rows.tolist():
            world = row // n
            body = self.worlds[world].bodies[row - world * n]
            self.worlds[world].space.remove(body, *body.shapes)
            self._records[world] = None
        self._gather = None
        self.alive[rows] = False
        self._live = np.flatnonzero(self.alive)
        self.velocities[rows] = 0.0
        self.yaw_rates[rows] = 0.0
        n_total = self.alive.size
        gone = ~self.alive
        if self._contacts.size:
            i, j = np.divmod(self._contacts, n_total)
            self._contacts = self._contacts[~(gone[i] | gone[j])]
        i, j, d = self._pairs
        keep = ~(gone[i] | gone[j])
        self._pairs = (i[keep], j[keep], d[keep])

    # -- stepping ----------------------------------------------------------------------------
    def _find_pairs(self) -> None:
        a, b = self._candidates
        if self._live.size < self.alive.size:
            keep = self.alive[a] & self.alive[b]
            a, b = a[keep], b[keep]
        dist = _pair_distances(self.positions, a, b)
        close = dist < max(self.pair_radius, _MIN_PAIR_RADIUS)
        self._pairs = (a[close], b[close], dist[close])

    def _world_records(self, world: int) -> np.ndarray:
        """The rows of ``world``'s bodies in pymunk's order (-1: the walls' static body), and
        its block of set records filled as pymunk holds them (the static one written back
        unchanged)."""
        records = self._records[world]
        if records is None:
            space = self.worlds[world].space
            fields = _batch.BodyFields
            buf = _batch.Buffer()
            _batch.get_space_bodies(space, fields.BODY_ID | self._set, buf)
            ids = np.frombuffer(buf.int_buf(), dtype=np.uintp).tolist()
            slot_of = self._slot_of[world]
            records = np.array([slot_of.get(k, -1) for k in ids], dtype=np.intp)
            lo = world * self._rows_per_world
            values = np.frombuffer(buf.float_buf(), dtype=np.float64)
            self._set_records[lo:lo + records.size] = values.reshape(records.size, -1)
            self._records[world] = records
        return records

    def _mapping(self):
        """Where each live walker's records are: ``(read rows, walker rows, set rows, rows
        into live)``, rebuilt after a world changed its bodies."""
        if self._gather is None:
            records = [self._world_records(e) for e in range(self.num_worlds)]
            slots = np.concatenate(records)
            set_rows = np.concatenate([e * self._rows_per_world + np.arange(r.size)
                                       for e, r in enumerate(records)])
            ours = np.flatnonzero(slots >= 0)
            walkers = slots[ours]
            self._gather = (ours, walkers, set_rows[ours], np.searchsorted(self._live, walkers),
                            slots.size)
        return self._gather

    def step(self, commands: np.ndarray) -> list[tuple[int, int]]:
        """Apply the trunk-velocity commands (N, 3) of the live walkers for one step in every
        world; rows of finished walkers are ignored.

        Returns the pairs (i, j), i < j, whose discs came into contact during this step."""
        live = self._live
        n_total = self.alive.size
        if live.size == n_total:
            new_v, new_w = command_to_velocity(None, self.velocities, self.yaw_rates, commands,
                                               self.dt, rotation=self._rotation)
        else:
            new_v, new_w = command_to_velocity(
                None, self.velocities.take(live, axis=0), self.yaw_rates[live],
                commands.take(live, axis=0), self.dt, rotation=self._rotation.take(live, axis=0))
        if self.use_batch:
            self._step_batched(new_v, new_w)
        else:
            self._step_bodies(live, new_v, new_w)
        self._rotation = heading_rotation(self.headings)
        self._find_pairs()
        self._contacts, new = update_contacts(self._contacts, self._pairs, n_total)
        return new

    def _step_batched(self, new_v: np.ndarray, new_w: np.ndarray) -> None:
        ours, walkers, set_rows, in_live, n_records = self._mapping()
        rec = self._set_records
        p, v, angle, w, set_v, set_w = self._cols
        rec[set_rows, set_v:set_v + 2] = new_v.take(in_live, axis=0)
        rec[set_rows, set_w] = new_w[in_live]
        dt = self.dt
        set_bodies, get_bodies = _batch.set_space_bodies, _batch.get_space_bodies
        for ph, buf in zip(self.worlds, self._set_bufs, strict=True):
            set_bodies(ph.space, self._set, buf)
            ph.space.step(dt)
        read = self._read_buf
        read.clear()
        for ph in self.worlds:
            get_bodies(ph.space, self._get, read)
        got = np.frombuffer(read.float_buf(), dtype=np.float64).reshape(-1, self._stride)
        if got.shape[0] != n_records:
            raise RuntimeError("bodies were added to or removed from a world's space behind "
                               "the batch's back")
        got = got.take(ours, axis=0)
        self.positions[walkers] = got[:, p:p + 2]
        self.velocities[walkers] = got[:, v:v + 2]
        self.headings[walkers] = got[:, angle]
        self.yaw_rates[walkers] = got[:, w]

    def _step_bodies(self, live: np.ndarray, new_v: np.ndarray, new_w: np.ndarray) -> None:
        """Body by body, for pymunk versions without the batch module."""
        n = self.n_agents
        bodies = [self.worlds[row // n].bodies[row % n] for row in live.tolist()]
        for body, vel, yaw in zip(bodies, new_v.tolist(), new_w.tolist(), strict=True):
            body.velocity = (vel[0], vel[1])
            body.angular_velocity = yaw
        for ph in self.worlds:
            ph.space.step(self.dt)
        self.positions[live] = [tuple(b.position) for b in bodies]
        self.velocities[live] = [tuple(b.velocity) for b in bodies]
        self.headings[live] = [b.angle for b in bodies]
        self.yaw_rates[live] = [b.angular_velocity for b in bodies]


class WorldView:
    """One world's rows of a :class:`BatchPhysics` (views, not copies): its ``positions``,
    ``velocities``, ``headings``, ``yaw_rates``, ``alive`` and ``live``, indexed from 0."""

    def __init__(self, physics: BatchPhysics, rows: slice):
        self.positions = physics.positions[rows]
        self.velocities = physics.velocities[rows]
        self.headings = physics.headings[rows]
        self.yaw_rates = physics.yaw_rates[rows]
        self.alive = physics.alive[rows]
        self.live = np.flatnonzero(self.alive)
