"""``CrowdVectorEnv``: many worlds of the crowd stepped as one batch, with arrays in and out.

>>> import numpy as np
>>> from recursive_crowd_env.vector import CrowdVectorEnv
>>> env = CrowdVectorEnv(num_envs=4, scenario="six_agents")
>>> observations, infos = env.reset(seed=0)
>>> observations.shape
(4, 6, 26)
>>> actions = np.tile(np.array([1.0, 0.0, 0.0], np.float32), (4, 6, 1))
>>> observations, rewards, terminations, truncations, infos = env.step(actions)

World ``e`` of ``reset(seed=s)`` is the episode of ``parallel_env(...).reset(seed=s + e)``: given
the same actions it gives the same observations, rewards, terminations and truncations, to the
bit, and its next episodes those of the parallel environment's unseeded resets.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np

from . import constants as C
from .batch_physics import BatchPhysics
from .config import DEFAULTS, check_config
from .crowd_env import agent_names
from .gait import gait_step, joint_angles
from .infos import WalkerInfo, walker_infos
from .observations import neighbours_from_pairs, neighbours_in_worlds, observation_bounds
from .perception import nobody_seen, pair_radius, perceive, trunk_velocities, world_perception
from .physics import GRID_MIN_AGENTS
from .rewards import RewardWeights, step_rewards
from .scenarios import make_scenario
from .state_vector import NO_PARTNER, partner_reference, rotate_to_frame

__all__ = ["CrowdVectorEnv"]


class CrowdVectorEnv:
    """``num_envs`` worlds of :class:`~recursive_crowd_env.crowd_env.CrowdParallelEnv`, each
    with the scenario's fixed number of walker slots, stepped together.

    ## Spaces
    ``single_observation_space`` and ``single_action_space`` are a walker's (as in the parallel
    environment); ``observation_space`` is ``(num_envs, n_agents, obs_dim)`` float32 and
    ``action_space`` ``(num_envs, n_agents, 3)``.

    ## Stepping
    ``step(actions)`` takes the commands of every slot, ``(num_envs, n_agents, 3)`` (rows of
    walkers no longer in their world are ignored; NaN or infinity in a live row raises
    ``ValueError``), and returns ``(observations, rewards, terminations, truncations, infos)``,
    the last three ``(num_envs, n_agents)``. A walker that leaves (goal reached, or truncated)
    has, from the next step on, zero observation and reward and False flags;
    ``infos["live"]`` (``(num_envs, n_agents)`` bool) says which slots hold a walker whose
    observation is real and whose action the next step applies, ``infos["active"]`` which ones
    took the step just returned.

    With ``action_repeat=r`` a step holds the actions for ``r`` physics steps of 0.01 s and
    sums the rewards, as a held action over a parallel environment does: a walker that leaves
    within them reports its last observation and flags, and a world whose last walker left
    waits empty for the rest of them.

    ## Autoreset
    A world whose episode ended on a step (no walker left; with ``ends_with=k``, as soon as
    walker ``k`` has left) is reset in the same step, as Gymnasium's ``AutoresetMode.SAME_STEP``
    does: ``observations[e]`` is then the new episode's first, ``infos["final_obs"][e]`` the
    ended episode's last (``infos["_final_obs"]`` marks such worlds) and ``infos["final_info"]``
    its ``goal_reached``, ``collisions`` per slot and ``steps``.

    ## Infos
    Per slot ``collisions`` (this episode), ``new_collisions`` (this step), ``goal_reached`` and
    ``has_target``; per world ``step``. With ``walker_infos=True``, ``infos["walkers"][e]`` is
    world ``e``'s ``{agent: WalkerInfo}`` as the parallel environment hands it out (what the
    project's hand-written policies read), at the cost of a dict per walker and neighbour.

    ## Arguments
    ``num_envs``, ``action_repeat``, ``ends_with``, ``walker_infos``, and every keyword
    argument of the parallel environment except ``render_mode`` (the batch does not render).
    """

    metadata = {"autoreset_mode": gymnasium.vector.AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int = 1, *, action_repeat: int = 1,
                 ends_with: int | None = None, walker_infos: bool = False, **kwargs: Any):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) \
                or num_envs < 1:
            raise ValueError(f"num_envs={num_envs!r} must be a positive integer")
        cfg = check_config(kwargs)
        if cfg["render_mode"] is not None:
            raise ValueError("the batched environment does not render; render a parallel_env "
                             "with the same seed instead")
        if cfg["observation_noise"] != DEFAULTS["observation_noise"]:
            raise ValueError("the batched environment perceives exactly; observation_noise "
                             "needs the parallel environment")
        self.config = cfg
        self.render_mode = None
        self.num_envs = int(num_envs)
        self.scenario = make_scenario(cfg["scenario"], cfg["scenario_kwargs"])
        self.n_agents = n = self.scenario.n_agents()
        for key, plain in (("obstacles", False), ("kinematics", "holonomic"), ("n_rays", 0)):
            value = self.scenario.has_obstacles() if key == "obstacles" else cfg[key]
            if value != plain:  # its worlds are empty squares stepped as one array
                raise ValueError(f"the batched environment has no {key}={value!r} (scenario "
                                 f"{cfg['scenario']!r}): use parallel_env for it")
        if ends_with is not None and not (isinstance(ends_with, (int, np.integer))
                                          and 0 <= ends_with < n):
            raise ValueError(f"ends_with={ends_with!r} is not a walker index 0..{n - 1}")
        self.ends_with = None if ends_with is None else int(ends_with)
        self.walker_infos = bool(walker_infos)
        if isinstance(action_repeat, bool) or not isinstance(action_repeat, (int, np.integer)) \
                or action_repeat < 1:
            raise ValueError(f"action_repeat={action_repeat!r} must be a positive integer")
        self.action_repeat = int(action_repeat)
        self.possible_agents = agent_names(n)
        self.dt = C.DT
        self.goal_radius = float(cfg["goal_radius"])
        self.sensing_radius = float(cfg["sensing_radius"])
        self.max_cycles = int(cfg["max_cycles"])
        self._rewards = RewardWeights.from_config(cfg)
        low, high = observation_bounds(cfg["observation"], cfg["n_neighbours"])
        self.single_observation_space = gymnasium.spaces.Box(low, high, dtype=np.float32)
        self.single_action_space = gymnasium.spaces.Box(C.ACTION_LOW, C.ACTION_HIGH,
                                                        dtype=np.float32)
        shape = (self.num_envs, n)
        self.observation_space = gymnasium.spaces.Box(
            np.broadcast_to(low, (*shape, low.size)), np.broadcast_to(high, (*shape, high.size)),
            dtype=np.float32)
        self.action_space = gymnasium.spaces.Box(
            np.broadcast_to(C.ACTION_LOW, (*shape, 3)), np.broadcast_to(C.ACTION_HIGH, (*shape, 3)),
            dtype=np.float32)
        self._obs_low, self._obs_high = low.astype(float), high.astype(float)
        total = self.num_envs * n
        self._physics = BatchPhysics(self.num_envs, n,
                                     pair_radius(self.sensing_radius, cfg["personal_space"]))
        self._rngs = [np.random.default_rng() for _ in range(self.num_envs)]
        self._world = np.repeat(np.arange(self.num_envs), n)
        self._starts, self._goals = np.zeros((total, 2)), np.zeros((total, 2))
        self._speeds, self._phase = np.zeros(total), np.zeros(total)
        self._trunk, self._joints = np.zeros((total, 3)), np.zeros((total, C.N_JOINTS))
        self._dist_goal = np.zeros(total)
        self._collisions = np.zeros(total, dtype=int)
        self._goal_reached = np.zeros(total, dtype=bool)
        self._steps = np.zeros(self.num_envs, dtype=int)
        self._half_sizes = np.zeros(self.num_envs)
        self._nobody = nobody_seen(total)
        self._perception = self._nobody
        self._contacts: list[tuple[int, int]] = []
        self._walker_infos: list[dict[str, WalkerInfo]] = [{} for _ in range(self.num_envs)]
        self._started = False
        # The parallel environment builds the extended observation's neighbours from the
        # distance matrix below GRID_MIN_AGENTS walkers; distance ties then fall as the
        # matrix's sort leaves them, which the batch reproduces world by world.
        self._dense_neighbours = n < GRID_MIN_AGENTS

    # -- episodes ----------------------------------------------------------------------------
    def reset(self, seed: int | list[int | None] | None = None, options: dict | None = None):
        """Start a new episode in every world; ``seed`` (an int ``s``: world ``e`` gets
        ``s + e``, or one seed per world) fixes the layouts and those of the later autoresets.

        Returns ``(observations (num_envs, n_agents, obs_dim), infos)``."""
        if seed is not None:
            seeds = [None if s is None else int(s) for s in seed] if isinstance(
                seed, (list, tuple, np.ndarray)) else [int(seed) + e for e in range(self.num_envs)]
            if len(seeds) != self.num_envs:
                raise ValueError(f"{len(seeds)} seeds for {self.num_envs} worlds")
            for e, s in enumerate(seeds):
                if s is not None:
                    self._rngs[e] = np.random.default_rng(s)
        worlds = np.arange(self.num_envs)
        for e in worlds.tolist():
            self._reset_world(e)
        rows = np.arange(self.num_envs * self.n_agents)
        obs = self._after_reset(rows)
        self._started = True
        if self.walker_infos:
            self._walker_infos = [self._world_infos(e) for e in worlds.tolist()]
        infos = self._step_infos(np.zeros(rows.size, dtype=bool), np.zeros(rows.size, int))
        return obs.reshape(self.num_envs, self.n_agents, -1), infos

    def _reset_world(self, e: int) -> None:
        layout = self.scenario.layout(self._rngs[e])
        velocities = layout.initial_speeds[:, None] * np.stack(
            [np.cos(layout.headings), np.sin(layout.headings)], axis=1)
        self._physics.reset_world(e, layout.starts, layout.headings, velocities,
                                  layout.half_size)
        rows = self._physics.world_rows(e)
        self._starts[rows], self._goals[rows] = layout.starts, layout.goals
        self._speeds[rows] = layout.preferred_speeds
        self._phase[rows] = 0.0
        self._collisions[rows] = 0
        self._goal_reached[rows] = False
        self._steps[e] = 0
        self._half_sizes[e] = layout.half_size

    def _after_reset(self, rows: np.ndarray) -> np.ndarray:
        """Trunk velocities, perception and joints of the freshly reset ``rows`` (whole
        worlds), and their observations."""
        ph = self._physics
        ph.refresh()
        trunk = trunk_velocities(self._physics)
        self._trunk[rows] = trunk[rows]
        to_goal = self._goals[rows] - ph.positions[rows]
        self._dist_goal[rows] = np.hypot(to_goal[:, 0], to_goal[:, 1])
        self._perceive()
        self._joints[rows] = joint_angles(self._phase[rows], self._trunk[rows],
                                          np.zeros(rows.size), self._perception.neck[rows])
        return self._observations(rows)

    # -- what the walkers perceive and observe -----------------------------------------------
    def _perceive(self) -> None:
        self._perception = perceive(self._physics, self.sensing_radius,
                                    self.config["target_horizon"], self._nobody)

    def _observations(self, idx: np.ndarray) -> np.ndarray:
        """(len(idx), obs_dim) float32 observations of the live rows ``idx`` (ascending)."""
        seen = self._perception
        if self.config["partner_frame"] == "trunk":
            partner = seen.target_trunk.take(idx, axis=0)
        else:
            ph = self._physics
            has = seen.has_target[idx]
            j = np.where(has, seen.targets[idx], idx)
            p = partner_reference(self._starts[idx], self._goals[idx], ph.positions[idx],
                                  ph.positions[j], ph.headings[j])
            partner = np.where(has[:, None], p, NO_PARTNER)
        parts = [self._trunk.take(idx, axis=0), self._joints.take(idx, axis=0), partner]
        if self.config["observation"] == "extended":
            parts.extend(self._extended(idx))
        obs = np.minimum(np.maximum(np.concatenate(parts, axis=1), self._obs_low),
                         self._obs_high)
        return obs.astype(np.float32)

    def _extended(self, idx: np.ndarray) -> list[np.ndarray]:
        ph = self._physics
        goal = rotate_to_frame(self._goals[idx] - ph.positions[idx], ph.headings[idx])
        k = int(self.config["n_neighbours"])
        neigh = np.zeros((len(idx), 5 * k))
        if k and self._dense_neighbours:
            neighbours_in_worlds(ph, idx, k, self.n_agents, self.sensing_radius, neigh)
        elif k:
            seen = self._perception
            inside = np.isin(seen.src, idx)
            neighbours_from_pairs(ph, idx, k, seen.src[inside], seen.dst[inside],
                                  seen.dist[inside], neigh)
        return [goal, neigh]

    # -- stepping ----------------------------------------------------------------------------
    def _commands(self, actions) -> np.ndarray:
        try:
            arr = np.asarray(actions, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"actions are not numeric: {exc}") from None
        want = (self.num_envs, self.n_agents, 3)
        if arr.shape != want:
            raise ValueError(f"actions have shape {arr.shape}; expected {want} = (num_envs, "
                             "n_agents, (forward m/s, lateral m/s, yaw rate rad/s))")
        arr = arr.reshape(-1, 3)
        live = self._physics.live
        if not np.isfinite(arr[live]).all():
            bad = live[~np.isfinite(arr[live]).all(axis=1)][0]
            raise ValueError(f"action of walker {bad % self.n_agents} in world "
                             f"{bad // self.n_agents} contains NaN or infinity: "
                             f"{arr[bad].tolist()}")
        return arr

    def step(self, actions):
        """One step of every world (``action_repeat`` physics steps, the actions held); see
        the class docstring for what comes back."""
        if not self._started:
            raise RuntimeError("step() called before reset()")
        commands = self._commands(actions)
        ph, n = self._physics, self.n_agents
        total = self.num_envs * n
        rewards, new_hits = np.zeros(total), np.zeros(total, dtype=int)
        terminations, truncations, active = (np.zeros(total, dtype=bool) for _ in range(3))
        obs = np.zeros((total, self.single_observation_space.shape[0]), dtype=np.float32)
        if self.walker_infos:
            self._walker_infos = [{} for _ in range(self.num_envs)]
        for _ in range(self.action_repeat):
            live = ph.live
            if not live.size:
                break
            active[live] = True
            self._physics_step(commands, live, rewards, terminations, truncations, obs,
                               new_hits)
        infos = self._autoreset(obs, new_hits, active)
        shape = (self.num_envs, n)
        return (obs.reshape(*shape, -1), rewards.reshape(shape), terminations.reshape(shape),
                truncations.reshape(shape), infos)

    def _physics_step(self, commands, live, rewards, terminations, truncations, obs,
                      new_hits) -> None:
        """One physics step of every world, its rewards and hits added into the step's
        arrays, its flags and the observations of the walkers ``live`` in it written there
        (as ``ActionRepeat`` over a parallel environment keeps a walker's last ones)."""
        ph, total = self._physics, self.num_envs * self.n_agents
        prev_lateral = self._trunk[:, 1]
        prev_dist = self._dist_goal
        contacts = ph.step(commands)
        self._steps += 1
        self._contacts = contacts
        if contacts:
            hits_now = np.bincount(np.array(contacts).ravel(), minlength=total)
            self._collisions += hits_now
            new_hits += hits_now
        self._trunk = trunk_velocities(self._physics)
        to_goal = self._goals - ph.positions
        dist_goal = np.hypot(to_goal[:, 0], to_goal[:, 1])
        self._dist_goal = dist_goal if live.size == total else np.where(ph.alive, dist_goal,
                                                                          self._dist_goal)
        self._perceive()
        lateral_accel = (self._trunk[:, 1] - prev_lateral) / self.dt
        self._phase, self._joints = gait_step(self._phase, self._trunk, lateral_accel,
                                              self._perception.neck, self.dt)

        sel = slice(None) if live.size == total else live
        dist_goal = self._dist_goal[sel]
        reached = dist_goal <= self.goal_radius
        reward, hits = step_rewards(self._rewards, ph, contacts, prev_dist[sel], dist_goal,
                                    reached, sel, self.dt)
        done = reached | (hits > 0) if self.config["terminate_on_collision"] \
            and hits is not None else reached
        truncated = (self._steps >= self.max_cycles)[self._world[live]] & ~done
        rewards[live] += reward
        terminations[live] = done
        truncations[live] = truncated
        obs[live] = self._observations(live)
        self._goal_reached[live[reached]] = True
        if self.walker_infos:
            for e in np.unique(self._world[live]).tolist():
                self._walker_infos[e].update(self._world_infos(e))
        ph.remove(live[done | truncated])

    def _autoreset(self, obs: np.ndarray, new_hits: np.ndarray,
                   active: np.ndarray) -> dict[str, Any]:
        n = self.n_agents
        alive = self._physics.alive.reshape(self.num_envs, n)
        ended = ~alive.any(axis=1)
        if self.ends_with is not None:
            ended |= ~alive[:, self.ends_with]
        worlds = np.flatnonzero(ended)
        final = None
        if worlds.size:
            final = (obs.reshape(self.num_envs, n, -1)[worlds].copy(),
                     self._goal_reached.reshape(-1, n)[worlds].copy(),
                     self._collisions.reshape(-1, n)[worlds].copy(), self._steps[worlds].copy())
            rows = (worlds[:, None] * n + np.arange(n)).ravel()
            self._physics.remove(rows)
            for e in worlds.tolist():
                self._reset_world(e)
            obs[rows] = self._after_reset(rows)
            if self.walker_infos:
                for e in worlds.tolist():
                    self._walker_infos[e] = self._world_infos(e)
        infos = self._step_infos(active, new_hits)
        if final is not None:
            final_obs = np.zeros((self.num_envs, n, obs.shape[1]), dtype=np.float32)
            final_obs[worlds] = final[0]
            mask = np.zeros(self.num_envs, dtype=bool)
            mask[worlds] = True
            reached, hits, steps = (np.zeros((self.num_envs, n), bool),
                                    np.zeros((self.num_envs, n), int),
                                    np.zeros(self.num_envs, int))
            reached[worlds], hits[worlds], steps[worlds] = final[1:]
            infos.update(final_obs=final_obs, _final_obs=mask, _final_info=mask.copy(),
                         final_info={"goal_reached": reached, "collisions": hits,
                                     "steps": steps})
        return infos

    def _step_infos(self, active: np.ndarray, new_hits: np.ndarray) -> dict[str, Any]:
        shape = (self.num_envs, self.n_agents)
        infos: dict[str, Any] = {
            "live": self._physics.alive.reshape(shape).copy(),
            "active": active.reshape(shape),
            "collisions": self._collisions.reshape(shape).copy(),
            "new_collisions": new_hits.reshape(shape),
            "goal_reached": self._goal_reached.reshape(shape).copy(),
            "has_target": self._perception.has_target.reshape(shape) & self._physics.alive
            .reshape(shape),
            "step": self._steps.copy(),
        }
        if self.walker_infos:
            infos["walkers"] = list(self._walker_infos)
        return infos

    # -- one world as the parallel environment describes it ------------------------------------
    def _world_infos(self, e: int) -> dict[str, WalkerInfo]:
        """World ``e``'s ``{agent: WalkerInfo}`` of its walkers live in the step just taken."""
        ph, n = self._physics, self.n_agents
        rows = ph.world_rows(e)
        base = rows.start
        local = world_perception(self._perception, rows)
        view = ph.world_view(e)
        names = self.possible_agents
        new: dict[int, list[int]] = {}
        for i, j in self._contacts:
            if base <= i < base + n:
                new.setdefault(i - base, []).append(j - base)
                new.setdefault(j - base, []).append(i - base)
        return walker_infos(
            names=names, agents=[names[k] for k in view.live.tolist()], physics=view,
            trunk=self._trunk[rows], joints=self._joints[rows], starts=self._starts[rows],
            goals=self._goals[rows], preferred_speeds=self._speeds[rows],
            distance_to_goal=self._dist_goal[rows], goal_reached=self._goal_reached[rows],
            collisions=self._collisions[rows], new_collisions=new, perception=local,
            step=int(self._steps[e]), time=int(self._steps[e]) * self.dt)

    def close(self) -> None:
        """Nothing to release; for the vector-environment interface."""
