"""The environment's fast paths give exactly what the straightforward implementation gave.

- ``ReferenceEnv`` below is the environment as first written (all-pairs matrices, one pymunk
  call per body and field, per-agent infos); every step of the fast one must equal it to the
  bit: observations, rewards, terminations, truncations, infos (types, key order, values) and
  ``state()``.
- Trajectory digests pinned before the fast paths existed must still come out, on a platform
  whose numpy and pymunk give the same floats as the one they were computed on.
- The grid neighbour search equals the all-pairs one, the pair-list target selection equals
  the matrix one, the batch pymunk path equals the per-body one.
- The gait model and the velocity update, rewritten as a few whole-array expressions, equal
  their first column-by-column forms (kept below) to the bit, on hostile inputs too.
"""

import copy
import hashlib
import pickle
import struct
from collections.abc import Mapping
from typing import Any

import numpy as np
import pymunk
import pytest

import recursive_crowd_env
from recursive_crowd_env import constants as C
from recursive_crowd_env import gait as gait_mod
from recursive_crowd_env import kinematics as kinematics_mod
from recursive_crowd_env import physics as physics_mod
from recursive_crowd_env import targets as targets_mod
from recursive_crowd_env.crowd_env import CrowdParallelEnv
from recursive_crowd_env.physics import (
    COLLISION_SLOP,
    CONTACT_RELEASE_MARGIN,
    GRID_MIN_AGENTS,
    CrowdPhysics,
    close_pairs,
)
from recursive_crowd_env.state_vector import (
    NO_PARTNER,
    heading_rotation,
    partner_reference,
    partner_trunk,
    rotate_to_frame,
    rotate_to_world,
    trunk_velocity,
    wrap_angle,
)
from recursive_crowd_env.targets import select_targets, select_targets_from_pairs

# -- the reference implementation ------------------------------------------------------------

_D = np.deg2rad


def joint_angles(phase, trunk_velocity, lateral_accel, neck_yaw):
    """``gait.joint_angles`` as first written, one column at a time."""
    v = np.asarray(trunk_velocity, dtype=float).reshape(-1, 3)
    phase = np.asarray(phase, dtype=float).reshape(-1)
    speed = np.hypot(v[:, 0], v[:, 1])
    a = np.minimum(speed / gait_mod.REFERENCE_SPEED, 1.25)
    lateral = np.asarray(lateral_accel, dtype=float).reshape(-1) + v[:, 0] * v[:, 2]
    left, right = phase, phase + np.pi
    q = np.empty((phase.shape[0], gait_mod.N_JOINTS))
    q[:, 0] = np.clip(np.arctan(lateral / gait_mod.GRAVITY), -_D(15.0), _D(15.0))
    q[:, 1] = _D(3.0) * a
    q[:, 2] = -_D(4.0) * a * np.cos(left)
    q[:, 3] = _D(4.0) * a * np.cos(left)
    q[:, 4] = np.clip(np.asarray(neck_yaw, dtype=float).reshape(-1), -_D(60.0), _D(60.0))
    q[:, 5] = _D(3.0) * a
    for col, ph in ((6, left), (10, right)):
        q[:, col] = a * (_D(10.0) + _D(20.0) * np.cos(ph))
        q[:, col + 1] = _D(4.0) * a * np.sin(ph)
        q[:, col + 2] = a * _D(30.0) * (1.0 - np.cos(ph - 1.2))
        q[:, col + 3] = a * (_D(-2.5) + _D(12.5) * np.sin(ph + 0.4))
    for col, ph in ((14, right), (17, left)):
        q[:, col] = _D(15.0) * a * np.cos(ph)
        q[:, col + 1] = _D(3.0) * a
        q[:, col + 2] = _D(20.0) + a * _D(12.5) * (1.0 - np.cos(ph))
    return q


def gait_step(phase, trunk_velocity, lateral_accel, neck_yaw, dt):
    """``gait.gait_step`` as first written."""
    phase = np.asarray(phase, dtype=float)
    v = np.asarray(trunk_velocity, dtype=float).reshape(-1, 3)
    speed = np.hypot(v[:, 0], v[:, 1])
    new_phase = np.mod(phase + 2.0 * np.pi * gait_mod.stride_frequency(speed) * dt, 2.0 * np.pi)
    return new_phase, joint_angles(new_phase, v, lateral_accel, neck_yaw)


def command_to_velocity(heading, velocity, yaw_rate, command, dt=C.DT,
                        max_linear_accel=C.MAX_LINEAR_ACCEL, max_yaw_accel=C.MAX_YAW_ACCEL):
    """``kinematics.command_to_velocity`` as first written."""
    command = np.clip(np.asarray(command, dtype=float).reshape(-1, 3), C.ACTION_LOW,
                      C.ACTION_HIGH)
    heading = np.asarray(heading, dtype=float).reshape(-1)
    velocity = np.asarray(velocity, dtype=float).reshape(-1, 2)
    desired = rotate_to_world(command[:, :2], heading)
    change = desired - velocity
    norm = np.hypot(change[:, 0], change[:, 1])
    limit = max_linear_accel * dt
    scale = np.where(norm > limit, limit / np.maximum(norm, 1e-12), 1.0)
    new_velocity = velocity + change * scale[:, None]
    yaw_limit = max_yaw_accel * dt
    new_yaw = np.asarray(yaw_rate, float).reshape(-1) + np.clip(
        command[:, 2] - np.asarray(yaw_rate, float).reshape(-1), -yaw_limit, yaw_limit)
    return new_velocity, new_yaw



class ReferencePhysics:
    """``CrowdPhysics`` as first written: body-by-body pymunk access, all-pairs contacts."""

    def __init__(self, dt=C.DT, radius=C.WALKER_RADIUS, mass=C.WALKER_MASS):
        self.dt, self.radius, self.mass = dt, radius, mass

    def reset(self, positions, headings, velocities, half_size):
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
            self.space.add(wall)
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
            shape.friction = 0.0
            shape.elasticity = 0.0
            self.space.add(body, shape)
            self.bodies.append(body)
        n = len(self.bodies)
        self.alive = np.ones(n, dtype=bool)
        self.in_contact = np.zeros((n, n), dtype=bool)
        self.positions = np.empty((n, 2))
        self.velocities = np.empty((n, 2))
        self.headings = np.empty(n)
        self.yaw_rates = np.empty(n)
        for i, body in enumerate(self.bodies):
            self.positions[i] = tuple(body.position)
            self.velocities[i] = tuple(body.velocity)
            self.headings[i] = body.angle
            self.yaw_rates[i] = body.angular_velocity

    def remove(self, index):
        if self.alive[index]:
            body = self.bodies[index]
            self.space.remove(body, *body.shapes)
            self.alive[index] = False
            self.velocities[index] = 0.0
            self.yaw_rates[index] = 0.0
            self.in_contact[index, :] = False
            self.in_contact[:, index] = False

    def step(self, commands):
        live = np.flatnonzero(self.alive)
        if live.size:
            new_v, new_w = command_to_velocity(self.headings[live], self.velocities[live],
                                               self.yaw_rates[live], commands[live], self.dt)
            for i, v, w in zip(live.tolist(), new_v.tolist(), new_w.tolist(), strict=False):
                body = self.bodies[i]
                body.velocity = (v[0], v[1])
                body.angular_velocity = w
        self.space.step(self.dt)
        for i in live.tolist():
            body = self.bodies[i]
            self.positions[i] = tuple(body.position)
            self.velocities[i] = tuple(body.velocity)
            self.headings[i] = body.angle
            self.yaw_rates[i] = body.angular_velocity
        if live.size < 2:
            return []
        dist = self.distances(live)
        sub = self.in_contact[np.ix_(live, live)]
        touching = dist < C.COLLISION_DISTANCE
        released = dist > C.COLLISION_DISTANCE + CONTACT_RELEASE_MARGIN
        new = touching & ~sub
        sub = (sub | touching) & ~released
        np.fill_diagonal(sub, False)
        self.in_contact[np.ix_(live, live)] = sub
        ii, jj = np.nonzero(np.triu(new, 1))
        return [(int(live[a]), int(live[b])) for a, b in zip(ii, jj, strict=False)]

    def distances(self, index=None):
        p = self.positions if index is None else self.positions[index]
        diff = p[:, None, :] - p[None, :, :]
        dist = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
        np.fill_diagonal(dist, np.inf)
        return dist


class ReferenceEnv(CrowdParallelEnv):
    """The environment's dynamic methods as first written, on :class:`ReferencePhysics`."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._physics = ReferencePhysics()

    def reset(self, seed=None, options=None):
        if seed is not None:
            self._np_random = np.random.default_rng(seed)
            self._np_random_seed = seed
        layout = self.scenario.layout(self._np_random)
        n = layout.n_agents
        self.layout = layout
        velocities = layout.initial_speeds[:, None] * np.stack(
            [np.cos(layout.headings), np.sin(layout.headings)], axis=1)
        self._physics.reset(layout.starts, layout.headings, velocities, layout.half_size)
        self.agents = list(self.possible_agents)
        self._has_reset = True
        self.num_steps = 0
        self._starts = layout.starts.copy()
        self._goals = layout.goals.copy()
        self._speeds = layout.preferred_speeds.copy()
        self._phase = np.zeros(n)
        self._collisions = np.zeros(n, dtype=int)
        self._goal_reached = np.zeros(n, dtype=bool)
        self._new_collisions = [[] for _ in range(n)]
        ph = self._physics
        self._trunk = trunk_velocity(ph.headings, ph.velocities, ph.yaw_rates)
        self._dist_goal = np.hypot(*(self._goals - ph.positions).T)
        self._select_targets()
        self._joints = joint_angles(self._phase, self._trunk, np.zeros(n), self._neck_yaw())
        return self._observations(), self._infos()

    def _select_targets(self):
        ph = self._physics
        self._targets, self._target_times = select_targets(
            ph.positions, ph.velocities, ph.alive, self.sensing_radius, C.COLLISION_DISTANCE,
            self.config["target_horizon"])

    def _neck_yaw(self):
        ph = self._physics
        has = self._targets >= 0
        partner = ph.positions[np.where(has, self._targets, np.arange(len(has)))]
        offset = rotate_to_frame(partner - ph.positions, ph.headings)
        return np.where(has, np.arctan2(offset[:, 1], offset[:, 0]), 0.0)

    def _partner_dims(self, idx):
        ph = self._physics
        tgt = self._targets[idx]
        has = tgt >= 0
        j = np.where(has, tgt, idx)
        if self.config["partner_frame"] == "trunk":
            p = partner_trunk(ph.positions[idx], ph.headings[idx], ph.positions[j],
                              ph.headings[j])
        else:
            p = partner_reference(self._starts[idx], self._goals[idx], ph.positions[idx],
                                  ph.positions[j], ph.headings[j])
        return np.where(has[:, None], p, NO_PARTNER)

    def _observations(self):
        if not self.agents:
            return {}
        idx = np.array([self._index[a] for a in self.agents])
        parts = [self._trunk[idx], self._joints[idx], self._partner_dims(idx)]
        if self.config["observation"] == "extended":
            parts.extend(self._extended(idx))
        obs = np.clip(np.concatenate(parts, axis=1), self._obs_low, self._obs_high)
        obs = obs.astype(np.float32)
        return {a: obs[k] for k, a in enumerate(self.agents)}

    def _extended(self, idx):
        ph = self._physics
        goal = rotate_to_frame(self._goals[idx] - ph.positions[idx], ph.headings[idx])
        k = int(self.config["n_neighbours"])
        neigh = np.zeros((len(idx), 5 * k))
        if k:
            dist = ph.distances()[idx]
            dist[:, ~ph.alive] = np.inf
            order = np.argsort(dist, axis=1)[:, :k]
            for slot in range(min(k, order.shape[1])):
                j = order[:, slot]
                present = dist[np.arange(len(idx)), j] < self.sensing_radius
                rel = rotate_to_frame(ph.positions[j] - ph.positions[idx], ph.headings[idx])
                vel = rotate_to_frame(ph.velocities[j], ph.headings[idx])
                block = np.concatenate([rel, vel, np.ones((len(idx), 1))], axis=1)
                neigh[:, 5 * slot:5 * slot + 5] = np.where(present[:, None], block, 0.0)
        return [goal, neigh]

    def _infos(self):
        ph = self._physics
        live = [self._index[a] for a in self.agents]
        if not live:
            return {}
        dist = ph.distances(np.array(live))
        headings = wrap_angle(ph.headings)
        own = np.concatenate([self._trunk, self._joints], axis=1)
        infos = {}
        for k, i in enumerate(live):
            tgt = int(self._targets[i])
            neighbours = {}
            for m in np.flatnonzero(dist[k] < self.sensing_radius).tolist():
                j = live[m]
                neighbours[self.possible_agents[j]] = {
                    "position": ph.positions[j].copy(),
                    "heading": float(headings[j]),
                    "velocity": ph.velocities[j].copy(),
                    "yaw_rate": float(ph.yaw_rates[j]),
                    "trunk_velocity": self._trunk[j].copy(),
                    "joints": self._joints[j].copy(),
                    "state_vector": np.concatenate([own[j], partner_trunk(
                        ph.positions[j], ph.headings[j], ph.positions[i], ph.headings[i])]),
                }
            infos[self.possible_agents[i]] = {
                "position": ph.positions[i].copy(),
                "heading": float(headings[i]),
                "velocity": ph.velocities[i].copy(),
                "yaw_rate": float(ph.yaw_rates[i]),
                "trunk_velocity": self._trunk[i].copy(),
                "joints": self._joints[i].copy(),
                "start": self._starts[i].copy(),
                "goal": self._goals[i].copy(),
                "preferred_speed": float(self._speeds[i]),
                "distance_to_goal": float(self._dist_goal[i]),
                "goal_reached": bool(self._goal_reached[i]),
                "collisions": int(self._collisions[i]),
                "new_collisions": [self.possible_agents[j] for j in self._new_collisions[i]],
                "target": self.possible_agents[tgt] if tgt >= 0 else None,
                "has_target": tgt >= 0,
                "target_collision_time": float(self._target_times[i]),
                "step": self.num_steps,
                "time": self.num_steps * self.dt,
                "neighbours": neighbours,
            }
        return infos

    def _parse_actions(self, actions):
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict agent -> array, got {type(actions).__name__}")
        for name in actions:
            if name not in self._index:
                raise ValueError(
                    f"action for unknown agent {name!r}; possible agents: {self.possible_agents}")
        commands = np.zeros((len(self.possible_agents), 3))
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

    def step(self, actions):
        commands = self._parse_actions(actions)
        if not self.agents:
            return {}, {}, {}, {}, {}
        ph = self._physics
        cfg = self.config
        n = len(self.possible_agents)
        prev_lateral = self._trunk[:, 1].copy()
        prev_dist = self._dist_goal.copy()
        contacts = ph.step(commands)
        self.num_steps += 1
        self._new_collisions = [[] for _ in range(n)]
        for i, j in contacts:
            self._new_collisions[i].append(j)
            self._new_collisions[j].append(i)
            self._collisions[i] += 1
            self._collisions[j] += 1
        self._trunk = trunk_velocity(ph.headings, ph.velocities, ph.yaw_rates)
        self._dist_goal = np.where(ph.alive, np.hypot(*(self._goals - ph.positions).T),
                                   self._dist_goal)
        self._select_targets()
        lateral_accel = (self._trunk[:, 1] - prev_lateral) / self.dt
        self._phase, self._joints = gait_step(self._phase, self._trunk, lateral_accel,
                                              self._neck_yaw(), self.dt)
        live = np.array([self._index[a] for a in self.agents])
        gap = ph.distances(live).min(axis=1) - C.COLLISION_DISTANCE if live.size > 1 else \
            np.full(live.size, np.inf)
        reached = self._dist_goal[live] <= self.goal_radius
        reward = (cfg["progress_reward"] * (prev_dist[live] - self._dist_goal[live])
                  - cfg["collision_penalty"] * np.array([len(self._new_collisions[i])
                                                         for i in live])
                  - cfg["personal_space_penalty"] * self.dt * (gap < cfg["personal_space"])
                  + cfg["arrival_reward"] * reached)
        truncate = self.num_steps >= self.max_cycles
        collided = np.array([bool(self._new_collisions[i]) for i in live])
        rewards, terminations, truncations = {}, {}, {}
        for k, i in enumerate(live.tolist()):
            a = self.possible_agents[i]
            rewards[a] = float(reward[k])
            if reached[k]:
                self._goal_reached[i] = True
            terminations[a] = bool(reached[k] or (cfg["terminate_on_collision"] and collided[k]))
            truncations[a] = bool(truncate and not terminations[a])
        observations = self._observations()
        infos = self._infos()
        for a in list(self.agents):
            if terminations[a] or truncations[a]:
                ph.remove(self._index[a])
        self.agents = [a for a in self.agents if not (terminations[a] or truncations[a])]
        return observations, rewards, terminations, truncations, infos


# -- comparing and digesting ------------------------------------------------------------------


def assert_identical(a: Any, b: Any, where: str = "") -> None:
    """Equal to the bit, with the same types, shapes, dtypes and key order."""
    assert type(a) is type(b), f"{where}: {type(a).__name__} != {type(b).__name__}"
    if isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape, where
        assert a.tobytes() == b.tobytes(), f"{where}: {a} != {b}"
    elif isinstance(a, dict):
        assert list(a) == list(b), f"{where}: keys {list(a)} != {list(b)}"
        for k in a:
            assert_identical(a[k], b[k], f"{where}/{k}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), where
        for k, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_identical(x, y, f"{where}[{k}]")
    elif isinstance(a, float):
        assert struct.pack("<d", a) == struct.pack("<d", b), f"{where}: {a!r} != {b!r}"
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"


def goal_seeking(env, infos, rng):
    """Noisy walking to the goal: walkers meet, collide, reach their goals and leave."""
    out = {}
    for a in env.agents:
        info = infos[a]
        to_goal = info["goal"] - info["position"]
        err = np.arctan2(to_goal[1], to_goal[0]) - info["heading"]
        err = (err + np.pi) % (2 * np.pi) - np.pi
        noise = rng.normal(0, [0.4, 0.2, 0.5])
        out[a] = np.array([1.2 + noise[0], noise[1], 2.0 * err + noise[2]], np.float32)
    return out


def _feed(h, value):
    if isinstance(value, np.ndarray):
        h.update(f"a{value.dtype.str}{value.shape}".encode())
        h.update(np.ascontiguousarray(value).tobytes())
    elif isinstance(value, Mapping):
        h.update(b"{")
        for k, v in value.items():
            _feed(h, k)
            _feed(h, v)
        h.update(b"}")
    elif isinstance(value, (list, tuple)):
        h.update(f"l{len(value)}[".encode())
        for v in value:
            _feed(h, v)
        h.update(b"]")
    elif isinstance(value, float):
        h.update(b"f" + struct.pack("<d", value))
    else:
        h.update(f"{type(value).__name__}:{value!r}".encode())


# Every scenario parameter the layouts depend on is spelled out (at the values of the pin), so
# that changing a scenario's defaults leaves the pinned digests valid.
_SPEEDS = (0.9, 1.1)
CASES = {
    "six_agents": dict(scenario="six_agents", scenario_kwargs={"speed_range": _SPEEDS},
                       max_cycles=900),
    "random12_extended": dict(scenario="random",
                              scenario_kwargs={"n_agents": 12, "speed_range": _SPEEDS},
                              observation="extended", n_neighbours=3, max_cycles=700),
    "circle8_reference": dict(scenario="circle",
                              scenario_kwargs={"n_agents": 8, "speed_range": _SPEEDS},
                              partner_frame="reference", personal_space=0.6, max_cycles=800),
    "crossing_terminate": dict(scenario="crossing", scenario_kwargs={"speed_range": _SPEEDS},
                               terminate_on_collision=True, max_cycles=300),
    "random150": dict(scenario="random",
                      scenario_kwargs={"n_agents": 150, "size": 26.0, "min_travel": 1.0,
                                       "speed_range": _SPEEDS},
                      observation="extended", n_neighbours=4, max_cycles=120),
}

# Computed with the implementation ReferenceEnv reproduces, before the fast paths, on the
# platform of PLATFORM_FINGERPRINT (x86-64 AVX-512, numpy 2.4.6, pymunk 7.4.0); six_agents
# re-pinned after its lanes moved 3 m apart, the random cases after random placed its walkers
# by per-walker redraws (the scenarios' layouts, not the step code).
PINNED_DIGESTS = {
    "six_agents": "3686ebbbcd28b0869a77a60c433471cd20c89fa2527c0a6e4a7328feab270bcf",
    "random12_extended": "a48cc69c2fdb6879b7ae49b8717d9738e9b89e886a9b375589aa53551ae65204",
    "circle8_reference": "5e04b7bb87f7a92a90d19f3e9e0e94d575f53acf0fd3453191c37f0691638f98",
    "crossing_terminate": "7f12ad100bc7055838771e814d2201ac2682901dfb7bb0c212fedafc2c7ed700",
    "random150": "684761e701483d36a627176ad6adc642e4082f619e5f7676268587a0e405fe37",
}
PLATFORM_FINGERPRINT = "d5025a76b7caedaae82e04e482c656164a2c2dbb1a8d019c38faf3e47752895e"


def platform_fingerprint() -> str:
    """What the pinned digests depend on besides this project's code: numpy's libm and pymunk."""
    h = hashlib.sha256(pymunk.version.encode())
    x = np.linspace(-40.0, 40.0, 4001)
    for f in (np.sin, np.cos, np.arctan, np.sqrt):
        h.update(f(np.abs(x) if f is np.sqrt else x).tobytes())
    h.update(np.arctan2(x[::-1], x + 0.5).tobytes())
    h.update(np.mod(x, 2 * np.pi).tobytes())
    space = pymunk.Space()
    space.collision_slop = 0.002
    space.iterations = 20
    bodies = []
    for k in range(3):
        body = pymunk.Body(70.0, pymunk.moment_for_circle(70.0, 0.0, 0.25))
        body.position = (0.6 * k, 0.05 * k)
        body.velocity = (1.0 - k, 0.1 * k)
        space.add(body, pymunk.Circle(body, 0.25))
        bodies.append(body)
    for _ in range(200):
        space.step(0.01)
    h.update(struct.pack("<12d", *[c for b in bodies for c in (*b.position, *b.velocity)]))
    return h.hexdigest()


def trajectory_digest(env, seed=3):
    rng = np.random.default_rng(seed + 100)
    h = hashlib.sha256()
    obs, infos = env.reset(seed=seed)
    _feed(h, (obs, infos, env.state()))
    while env.agents:
        obs, rew, term, trunc, infos = env.step(goal_seeking(env, infos, rng))
        _feed(h, (obs, rew, term, trunc, infos, env.state(), list(env.agents)))
    return h.hexdigest()


def run_side_by_side(fast, reference, seed=3, steps=None):
    """Step both with the same actions; assert every output identical; return step count."""
    rng = np.random.default_rng(seed + 100)
    out_f, out_r = fast.reset(seed=seed), reference.reset(seed=seed)
    assert_identical(out_f, out_r, "reset")
    infos = out_f[1]
    count = 0
    while fast.agents and (steps is None or count < steps):
        actions = goal_seeking(fast, infos, rng)
        out_f, out_r = fast.step(actions), reference.step(actions)
        assert_identical(out_f, out_r, f"step {count}")
        assert_identical(fast.state(), reference.state(), f"state {count}")
        assert fast.agents == reference.agents
        infos = out_f[4]
        count += 1
    return count


# -- tests ------------------------------------------------------------------------------------


@pytest.mark.parametrize("case", sorted(CASES))
def test_every_step_equals_the_reference_implementation(case):
    fast = recursive_crowd_env.parallel_env(**CASES[case])
    reference = ReferenceEnv(**CASES[case])
    limit = 60 if case == "random150" else None
    assert run_side_by_side(fast, reference, steps=limit) >= 60


@pytest.mark.parametrize("case", sorted(CASES))
def test_pinned_digests_from_before_the_fast_paths(case):
    if platform_fingerprint() != PLATFORM_FINGERPRINT:
        pytest.skip("numpy/pymunk here round differently from the platform of the pin; "
                    "test_every_step_equals_the_reference_implementation still holds")
    if trajectory_digest(ReferenceEnv(**CASES[case])) != PINNED_DIGESTS[case]:
        pytest.skip("the simulation (gait, kinematics, scenarios, ...) changed since the pin; "
                    "re-pin with trajectory_digest(ReferenceEnv(**CASES[case]))")
    assert trajectory_digest(recursive_crowd_env.parallel_env(**CASES[case])) == \
        PINNED_DIGESTS[case]


def _layouts():
    rng = np.random.default_rng(11)
    for n in (0, 1, 2, 3, 7, 30, 120, 400):
        for spread in (2.0, 8.0, 40.0):
            yield f"uniform n={n} spread={spread}", rng.uniform(-spread, spread, (n, 2))
    # Clusters, points exactly on cell boundaries (multiples of the radius), far outliers
    # (which make the cell table too big and use binary search), coincident points.
    centres = rng.uniform(-30, 30, (6, 2))
    yield "clusters", (centres[rng.integers(0, 6, 300)] + rng.normal(0, 0.7, (300, 2)))
    yield "lattice", np.stack(np.meshgrid(np.arange(-5, 6) * 2.5, np.arange(-4, 5) * 1.25),
                              axis=-1).reshape(-1, 2)
    yield "outliers", np.concatenate([rng.uniform(-5, 5, (100, 2)),
                                      [[1e4, -1e4], [-2e4, 3e4], [1e4 + 1.0, -1e4]]])
    yield "coincident", np.repeat(rng.uniform(-3, 3, (20, 2)), 3, axis=0)


@pytest.mark.parametrize("zero", [0.0, -0.0])
def test_zero_reward_weights_of_either_sign(zero):
    # The step leaves out penalty terms that are all zeros, which only holds for weights
    # without the sign bit; -0.0 weights must take the full expression.
    kw = dict(scenario="circle", scenario_kwargs={"n_agents": 6, "radius": 2.0},
              progress_reward=zero, collision_penalty=zero, personal_space_penalty=zero,
              arrival_reward=zero, personal_space=0.6, max_cycles=300)
    assert run_side_by_side(recursive_crowd_env.parallel_env(**kw), ReferenceEnv(**kw)) >= 60


@pytest.mark.parametrize("radius", [0.5200001, 1.3, 2.5, 2.5 * (1 + 1e-9) + 1e-6, 7.0])
def test_grid_pairs_equal_all_pairs(radius):
    rng = np.random.default_rng(5)
    for name, p in _layouts():
        n = len(p)
        for index in (np.arange(n), np.flatnonzero(rng.random(n) < 0.7)):
            grid = close_pairs(p, index, radius, "grid")
            brute = close_pairs(p, index, radius, "all")
            for g, b in zip(grid, brute, strict=True):
                assert g.dtype == b.dtype and np.array_equal(g, b), name
            # ... and both are exactly what the distance matrix says.
            ph = CrowdPhysics()
            ph.positions = p
            if index.size > 1:
                dist = ph.distances(index)
                a, b = np.nonzero(np.triu(dist < radius, 1))
                assert np.array_equal(index[a], brute[0]) and np.array_equal(index[b], brute[1])
                assert dist[a, b].tobytes() == brute[2].tobytes(), name


def test_close_pairs_rejects_unknown_method():
    with pytest.raises(ValueError, match="method"):
        close_pairs(np.zeros((3, 2)), np.arange(3), 1.0, "kdtree")


def _directed(n, positions, alive, sensing):
    i, j, d = close_pairs(positions, np.flatnonzero(alive), sensing * 1.01 + 1e-6, "all")
    keep = d < sensing
    i, j, d = i[keep], j[keep], d[keep]
    src, dst = np.concatenate([i, j]), np.concatenate([j, i])
    order = np.argsort(src * n + dst)
    return src[order], dst[order], np.concatenate([d, d])[order]


def test_pair_target_selection_equals_the_matrix_one():
    rng = np.random.default_rng(9)
    for trial in range(300):
        n = int(rng.integers(1, 40))
        spread = rng.choice([1.0, 3.0, 10.0])
        positions = rng.uniform(-spread, spread, (n, 2))
        velocities = rng.normal(0, 1.0, (n, 2))
        if trial % 5 == 0:  # ties: lattice positions, velocities zero or shared
            positions = np.round(positions)
            velocities = np.where(rng.random((n, 1)) < 0.5, 0.0, np.array([[1.0, 0.0]]))
        alive = rng.random(n) < 0.85
        velocities[~alive] = 0.0
        sensing, horizon = rng.choice([2.5, 1.0, 6.0]), rng.choice([5.0, 0.5])
        expect = select_targets(positions, velocities, alive, sensing, C.COLLISION_DISTANCE,
                                horizon)
        got = select_targets_from_pairs(n, *_directed(n, positions, alive, sensing), positions,
                                        velocities, C.COLLISION_DISTANCE, horizon)
        for e, g in zip(expect, got, strict=True):
            assert e.dtype == g.dtype and e.tobytes() == g.tobytes(), trial


def test_pair_collision_times_equal_the_matrix_ones():
    rng = np.random.default_rng(4)
    positions = rng.uniform(-4, 4, (60, 2))
    velocities = rng.normal(0, 1.2, (60, 2))
    velocities[:5] = 0.0
    full = targets_mod.collision_times(positions, velocities, C.COLLISION_DISTANCE)
    i, j = np.nonzero(np.ones((60, 60), dtype=bool))
    pairs = targets_mod.pair_collision_times(positions, velocities, i, j, C.COLLISION_DISTANCE)
    assert full[i, j].tobytes() == pairs.tobytes()


@pytest.mark.parametrize("observation", ["paper", "extended"])
def test_grid_and_all_pairs_environments_agree(observation):
    kw = dict(scenario="random", scenario_kwargs={"n_agents": 40, "size": 14.0},
              observation=observation, n_neighbours=5, personal_space=0.4, max_cycles=200)
    grid = recursive_crowd_env.parallel_env(**kw)
    brute = recursive_crowd_env.parallel_env(**kw)
    grid._physics.pair_method = "grid"
    brute._physics.pair_method = "all"
    assert grid._sparse() and not brute._sparse()
    assert run_side_by_side(grid, brute, seed=1) == 200


@pytest.mark.skipif(physics_mod._batch is None, reason="pymunk without pymunk.batch")
def test_batch_and_per_body_pymunk_access_agree():
    kw = dict(scenario="six_agents", max_cycles=900)
    batch = recursive_crowd_env.parallel_env(**kw)
    single = recursive_crowd_env.parallel_env(**kw)
    single._physics.use_batch = False
    # The goal-seeking walkers leave one by one, so the batch order is rebuilt on the way.
    assert run_side_by_side(batch, single) > 500


def test_no_all_pairs_work_in_a_large_crowd(monkeypatch):
    n = max(GRID_MIN_AGENTS, 100)
    env = recursive_crowd_env.parallel_env(scenario="random", scenario_kwargs={"n_agents": n},
                                           observation="extended", max_cycles=50)
    env.reset(seed=0)

    def forbidden(*args, **kwargs):
        raise AssertionError("all-pairs computation in a large crowd")

    monkeypatch.setattr(CrowdPhysics, "distances", forbidden)
    monkeypatch.setattr(targets_mod, "collision_times", forbidden)
    monkeypatch.setattr(physics_mod, "_all_pairs", forbidden)
    rng = np.random.default_rng(0)
    for _ in range(20):
        env.step({a: rng.uniform(-0.5, 0.5, 3).astype(np.float32) for a in env.agents})


def test_infos_share_no_memory_with_each_other_or_the_environment():
    env = recursive_crowd_env.parallel_env(
        scenario="random", scenario_kwargs={"n_agents": 9, "size": 6.0, "min_travel": 1.0})
    _, infos = env.reset(seed=2)
    _, _, _, _, infos = env.step({a: np.array([1.0, 0.0, 0.2], np.float32) for a in env.agents})
    arrays = []
    for info in infos.values():
        assert type(info["neighbours"]) is dict
        arrays += [v for v in info.values() if isinstance(v, np.ndarray)]
        for entry in info["neighbours"].values():
            assert type(entry) is dict
            arrays += [v for v in entry.values() if isinstance(v, np.ndarray)]
    assert sum(len(i["neighbours"]) for i in infos.values()) > 4
    ph = env._physics
    state = [ph.positions, ph.velocities, ph.headings, ph.yaw_rates, env._trunk, env._joints,
             env._starts, env._goals, env._speeds, env._dist_goal]
    for k, a in enumerate(arrays):
        assert not any(np.shares_memory(a, s) for s in state)
        assert not any(np.shares_memory(a, b) for b in arrays[k + 1:])


def test_mutating_infos_changes_nothing():
    kw = dict(scenario="circle", scenario_kwargs={"n_agents": 6})
    a, b = recursive_crowd_env.parallel_env(**kw), recursive_crowd_env.parallel_env(**kw)
    _, ia = a.reset(seed=4)
    b.reset(seed=4)
    rng = np.random.default_rng(0)
    for _ in range(40):
        actions = goal_seeking(a, ia, rng)
        for info in ia.values():
            info["position"] += 100.0
            for entry in info["neighbours"].values():
                entry["state_vector"][:] = np.nan
                entry["velocity"] *= -1
        out_a = a.step(actions)
        out_b = b.step(actions)
        assert_identical(out_a[:4], out_b[:4])
        ia = out_a[4]


def test_pickle_and_deepcopy_mid_episode_continue_identically():
    env = recursive_crowd_env.parallel_env(scenario="six_agents", max_cycles=900)
    rng = np.random.default_rng(1)
    _, infos = env.reset(seed=5)
    for _ in range(30):
        _, _, _, _, infos = env.step(goal_seeking(env, infos, rng))
    copies = [pickle.loads(pickle.dumps(env)), copy.deepcopy(env)]
    while env.agents:
        actions = goal_seeking(env, infos, rng)
        out = env.step(actions)
        for other in copies:
            assert_identical(other.step(actions), out)
        infos = out[4]


def assert_same_floats(got, expect, where, special):
    """Bit equality; with ``special`` inputs (NaN, infinities) NaN may differ in its sign bit,
    which depends on the operand order numpy's inner loop happens to use."""
    if not special:
        assert_identical(got, expect, where)
        return
    for g, e in zip(got, expect, strict=True):
        assert g.dtype == e.dtype and g.shape == e.shape, where
        assert np.array_equal(np.isnan(g), np.isnan(e)), where
        keep = ~np.isnan(e)
        assert g[keep].tobytes() == e[keep].tobytes(), where


def _hostile(rng, n, scale):
    """Values that catch a changed product, sum or sign of zero: zeros of both signs, tiny
    and huge numbers, and (where asked) NaN and infinities."""
    x = rng.normal(0.0, scale, n)
    pick = rng.random(n)
    x[pick < 0.1] = 0.0
    x[(pick >= 0.1) & (pick < 0.2)] = -0.0
    x[(pick >= 0.2) & (pick < 0.25)] *= 1e-300
    x[(pick >= 0.25) & (pick < 0.3)] *= 1e30
    return x


@pytest.mark.parametrize("special", [False, True])
def test_gait_equals_the_column_by_column_model(special):
    rng = np.random.default_rng(21 + special)
    for trial in range(400):
        n = int(rng.integers(1, 30))
        scale = rng.choice([1e-3, 0.3, 1.5, 40.0])
        phase = np.abs(_hostile(rng, n, 5.0)) if trial % 2 else _hostile(rng, n, 50.0)
        v = np.stack([_hostile(rng, n, scale) for _ in range(3)], axis=1)
        lat, neck = _hostile(rng, n, 10 * scale), _hostile(rng, n, 2.0)
        if special:
            for arr in (phase, v.reshape(-1), lat, neck):
                arr[rng.random(arr.size) < 0.1] = rng.choice([np.nan, np.inf, -np.inf])
        with np.errstate(all="ignore"):
            expect = (*gait_step(phase, v, lat, neck, C.DT), joint_angles(phase, v, lat, neck))
            got = (*gait_mod.gait_step(phase, v, lat, neck, C.DT),
                   gait_mod.joint_angles(phase, v, lat, neck))
        assert_same_floats(got, expect, f"trial {trial}", special)


@pytest.mark.parametrize("special", [False, True])
def test_velocity_update_equals_the_first_form(special):
    rng = np.random.default_rng(31 + special)
    for trial in range(400):
        n = int(rng.integers(1, 30))
        heading = _hostile(rng, n, 20.0)
        v = np.stack([_hostile(rng, n, rng.choice([0.01, 1.0, 5.0])) for _ in range(2)], axis=1)
        w = _hostile(rng, n, 2.0)
        cmd = np.stack([_hostile(rng, n, 2.0) for _ in range(3)], axis=1)
        if trial % 4 == 0:
            cmd = cmd.astype(np.float32)
        lin = [C.MAX_LINEAR_ACCEL, 0.0, 1e-11, 5e-10, np.inf][trial % 5]
        if special:
            for arr in (heading, v.reshape(-1), w):
                arr[rng.random(arr.size) < 0.1] = rng.choice([np.nan, np.inf, -np.inf])
        with np.errstate(all="ignore"):
            expect = command_to_velocity(heading, v, w, cmd, C.DT, lin)
            got = kinematics_mod.command_to_velocity(heading, v, w, cmd, C.DT, lin)
            rotated = kinematics_mod.command_to_velocity(None, v, w, cmd, C.DT, lin,
                                                         rotation=heading_rotation(heading))
        assert_same_floats(got, expect, f"trial {trial}", special)
        assert_same_floats(rotated, expect, f"trial {trial} (rotation given)", special)
    # The scalar form integrate_commands uses.
    for _ in range(200):
        args = rng.normal(0, 3), rng.normal(0, 1, 2), rng.normal(), rng.normal(0, 2, 3)
        assert_identical(kinematics_mod.command_to_velocity(*args), command_to_velocity(*args))


def test_perf_benchmark_smoke():
    from benchmarks.perf import env as perf_env

    result = perf_env.run_perf(counts=(2, 3), growth=(2, 6), repeats=1, min_time=0.01,
                               mpe=perf_env.mpe_env(2) is not None)
    assert [r["n"] for r in result["rows"]] == [2, 3]
    assert [g["n"] for g in result["growth"]] == [2, 6]
    for row in result["rows"]:
        assert row["crowd_steps_per_s"] > 0
        assert (row["mpe_steps_per_s"] is None) == (row["ratio_vs_mpe"] is None)
    assert result["cost_100_over_6"] > 0
    assert "| agents |" in perf_env.format_report(result)
