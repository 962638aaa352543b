"""The PettingZoo parallel environment ``recursive_crowd_v0``."""

from __future__ import annotations

import functools
import math
from typing import Any

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv

from . import constants as C
from .gait import JOINT_LIMITS, gait_step, joint_angles
from .physics import GRID_MIN_AGENTS, CrowdPhysics
from .scenarios import make_scenario
from .state_vector import (
    NO_PARTNER,
    partner_reference,
    rotate_to_frame,
    to_frame,
    wrap_angle,
    wrap_relative_heading,
)
from .targets import pair_collision_times, select_targets_from_pairs

DEFAULTS: dict[str, Any] = {
    "scenario": "head_on",
    "scenario_kwargs": None,
    "max_cycles": 2000,
    "goal_radius": 0.3,
    "sensing_radius": C.SENSING_RADIUS,
    "target_horizon": 5.0,
    "partner_frame": "trunk",
    "observation": "paper",
    "n_neighbours": 4,
    "progress_reward": 1.0,
    "collision_penalty": 1.0,
    "personal_space_penalty": 0.5,
    "personal_space": 0.2,
    "arrival_reward": 1.0,
    "terminate_on_collision": False,
    "render_mode": None,
    "render_size": 480,
}

_OBS_VELOCITY_BOUND = np.array([3.0, 3.0, 6.0])
_OBS_PARTNER_BOUND = 50.0
_SWAP = np.array([1, 0])


def _check_config(kwargs: dict[str, Any]) -> dict[str, Any]:
    unknown = sorted(set(kwargs) - set(DEFAULTS))
    if unknown:
        raise ValueError(f"unknown keyword argument(s) {unknown}; known: {sorted(DEFAULTS)}")
    cfg = {**DEFAULTS, **kwargs}

    def bad(name, why):
        raise ValueError(f"keyword argument {name!r}={cfg[name]!r} {why}")

    for name in ("max_cycles", "n_neighbours", "render_size"):
        value = cfg[name]
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < (
                0 if name == "n_neighbours" else 1):
            bad(name, "must be a positive integer" if name != "n_neighbours"
                else "must be an integer >= 0")
    for name in ("goal_radius", "sensing_radius", "target_horizon"):
        if not isinstance(cfg[name], (int, float)) or not np.isfinite(cfg[name]) or cfg[name] <= 0:
            bad(name, "must be a finite number > 0")
    for name in ("progress_reward", "collision_penalty", "personal_space_penalty",
                 "personal_space", "arrival_reward"):
        if not isinstance(cfg[name], (int, float)) or not np.isfinite(cfg[name]) or cfg[name] < 0:
            bad(name, "must be a finite number >= 0")
    if cfg["partner_frame"] not in ("trunk", "reference"):
        bad("partner_frame", "must be 'trunk' or 'reference'")
    if cfg["observation"] not in ("paper", "extended"):
        bad("observation", "must be 'paper' or 'extended'")
    if cfg["render_mode"] not in (None, "human", "rgb_array"):
        bad("render_mode", "must be None, 'human' or 'rgb_array'")
    if not isinstance(cfg["scenario"], str):
        bad("scenario", "must be a scenario name")
    if cfg["scenario_kwargs"] is not None and not isinstance(cfg["scenario_kwargs"], dict):
        bad("scenario_kwargs", "must be a dict")
    return cfg


_ZIP_MIN_ROWS = 8
"""From this many rows on, :func:`_row_slices` zips over column ranges (measured break-even)."""


def _row_slices(block: np.ndarray):
    """Per row of an info block, its ``(position, velocity, trunk velocity, joints, start,
    goal)`` slices, views into ``block``.

    Zipping over the column ranges makes the views in C, cheaper per row than slicing every row
    in Python but dearer to set up; both give the same views."""
    if block.shape[0] < _ZIP_MIN_ROWS:
        return [(r[0:2], r[2:4], r[4:7], r[7:27], r[27:29], r[29:31]) for r in block]
    return zip(block[:, 0:2], block[:, 2:4], block[:, 4:7], block[:, 7:27], block[:, 27:29],
               block[:, 29:31], strict=True)


class CrowdParallelEnv(ParallelEnv):
    """Disc-shaped walkers crossing, passing and weaving through each other.

    ## Description
    Every walker is a pymunk disc (radius 0.25 m, 70 kg) stepped at 100 Hz. It asks for a
    trunk velocity; its body reaches it through bounded accelerations (3 m/s^2 planar,
    10 rad/s^2 yaw) and pymunk resolves contacts. Each walker observes the 26-dim state vector
    of Takano, Jodan and Nakamura (2015) with the partner it attends to: the walker within the
    sensing radius with the earliest predicted collision at constant velocities, else the
    nearest one within it.

    ## Spaces
    - Action: ``Box(3)`` float32, the desired trunk velocity in the walker's own frame:
      forward in [-0.5, 2.0] m/s, lateral in [-0.5, 0.5] m/s (positive left), yaw rate in
      [-2, 2] rad/s (counter-clockwise positive). Values outside are clipped; NaN, infinity or a
      wrong shape raise ``ValueError``.
    - Observation (``observation="paper"``): ``Box(26)`` float32, ``[v (3), q (20), p (3)]``:
      trunk velocity (m/s, m/s, rad/s), the 20 joints of :data:`gait.JOINT_NAMES` (rad), and
      the target in the walker's trunk frame (``partner_frame="trunk"``: x, y in m, relative
      heading in (-pi/2, 3pi/2] rad) or relative to its start-goal line
      (``partner_frame="reference"``). With no target, ``p`` is
      :data:`state_vector.NO_PARTNER` (a walker 5 m to the left walking the same way) and
      ``infos[agent]["has_target"]`` is False. ``observation="extended"`` appends the goal in
      the trunk frame (2, m) and the ``n_neighbours`` nearest walkers within the sensing radius
      as (x, y, vx, vy, present) in the trunk frame (m, m/s), nearest first, zero-padded.
    - ``state()``: per possible agent ``[x, y, heading, vx, vy, yaw_rate, goal_x, goal_y]``
      (m, rad, m/s, rad/s), zeros once it has finished.

    ## Rewards
    Per step: ``progress_reward`` per metre of progress towards the goal, minus
    ``collision_penalty`` per new contact, minus ``personal_space_penalty`` per second spent
    with a gap under ``personal_space`` m to another disc, plus ``arrival_reward`` on reaching
    the goal.

    ## Episode End
    A walker terminates when its centre comes within ``goal_radius`` m of its goal: it leaves
    the world and ``agents``. All walkers truncate after ``max_cycles`` steps. A collision
    (centres closer than 0.5 m) is counted once per contact and pair, reported in
    ``infos[agent]["new_collisions"]``, and ends nothing unless ``terminate_on_collision``.

    ## Arguments
    ``scenario`` (one of ``scenarios.SCENARIOS``) and ``scenario_kwargs`` (its parameters),
    ``max_cycles`` (steps), ``goal_radius`` (m), ``sensing_radius`` (m), ``target_horizon``
    (s), ``partner_frame``, ``observation``, ``n_neighbours``, the reward weights above,
    ``terminate_on_collision``, ``render_mode`` (``"human"`` or ``"rgb_array"``) and
    ``render_size`` (pixels). Unknown names and out-of-range values raise ``ValueError``.

    ## Version History
    - v0: initial release.
    """

    metadata = {"name": "recursive_crowd_v0", "render_modes": ["human", "rgb_array"],
                "render_fps": 25, "is_parallelizable": True}

    def __init__(self, **kwargs: Any):
        cfg = _check_config(kwargs)
        self.config = cfg
        self.scenario = make_scenario(cfg["scenario"], cfg["scenario_kwargs"])
        self.scenario_name = cfg["scenario"]
        self.render_mode = cfg["render_mode"]
        self.dt = C.DT
        self.goal_radius = float(cfg["goal_radius"])
        self.sensing_radius = float(cfg["sensing_radius"])
        self.max_cycles = int(cfg["max_cycles"])
        n = self.scenario.n_agents()
        self.possible_agents = [f"walker_{i}" for i in range(n)]
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self._physics = CrowdPhysics()
        self._physics.pair_radius = self._pair_radius()
        self._np_random = np.random.default_rng()
        self._np_random_seed = None
        self._renderer = None

        self._action_space = gymnasium.spaces.Box(C.ACTION_LOW, C.ACTION_HIGH, dtype=np.float32)
        low = np.concatenate([-_OBS_VELOCITY_BOUND, JOINT_LIMITS[:, 0],
                              [-_OBS_PARTNER_BOUND, -_OBS_PARTNER_BOUND, -np.pi / 2]])
        high = np.concatenate([_OBS_VELOCITY_BOUND, JOINT_LIMITS[:, 1],
                               [_OBS_PARTNER_BOUND, _OBS_PARTNER_BOUND, 1.5 * np.pi]])
        if cfg["observation"] == "extended":
            k = int(cfg["n_neighbours"])
            big = 1000.0
            low = np.concatenate([low, [-big, -big], np.tile([-big, -big, -big, -big, 0.0], k)])
            high = np.concatenate([high, [big, big], np.tile([big, big, big, big, 1.0], k)])
        self._obs_low = low.astype(np.float32)
        self._obs_high = high.astype(np.float32)
        # The bounds once per walker, sliced to the live ones: same-shape numpy loops are
        # cheaper than broadcasting ones on arrays this small.
        self._obs_low_rows = np.tile(self._obs_low.astype(float), (n, 1))
        self._obs_high_rows = np.tile(self._obs_high.astype(float), (n, 1))
        self._zero_terms_vanish = all(math.copysign(1.0, cfg[k]) > 0
                                      for k in ("collision_penalty", "personal_space_penalty"))
        self._observation_space = gymnasium.spaces.Box(self._obs_low, self._obs_high,
                                                       dtype=np.float32)
        self.state_space = gymnasium.spaces.Box(-np.inf, np.inf, shape=(8 * n,),
                                                dtype=np.float32)

    # -- spaces -------------------------------------------------------------------------
    def _check_agent(self, agent: str) -> int:
        if agent not in self._index:
            raise ValueError(f"unknown agent {agent!r}; possible agents: {self.possible_agents}")
        return self._index[agent]

    @functools.cache  # noqa: B019 - one env, a handful of agents
    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        self._check_agent(agent)
        return self._observation_space

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> gymnasium.spaces.Box:
        self._check_agent(agent)
        return self._action_space

    # -- episode ------------------------------------------------------------------------
    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._np_random = np.random.default_rng(seed)
            self._np_random_seed = seed
        layout = self.scenario.layout(self._np_random)
        n = layout.n_agents
        self.layout = layout
        velocities = layout.initial_speeds[:, None] * np.stack(
            [np.cos(layout.headings), np.sin(layout.headings)], axis=1)
        self._physics.reset(layout.starts, layout.headings, velocities, layout.half_size)
        self._arange = np.arange(n)
        self.agents = list(self.possible_agents)
        self.num_steps = 0
        self._starts = layout.starts.copy()
        self._goals = layout.goals.copy()
        self._speeds = layout.preferred_speeds.copy()
        self._phase = np.zeros(n)
        self._collisions = np.zeros(n, dtype=int)
        self._goal_reached = np.zeros(n, dtype=bool)
        self._new_collisions: dict[int, list[int]] = {}  # walker -> those it hit this step
        # What _select_targets hands out when no walker sees another, made once per episode;
        # read-only, as everything replaces these arrays instead of writing into them.
        self._no_targets = (np.full(n, -1), np.full(n, np.inf), np.zeros(n, dtype=bool),
                            np.zeros(n), np.tile(NO_PARTNER, (n, 1)))
        for array in self._no_targets:
            array.flags.writeable = False
        ph = self._physics
        self._trunk = self._trunk_velocity()
        self._dist_goal = np.hypot(*(self._goals - ph.positions).T)
        self._select_targets()
        self._joints = joint_angles(self._phase, self._trunk, np.zeros(n), self._neck_yaw())
        observations = self._observations()
        return observations, self._infos()

    def _pair_radius(self) -> float:
        # Every pair any rule looks at (sensing, personal space, contacts) is within this; the
        # small excess keeps float rounding at the boundary from dropping a pair.
        need = max(self.sensing_radius, C.COLLISION_DISTANCE + float(self.config["personal_space"]))
        return need * (1.0 + 1e-9) + 1e-6

    def _trunk_velocity(self) -> np.ndarray:
        """:func:`state_vector.trunk_velocity` of every walker, from the physics' rotation."""
        ph = self._physics
        return np.concatenate([to_frame(ph.velocities, ph.rotation), ph.yaw_rates[:, None]],
                              axis=1)

    def _select_targets(self) -> None:
        ph = self._physics
        i, j, dist = ph.pairs
        if i.size:
            visible = dist < self.sensing_radius
            if not visible.all():
                i, j, dist = i[visible], j[visible], dist[visible]
        if not i.size:
            self._directed = (i, j, dist)
            self._seen = np.zeros((0, 3))
            (self._targets, self._target_times, self._has_target, self._neck,
             self._target_trunk) = self._no_targets
            return
        # Both directions of every pair in range, sorted by walker then neighbour (keys
        # ascending): what the targets, the extended observation and the infos' neighbours
        # all read.
        n = len(self.possible_agents)
        src, dst = np.concatenate([i, j]), np.concatenate([j, i])
        dist = np.concatenate([dist, dist])
        # Pairs that share no walker (one pair always), the most common case in a small crowd:
        # each walker then has just one other in range, its target under any rule, and the
        # predicted collision time (the same floats both ways round) is needed once per pair.
        disjoint = i.size == 1 or np.bincount(src).max() == 1
        if disjoint:
            t = pair_collision_times(ph.positions, ph.velocities, i, j, C.COLLISION_DISTANCE)
            t = np.where(t <= self.config["target_horizon"], t, np.inf)
            self._targets = self._no_targets[0].copy()
            self._targets[src] = dst
            self._target_times = self._no_targets[1].copy()
            self._target_times[src] = t if i.size == 1 else np.concatenate([t, t])
        if i.size > 1:  # (one pair: (i, j) then (j, i) is in order)
            keys = src * n + dst
            order = np.argsort(keys)
            keys, src, dst, dist = keys[order], src[order], dst[order], dist[order]
        self._directed = (src, dst, dist)
        if not disjoint:
            self._targets, self._target_times = select_targets_from_pairs(
                n, src, dst, dist, ph.positions, ph.velocities, C.COLLISION_DISTANCE,
                self.config["target_horizon"])
        # Every src as its dst sees it (state_vector.partner_trunk), which the infos'
        # neighbour state vectors hold; among them each walker's target in its trunk frame,
        # which the trunk-frame observation holds (NO_PARTNER when it has none), and its
        # bearing, which the neck turns to (0 when none).
        rot = ph.rotation.take(dst, axis=0)
        offset = to_frame(ph.positions.take(src, axis=0) - ph.positions.take(dst, axis=0), rot)
        rel = wrap_relative_heading(ph.headings[src] - ph.headings[dst])
        self._seen = np.concatenate([offset, rel[:, None]], axis=1)
        has = self._has_target = self._targets >= 0
        if i.size == 1:  # each walker's target is the other one: rows (j, i) and (i, j)
            # (A copy, not seen[::-1]: numpy's arctan2 rounds differently on negative strides.)
            target = self._seen.take(_SWAP, axis=0)
            self._neck = self._no_targets[3].copy()
            self._neck[src] = np.arctan2(target[:, 1], target[:, 0])
            self._target_trunk = self._no_targets[4].copy()
            self._target_trunk[src] = target
            return
        # The pair (target, walker); a walker without one (target -1, so a negative key)
        # picks row 0, masked below.
        target = self._seen.take(np.searchsorted(keys, self._targets * n + self._arange), axis=0)
        self._neck = np.where(has, np.arctan2(target[:, 1], target[:, 0]), self._no_targets[3])
        self._target_trunk = np.where(has[:, None], target, self._no_targets[4])

    def _sparse(self) -> bool:
        """Whether the extended observation is built from the sensing pairs (linear time) rather
        than the distance matrix; decided per environment, so an episode never switches."""
        method = self._physics.pair_method
        return method == "grid" or (method == "auto"
                                    and len(self.possible_agents) >= GRID_MIN_AGENTS)

    def _neck_yaw(self) -> np.ndarray:
        return self._neck

    def _partner_dims(self, idx: np.ndarray | None) -> np.ndarray:
        """The partner dims of the walkers ``idx`` (None: all of them)."""
        if self.config["partner_frame"] == "trunk":
            return self._target_trunk if idx is None else self._target_trunk.take(idx, axis=0)
        ph = self._physics
        if idx is None:
            idx = self._arange
        has = self._has_target[idx]
        j = np.where(has, self._targets[idx], idx)
        p = partner_reference(self._starts[idx], self._goals[idx], ph.positions[idx],
                              ph.positions[j], ph.headings[j])
        return np.where(has[:, None], p, NO_PARTNER)

    def _observations(self) -> dict[str, np.ndarray]:
        if not self.agents:
            return {}
        idx = self._physics.live
        if idx.size == len(self.possible_agents):
            parts = [self._trunk, self._joints, self._partner_dims(None)]
        else:
            parts = [self._trunk.take(idx, axis=0), self._joints.take(idx, axis=0),
                     self._partner_dims(idx)]
        if self.config["observation"] == "extended":
            parts.extend(self._extended(idx))
        # np.maximum/np.minimum rather than np.clip: the same floats, at a fraction of the cost.
        low, high = self._obs_low_rows, self._obs_high_rows
        if idx.size < low.shape[0]:
            low, high = low[:idx.size], high[:idx.size]
        obs = np.minimum(np.maximum(np.concatenate(parts, axis=1), low), high)
        return dict(zip(self.agents, obs.astype(np.float32), strict=True))

    def _extended(self, idx: np.ndarray) -> list[np.ndarray]:
        ph = self._physics
        goal = rotate_to_frame(self._goals[idx] - ph.positions[idx], ph.headings[idx])
        k = int(self.config["n_neighbours"])
        neigh = np.zeros((len(idx), 5 * k))
        if k and self._sparse():
            self._extended_sparse(idx, k, neigh)
        elif k:
            dist = ph.distances()[idx]
            dist[:, ~ph.alive] = np.inf
            order = np.argsort(dist, axis=1)[:, :k]
            # The walkers' own rows once, not once per slot; take: the same rows as fancy
            # indexing at a fraction of its cost.
            own, heading = ph.positions.take(idx, axis=0), ph.headings[idx]
            for slot in range(min(k, order.shape[1])):
                j = order[:, slot]
                present = dist[np.arange(len(idx)), j] < self.sensing_radius
                rel = rotate_to_frame(ph.positions.take(j, axis=0) - own, heading)
                vel = rotate_to_frame(ph.velocities.take(j, axis=0), heading)
                block = np.concatenate([rel, vel, np.ones((len(idx), 1))], axis=1)
                neigh[:, 5 * slot:5 * slot + 5] = np.where(present[:, None], block, 0.0)
        return [goal, neigh]

    def _extended_sparse(self, idx: np.ndarray, k: int, neigh: np.ndarray) -> None:
        """The nearest ``k`` in range from the sensing pairs alone; exact distance ties go to
        the lower index (the all-pairs argsort leaves their order unspecified)."""
        ph = self._physics
        src, dst, dist = self._directed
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

    def _infos(self) -> dict[str, dict[str, Any]]:
        ph = self._physics
        live = ph.live
        if not live.size:
            return {}
        names = self.possible_agents
        n = len(names)
        every = live.size == n
        wrapped = wrap_angle(ph.headings)
        # One fresh block per call: every array handed out is a slice of it (or of a gather
        # from it), so no entry aliases the environment's state or another entry. Columns:
        # position 0:2, velocity 2:4, trunk velocity 4:7, joints 7:27, start 27:29, goal 29:31.
        block = np.concatenate([ph.positions, ph.velocities, self._trunk, self._joints,
                                self._starts, self._goals], axis=1)
        src, dst, _ = self._directed
        columns = [x.tolist() for x in (
            wrapped, ph.yaw_rates, self._speeds, self._dist_goal, self._goal_reached,
            self._collisions, self._targets, self._target_times)]
        heading, yaw_rate, speed = columns[:3]
        neighbours: list[dict[str, dict[str, Any]]] = [{} for _ in range(live.size)]
        if src.size:
            # The state vector of the neighbour with the walker as its partner.
            rows = block.take(dst, axis=0)
            vectors = np.concatenate([rows[:, 4:27], self._seen], axis=1)
            at = (src if every else np.searchsorted(live, src)).tolist()
            for row, k, (p, v, tv, q, s, g), x in zip(at, dst.tolist(), _row_slices(rows),
                                                      vectors, strict=True):
                neighbours[row][names[k]] = {
                    "position": p, "heading": heading[k], "velocity": v,
                    "yaw_rate": yaw_rate[k], "trunk_velocity": tv, "joints": q,
                    "start": s, "goal": g, "preferred_speed": speed[k],
                    "state_vector": x}
        if not every:
            order = live.tolist()
            columns = [[c[k] for k in order] for c in columns]
            block = block.take(live, axis=0)
        step, time = self.num_steps, self.num_steps * self.dt
        new_collisions = self._new_collisions
        infos = {}
        for (a, k, (p, v, tv, q, s, g), h, w, speed, dist_goal, reached, collisions, tgt, t_hit,
             nb) in zip(self.agents, live.tolist(), _row_slices(block), *columns, neighbours,
                        strict=True):
            infos[a] = {
                "position": p,
                "heading": h,
                "velocity": v,
                "yaw_rate": w,
                "trunk_velocity": tv,
                "joints": q,
                "start": s,
                "goal": g,
                "preferred_speed": speed,
                "distance_to_goal": dist_goal,
                "goal_reached": reached,
                "collisions": collisions,
                "new_collisions": [names[c] for c in new_collisions[k]]
                if k in new_collisions else [],
                "target": names[tgt] if tgt >= 0 else None,
                "has_target": tgt >= 0,
                "target_collision_time": t_hit,
                "step": step,
                "time": time,
                "neighbours": nb,
            }
        return infos

    def _parse_actions(self, actions) -> np.ndarray:
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict agent -> array, got {type(actions).__name__}")
        n = len(self.possible_agents)
        if actions.keys() <= self._index.keys():
            try:
                arr = np.array([actions[a] for a in self.agents], dtype=float)
            except (KeyError, TypeError, ValueError):
                arr = None
            # A finite sum means finite entries (a false alarm on overflow only takes the slow
            # path below, which finds the same), at a fraction of the cost of isfinite().all().
            if arr is not None and arr.shape == (len(self.agents), 3) and math.isfinite(
                    np.add.reduce(arr, axis=None)):
                if arr.shape[0] == n:
                    return arr
                commands = np.zeros((n, 3))
                commands[self._physics.live] = arr
                return commands
        commands = np.zeros((n, 3))
        # Something is wrong (or there is no live agent): find the first problem, one by one.
        for name in actions:
            if name not in self._index:
                raise ValueError(
                    f"action for unknown agent {name!r}; possible agents: {self.possible_agents}")
        for agent in self.agents:
            if agent not in actions:
                raise ValueError(f"missing action for live agent {agent!r}")
            try:
                arr = np.asarray(actions[agent], dtype=float)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"action for agent {agent!r} is not numeric: {exc}") from None
            if arr.shape != (3,):
                raise ValueError(f"action for agent {agent!r} has shape {arr.shape}; "
                                 "expected (3,) = (forward m/s, lateral m/s, yaw rate rad/s)")
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"action for agent {agent!r} contains NaN or infinity: "
                                 f"{arr.tolist()}")
            commands[self._index[agent]] = arr
        return commands

    def step(self, actions: dict[str, Any]):
        # Everything is checked before anything moves, so a rejected step changes nothing.
        commands = self._parse_actions(actions)
        if not self.agents:
            return {}, {}, {}, {}, {}
        ph = self._physics
        cfg = self.config
        n = len(self.possible_agents)
        # Both arrays are replaced below, never written in place, so no copies are needed.
        prev_lateral = self._trunk[:, 1]
        prev_dist = self._dist_goal
        contacts = ph.step(commands)
        self.num_steps += 1
        self._new_collisions = new_collisions = {}
        for i, j in contacts:
            new_collisions.setdefault(i, []).append(j)
            new_collisions.setdefault(j, []).append(i)
            self._collisions[i] += 1
            self._collisions[j] += 1

        self._trunk = self._trunk_velocity()
        to_goal = self._goals - ph.positions
        dist_goal = np.hypot(to_goal[:, 0], to_goal[:, 1])
        self._dist_goal = dist_goal if len(ph.live) == n else np.where(ph.alive, dist_goal,
                                                                         self._dist_goal)
        self._select_targets()
        lateral_accel = (self._trunk[:, 1] - prev_lateral) / self.dt
        self._phase, self._joints = gait_step(self._phase, self._trunk, lateral_accel,
                                              self._neck_yaw(), self.dt)

        live = ph.live
        sel = slice(None) if live.size == n else live
        dist_goal = self._dist_goal[sel]
        reached = dist_goal <= self.goal_radius
        reward = cfg["progress_reward"] * (prev_dist[sel] - dist_goal)
        # A penalty term that is all zeros is left out, as subtracting +0.0 changes no float
        # (its weight, checked in __init__, is not -0.0).
        if contacts or not self._zero_terms_vanish:
            hits = np.zeros(n, dtype=int)
            if contacts:
                hits = np.bincount(np.array(contacts).ravel(), minlength=n)
            hits = hits[sel]
            reward = reward - cfg["collision_penalty"] * hits
        else:
            hits = None
        pi, pj, dist = ph.pairs
        # min over neighbours of (distance - contact) < space iff some pair is: rounding is
        # monotonic, so the pair list answers it without the nearest-neighbour matrix.
        close = (dist - C.COLLISION_DISTANCE) < cfg["personal_space"] if pi.size else None
        if (close is not None and close.any()) or not self._zero_terms_vanish:
            crowded = np.zeros(n, dtype=bool)
            if close is not None:
                crowded[pi[close]] = True
                crowded[pj[close]] = True
            reward = reward - cfg["personal_space_penalty"] * self.dt * crowded[sel]
        reward = reward + cfg["arrival_reward"] * reached
        truncate = self.num_steps >= self.max_cycles
        done = reached | (hits > 0) if cfg["terminate_on_collision"] and hits is not None \
            else reached
        agents = self.agents
        done = done.tolist()
        if any(done):
            self._goal_reached[live[reached]] = True
        rewards = dict(zip(agents, reward.tolist(), strict=True))
        terminations = dict(zip(agents, done, strict=True))
        if truncate:
            truncations = {a: not d for a, d in zip(agents, done, strict=True)}
        else:
            truncations = dict.fromkeys(agents, False)
        observations = self._observations()
        infos = self._infos()
        if truncate or any(done):
            for a, i in zip(agents, live.tolist(), strict=True):
                if terminations[a] or truncations[a]:
                    ph.remove(i)
            self.agents = [a for a in agents if not (terminations[a] or truncations[a])]
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        ph = self._physics
        alive = ph.alive[:, None]
        block = np.concatenate([ph.positions, wrap_angle(ph.headings)[:, None], ph.velocities,
                                ph.yaw_rates[:, None], self._goals], axis=1)
        return np.where(alive, block, 0.0).astype(np.float32).reshape(-1)

    # -- rendering ----------------------------------------------------------------------
    def render(self):
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; pass render_mode=")
            return None
        from .rendering import CrowdRenderer

        if self._renderer is None:
            self._renderer = CrowdRenderer(int(self.config["render_size"]))
        ph = self._physics
        frame = self._renderer.draw(
            positions=ph.positions, headings=ph.headings, alive=ph.alive, goals=self._goals,
            targets=self._targets, half_size=self.layout.half_size, radius=ph.radius,
            goal_radius=self.goal_radius)
        if self.render_mode == "human":
            self._renderer.show(frame)
            return None
        return frame

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def parallel_env(**kwargs: Any) -> CrowdParallelEnv:
    """The native parallel environment; see :class:`CrowdParallelEnv` for the arguments."""
    return CrowdParallelEnv(**kwargs)


def raw_env(**kwargs: Any):
    """The AEC form, converted from the parallel environment by PettingZoo."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(parallel_env(**kwargs))


def env(**kwargs: Any):
    """The AEC form with PettingZoo's order-enforcing checks."""
    from pettingzoo.utils import wrappers

    aec = raw_env(**kwargs)
    return wrappers.OrderEnforcingWrapper(aec)
