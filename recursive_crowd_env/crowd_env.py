"""The PettingZoo parallel environment of the crowd, the coordinator of its parts: the
physics moves the bodies, :mod:`.perception` says who sees whom, :mod:`.observations`,
:mod:`.infos` and :mod:`.rewards` say what each walker gets back."""

from __future__ import annotations

import functools
from typing import Any

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv

from . import constants as C
from .actions import commands_from_actions
from .config import DEFAULTS, check_config
from .gait import gait_step, joint_angles
from .infos import WalkerInfo, walker_infos
from .lifecycle import ResetNeeded, check_seed, require_reset
from .noise import ObservationNoise, check_observation_noise
from .observations import extended_dims, observation_bounds, partner_dims
from .obstacle_sensing import add_obstacle_infos
from .obstacles import ObstacleMap
from .perception import nobody_seen, pair_radius, perceive, trunk_velocities
from .physics import GRID_MIN_AGENTS, CrowdPhysics
from .rewards import RewardWeights, step_rewards
from .scenarios import make_scenario
from .state_vector import wrap_angle

__all__ = ["DEFAULTS", "RENDER_EVERY", "CrowdParallelEnv", "ResetNeeded", "agent_names"]

RENDER_EVERY = 4
"""Simulation steps per rendered frame: at ``render_fps`` frames per second a rendering plays
in real time (``render_fps * RENDER_EVERY * DT == 1``)."""


def agent_names(n: int) -> list[str]:
    """The names of ``n`` walkers, in index order."""
    return [f"walker_{i}" for i in range(n)]


class CrowdParallelEnv(ParallelEnv):
    """Disc-shaped walkers crossing, passing and weaving through each other.

    ## Description
    Every walker is a pymunk disc (radius 0.25 m, 70 kg) stepped at 100 Hz (``dt`` = 0.01 s).
    It asks for a trunk velocity; its body reaches it through bounded accelerations (3 m/s^2
    planar, 10 rad/s^2 yaw) and pymunk resolves contacts. Each walker observes the 26-dim state
    vector of Takano, Jodan and Nakamura (2015) with the partner it attends to (its target):
    the walker within the sensing radius with the earliest predicted collision at constant
    velocities, else the nearest one within it (docs/method.md, section 6).

    ## Spaces
    - Action: ``Box(3)`` float32, the desired trunk velocity in the walker's own frame:

      ===== ============== ===== ============
      index name           unit  bounds
      ===== ============== ===== ============
      0     forward speed  m/s   [-0.5, 2.0]
      1     lateral speed  m/s   [-0.5, 0.5] (positive left)
      2     yaw rate       rad/s [-2, 2] (counter-clockwise positive)
      ===== ============== ===== ============

      Values outside are clipped, however large; NaN, infinity, a wrong shape or a dtype
      other than integer or floating (strings, booleans) raise ``ValueError``.
    - Observation: ``Box(26)`` float32 (``observation="paper"``) or ``Box(28 + 5 k)``
      (``observation="extended"``, ``k = n_neighbours``); values are clipped to the bounds:

      ============ ============================================ ===== ====================
      index        name                                         unit  bounds
      ============ ============================================ ===== ====================
      0            trunk forward velocity                       m/s   [-3, 3]
      1            trunk lateral velocity                       m/s   [-3, 3]
      2            trunk yaw rate                               rad/s [-6, 6]
      3-22         joints ``q``, in :data:`gait.JOINT_NAMES`    rad   :data:`gait.JOINT_LIMITS`
      23           target x                                     m     [-50, 50]
      24           target y                                     m     [-50, 50]
      25           target's heading relative to the walker's    rad   [-pi/2, 3pi/2]
      26, 27       goal x, y in the trunk frame (extended)      m     [-1000, 1000]
      28 + 5s ...  neighbour s: x, y (m), vx, vy (m/s),                [-1000, 1000],
                   present (1, or 0 for an empty slot)                 present in [0, 1]
      28 + 5k + r  range of scan ray r (extended, ``n_rays``)   m     [0, ``max_range``]
      ============ ============================================ ===== ====================

      The target dims (23-25) are in the walker's trunk frame (``partner_frame="trunk"``) or
      relative to its start-goal line (``"reference"``). With no target they hold
      :data:`state_vector.NO_PARTNER` (a walker 5 m to the left walking the same way) and
      ``infos[agent]["has_target"]`` is False. The neighbours are the ``k`` nearest walkers
      within the sensing radius, in the trunk frame, nearest first, zero-padded. Ray ``r``
      points ``2 pi r / n_rays`` rad counter-clockwise of the heading and stops at the first
      wall or obstacle (walkers do not block it); ``n_rays=0`` (default) adds no dims.
    - ``state()``: per possible agent ``[x, y, heading, vx, vy, yaw_rate, goal_x, goal_y]``
      (m, rad, m/s, rad/s), zeros once it has finished.
    - ``infos[agent]``: a :class:`~recursive_crowd_env.infos.WalkerInfo`, what the project's
      hand-written policies read; with obstacles it also holds their nearest points and the
      walker's contacts with them (docs/obstacles.md).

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
    Contacts with obstacles count apart (``infos[agent]["obstacle_contact"]``).

    ## Arguments
    ``scenario`` (one of ``scenarios.SCENARIOS``) and ``scenario_kwargs`` (its parameters),
    ``max_cycles`` (steps), ``goal_radius`` (m), ``sensing_radius`` (m),
    ``observation_noise`` (m, or (m, rad): tracking errors on what a walker perceives of the
    others, :mod:`~recursive_crowd_env.noise`), ``target_horizon`` (s), ``partner_frame``,
    ``observation``, ``n_neighbours``, the reward weights above, ``terminate_on_collision``,
    ``kinematics`` (``"holonomic"``, or ``"unicycle"``: the lateral action is ignored),
    ``n_rays``, ``max_range`` (m), ``render_mode`` and ``render_size`` (pixels); defaults in
    :data:`~recursive_crowd_env.config.DEFAULTS`. Unknown names and out-of-range values raise
    ``ValueError``; so does a ``reset`` seed other than None or an integer >= 0. ``step``,
    ``state`` and ``render`` before the first ``reset`` raise :class:`ResetNeeded`.

    ## Rendering
    ``"rgb_array"``: ``render()`` returns the current frame (walkers with their trails, names,
    goals and target links, and the simulated time). ``"human"``: a window shows a frame every
    :data:`RENDER_EVERY` steps, paced to real time (``metadata["render_fps"]``).

    ## Version History
    - v0: initial release.
    """

    metadata = {"name": "recursive_crowd_v0", "render_modes": ["human", "rgb_array"],
                "render_fps": round(1.0 / (RENDER_EVERY * C.DT)), "is_parallelizable": True}
    render_every = RENDER_EVERY

    def __init__(self, **kwargs: Any):
        cfg = check_config(kwargs)
        self.config = cfg
        self.scenario = make_scenario(cfg["scenario"], cfg["scenario_kwargs"])
        self.scenario_name = cfg["scenario"]
        self.render_mode = cfg["render_mode"]
        self.dt = C.DT
        self.goal_radius = float(cfg["goal_radius"])
        self.sensing_radius = float(cfg["sensing_radius"])
        self.max_cycles = int(cfg["max_cycles"])
        n = self.scenario.n_agents()
        self.possible_agents = agent_names(n)
        self.agents: list[str] = []
        self._has_reset = False
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self._physics = CrowdPhysics()
        self._physics.pair_radius = self._pair_radius()
        self._physics.obstacle_reach = self.sensing_radius
        self._np_random = np.random.default_rng()
        self._np_random_seed = None
        self._renderer = None
        self._trails: list[np.ndarray] = []
        self._frame_due: float | None = None
        self._rewards = RewardWeights.from_config(cfg)
        self._noise = ObservationNoise(*check_observation_noise(cfg["observation_noise"]))
        self._perceived = None  # the perceived poses of this step, with observation noise

        self._action_space = gymnasium.spaces.Box(C.ACTION_LOW, C.ACTION_HIGH, dtype=np.float32)
        self._obs_low, self._obs_high = observation_bounds(
            cfg["observation"], cfg["n_neighbours"], cfg["n_rays"], cfg["max_range"])
        self._unicycle = cfg["kinematics"] == "unicycle"
        # The bounds once per walker, sliced to the live ones: same-shape numpy loops are
        # cheaper than broadcasting ones on arrays this small.
        self._obs_low_rows = np.tile(self._obs_low.astype(float), (n, 1))
        self._obs_high_rows = np.tile(self._obs_high.astype(float), (n, 1))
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
        seed = check_seed(seed)
        if seed is not None:
            self._np_random = np.random.default_rng(seed)
            self._np_random_seed = seed
            self._noise.reset(seed)
        layout = self.scenario.layout(self._np_random)
        n = layout.n_agents
        self.layout = layout
        velocities = layout.initial_speeds[:, None] * np.stack(
            [np.cos(layout.headings), np.sin(layout.headings)], axis=1)
        self._physics.reset(layout.starts, layout.headings, velocities, layout.half_size,
                            ObstacleMap(layout.obstacles) if layout.obstacles else None)
        self._arange = np.arange(n)
        self.agents = list(self.possible_agents)
        self._has_reset = True
        self.num_steps = 0
        self._starts = layout.starts.copy()
        self._goals = layout.goals.copy()
        self._speeds = layout.preferred_speeds.copy()
        self._phase = np.zeros(n)
        self._collisions = np.zeros(n, dtype=int)
        self._obstacle_contacts = np.zeros(n, dtype=int)
        self._goal_reached = np.zeros(n, dtype=bool)
        self._new_collisions: dict[int, list[int]] = {}  # walker -> those it hit this step
        self._nobody = nobody_seen(n)
        ph = self._physics
        self._trunk = trunk_velocities(self._physics)
        self._dist_goal = np.hypot(*(self._goals - ph.positions).T)
        self._perceive()
        self._joints = joint_angles(self._phase, self._trunk, np.zeros(n), self._neck_yaw())
        self._trails = []
        if self.render_mode is not None:
            self._trails.append(ph.positions.copy())
        self._frame_due = None
        observations = self._observations()
        if self.render_mode == "human":
            self.render()
        return observations, self._infos()

    def _pair_radius(self) -> float:
        return pair_radius(self.sensing_radius, self.config["personal_space"])

    def _perceive(self) -> None:
        self._perception = perceive(self._physics, self.sensing_radius,
                                    self.config["target_horizon"], self._nobody)
        self._targets = self._perception.targets
        if self._noise.active:
            ph = self._physics
            self._perceived = self._noise.perceive(self._perception, ph.positions, ph.headings,
                                                   ph.velocities)

    def _sparse(self) -> bool:
        """Whether the extended observation is built from the sensing pairs (linear time) rather
        than the distance matrix; decided per environment, so an episode never switches."""
        method = self._physics.pair_method
        return method == "grid" or (method == "auto"
                                    and len(self.possible_agents) >= GRID_MIN_AGENTS)

    def _neck_yaw(self) -> np.ndarray:
        return self._perception.neck

    def _partner_dims(self, idx: np.ndarray | None) -> np.ndarray:
        """The partner dims of the walkers ``idx`` (None: all of them)."""
        return partner_dims(self._perception, self.config["partner_frame"], self._physics,
                            self._starts, self._goals, self._arange if idx is None else idx,
                            every=idx is None, perceived=self._perceived)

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
            cfg = self.config
            parts.extend(extended_dims(self._physics, idx, self._goals, cfg["n_neighbours"],
                                       self.sensing_radius, self._perception, self._sparse(),
                                       cfg["n_rays"], cfg["max_range"]))
        # np.maximum/np.minimum rather than np.clip: the same floats, at a fraction of the cost.
        low, high = self._obs_low_rows, self._obs_high_rows
        if idx.size < low.shape[0]:
            low, high = low[:idx.size], high[:idx.size]
        obs = np.minimum(np.maximum(np.concatenate(parts, axis=1), low), high)
        return dict(zip(self.agents, obs.astype(np.float32), strict=True))

    def _infos(self) -> dict[str, WalkerInfo]:
        infos = walker_infos(
            names=self.possible_agents, agents=self.agents, physics=self._physics,
            trunk=self._trunk, joints=self._joints, starts=self._starts, goals=self._goals,
            preferred_speeds=self._speeds, distance_to_goal=self._dist_goal,
            goal_reached=self._goal_reached, collisions=self._collisions,
            new_collisions=self._new_collisions, perception=self._perception,
            perceived=self._perceived, step=self.num_steps, time=self.num_steps * self.dt)
        if len(self._physics.obstacles):
            add_obstacle_infos(infos, self.agents, self._physics, self.sensing_radius,
                               self._obstacle_contacts)
        return infos

    def _parse_actions(self, actions) -> np.ndarray:
        commands = commands_from_actions(actions, self.agents, self._index, self._physics.live)
        if self._unicycle:
            commands[:, 1] = 0.0  # a unicycle has no lateral speed: the component is ignored
        return commands

    @property
    def obstacles(self) -> tuple:
        """The static obstacles of the current episode, each a list of vertices, m."""
        return self.layout.obstacles

    @property
    def doors(self) -> tuple:
        """The scenario's door or exit lines ``((x0, y0), (x1, y1))``, m."""
        return self.layout.doors

    def step(self, actions: dict[str, Any]):
        # Everything is checked before anything moves, so a rejected step changes nothing.
        if not self.agents:
            require_reset(self._has_reset, "step")
        commands = self._parse_actions(actions)
        if not self.agents:
            return {}, {}, {}, {}, {}
        ph = self._physics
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
        for i, _ in ph.new_obstacle_contacts:
            self._obstacle_contacts[i] += 1

        self._trunk = trunk_velocities(self._physics)
        to_goal = self._goals - ph.positions
        dist_goal = np.hypot(to_goal[:, 0], to_goal[:, 1])
        self._dist_goal = dist_goal if len(ph.live) == n else np.where(ph.alive, dist_goal,
                                                                         self._dist_goal)
        self._perceive()
        lateral_accel = (self._trunk[:, 1] - prev_lateral) / self.dt
        self._phase, self._joints = gait_step(self._phase, self._trunk, lateral_accel,
                                              self._neck_yaw(), self.dt)

        live = ph.live
        sel = slice(None) if live.size == n else live
        dist_goal = self._dist_goal[sel]
        reached = dist_goal <= self.goal_radius
        reward, hits = step_rewards(self._rewards, ph, contacts, prev_dist[sel], dist_goal,
                                    reached, sel, self.dt)
        truncate = self.num_steps >= self.max_cycles
        done = reached | (hits > 0) if self.config["terminate_on_collision"] \
            and hits is not None else reached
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
        if self.render_mode is not None:
            self._trails.append(ph.positions.copy())
        if truncate or any(done):
            for a, i in zip(agents, live.tolist(), strict=True):
                if terminations[a] or truncations[a]:
                    ph.remove(i)
            self.agents = [a for a in agents if not (terminations[a] or truncations[a])]
        if self.render_mode == "human" and self.num_steps % RENDER_EVERY == 0:
            self.render()
        return observations, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        require_reset(self._has_reset, "state")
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
        require_reset(self._has_reset, "render")
        from .rendering import CrowdRenderer, pace

        if self._renderer is None:
            self._renderer = CrowdRenderer(int(self.config["render_size"]))
        ph = self._physics
        trails = np.array(self._trails[::RENDER_EVERY] + self._trails[-1:]) if self._trails \
            else None
        frame = self._renderer.draw(
            positions=ph.positions, headings=ph.headings, alive=ph.alive, goals=self._goals,
            targets=self._targets, half_size=self.layout.half_size, radius=ph.radius,
            goal_radius=self.goal_radius, trails=trails, names=self.possible_agents,
            time=self.num_steps * self.dt, obstacles=self.layout.obstacles)
        if self.render_mode == "human":
            self._frame_due = pace(self._frame_due, RENDER_EVERY * self.dt)
            self._renderer.show(frame)
            return None
        return frame

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
