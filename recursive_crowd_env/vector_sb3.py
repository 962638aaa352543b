"""A Stable-Baselines3 ``VecEnv`` over :class:`~recursive_crowd_env.vector.CrowdVectorEnv`:
one entry per walker slot, so that one policy learns from every walker (parameter sharing).

>>> from stable_baselines3 import PPO
>>> from recursive_crowd_env.vector_sb3 import CrowdSB3VecEnv
>>> venv = CrowdSB3VecEnv(num_worlds=8, scenario="six_agents", observation="extended")
>>> model = PPO("MlpPolicy", venv, n_steps=64, batch_size=256, verbose=0)  # doctest: +SKIP

Needs the ``rl`` extra (``pip install -e '.[rl]'``); the rest of the package does not import
this module.

Entry ``e * n_agents + k`` is walker ``k`` of world ``e``. A walker's episode ends (``done``,
with ``info["terminal_observation"]``, ``info["TimeLimit.truncated"]`` on truncation,
``info["episode"]`` its return and length, ``info["is_success"]`` whether it reached its goal
and ``info["collisions"]`` its contacts) when it reaches its goal or truncates; its slot then
waits, with a constant observation (:attr:`CrowdSB3VecEnv.blank`, zeros moved into the
observation bounds), zero rewards and its actions ignored, until its world has no walker left,
and reports ``done`` once more at the reset (``blank`` as its terminal observation, no
``"episode"``), so that no value is bootstrapped across the wait. ``info["alive"]`` is False
for such waiting steps; do not wrap in ``VecMonitor``, which would count the waits as
episodes.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

try:
    from stable_baselines3.common.vec_env import VecEnv
except ImportError as exc:  # pragma: no cover - the rl extra is missing
    raise ImportError("recursive_crowd_env.vector_sb3 needs Stable-Baselines3: "
                      "pip install -e '.[rl]'") from exc

from .vector import CrowdVectorEnv

__all__ = ["CrowdMixSB3VecEnv", "CrowdSB3VecEnv"]


class CrowdSB3VecEnv(VecEnv):
    """``num_worlds`` worlds of the crowd as ``num_worlds * n_agents`` SB3 environments.

    Keyword arguments go to :class:`~recursive_crowd_env.vector.CrowdVectorEnv` (the parallel
    environment's: ``scenario``, ``observation``, ``max_cycles``, reward weights, ...)."""

    def __init__(self, num_worlds: int = 1, **env_kwargs: Any):
        if "ends_with" in env_kwargs or "walker_infos" in env_kwargs:
            raise ValueError("CrowdSB3VecEnv steps whole worlds: no ends_with or walker_infos")
        self.batch = CrowdVectorEnv(num_worlds, **env_kwargs)
        self.n_agents = self.batch.n_agents
        super().__init__(num_worlds * self.n_agents, self.batch.single_observation_space,
                         self.batch.single_action_space)
        space = self.observation_space
        self.blank = np.clip(np.zeros(space.shape, np.float32), space.low, space.high)
        """The observation of a slot waiting for its world to reset."""
        self._actions: np.ndarray | None = None
        self._live = np.zeros(self.num_envs, dtype=bool)
        self._returns = np.zeros(self.num_envs)
        self._lengths = np.zeros(self.num_envs, dtype=int)
        self._t0 = time.time()

    def reset(self) -> np.ndarray:
        seeds = self._seeds[::self.n_agents]
        obs, infos = self.batch.reset(seed=None if all(s is None for s in seeds) else seeds)
        self._reset_seeds()
        self._reset_options()
        self._live = infos["live"].ravel()
        self._returns[:] = 0.0
        self._lengths[:] = 0
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs.reshape(self.num_envs, -1)

    def step_async(self, actions: np.ndarray) -> None:
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs, 3):
            raise ValueError(f"actions have shape {actions.shape}; expected "
                             f"({self.num_envs}, 3)")
        self._actions = actions.reshape(self.batch.num_envs, self.n_agents, 3)

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async()")
        obs, rewards, terminated, truncated, info = self.batch.step(self._actions)
        self._actions = None
        obs = obs.reshape(self.num_envs, -1)
        rewards, terminated, truncated = (x.ravel() for x in (rewards, terminated, truncated))
        active = info["active"].ravel()
        ended = np.repeat(info.get("_final_obs", np.zeros(self.batch.num_envs, bool)),
                          self.n_agents)
        finished = terminated | truncated
        dones = finished | (ended & ~active)
        self._returns += rewards
        self._lengths += active
        infos: list[dict[str, Any]] = [{} if a else {"alive": False} for a in active.tolist()]
        if dones.any():
            final_obs = info["final_obs"].reshape(self.num_envs, -1) if ended.any() else None
            goal, hits = info["goal_reached"].ravel(), info["collisions"].ravel()
            if ended.any():
                goal = np.where(ended, info["final_info"]["goal_reached"].ravel(), goal)
                hits = np.where(ended, info["final_info"]["collisions"].ravel(), hits)
            for k in np.flatnonzero(dones).tolist():
                entry = infos[k]
                if not finished[k]:
                    entry["terminal_observation"] = self.blank.copy()
                else:
                    entry["terminal_observation"] = final_obs[k] if ended[k] else obs[k].copy()
                entry["TimeLimit.truncated"] = bool(truncated[k])
                if finished[k]:
                    entry["is_success"] = bool(goal[k])
                    entry["collisions"] = int(hits[k])
                    entry["episode"] = {"r": float(self._returns[k]),
                                        "l": int(self._lengths[k]),
                                        "t": round(time.time() - self._t0, 6)}
                self._returns[k] = 0.0
                self._lengths[k] = 0
        self._live = info["live"].ravel()
        # A walker that left a world still running waits in a blank slot (SB3 reads the
        # observation after a done as the next episode's first).
        obs[~self._live] = self.blank
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self.batch.close()

    # -- the VecEnv plumbing: every entry shares the one batch ---------------------------------
    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self.batch, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.batch, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
        method = getattr(self.batch, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]


class CrowdMixSB3VecEnv(VecEnv):
    """Several :class:`CrowdSB3VecEnv` groups (scenarios, walker counts) as one SB3 ``VecEnv``,
    so that one shared policy learns from a mix of scenarios.

    The groups' entries follow one another in the order given; every group must have the same
    observation and action spaces (the same ``observation`` and ``n_neighbours``). Each group
    keeps its fixed walker slots and waiting slots as :class:`CrowdSB3VecEnv` describes.
    ``seed(s)`` gives the group whose first entry is ``i`` the seed ``s + i``, so that no two
    worlds of the mix share a layout seed.

    >>> venv = CrowdMixSB3VecEnv([CrowdSB3VecEnv(4, scenario="head_on", observation="extended"),
    ...                           CrowdSB3VecEnv(1, scenario="circle", observation="extended")])
    >>> venv.num_envs, venv.group_names                     # doctest: +SKIP
    (18, ['head_on:2', 'circle:10'])
    """

    def __init__(self, groups: list[CrowdSB3VecEnv]):
        if not groups:
            raise ValueError("CrowdMixSB3VecEnv needs at least one group")
        first = groups[0]
        for g in groups[1:]:
            if g.observation_space != first.observation_space \
                    or g.action_space != first.action_space:
                raise ValueError("every group needs the same observation and action spaces "
                                 f"(got {g.observation_space} and {first.observation_space})")
        self.groups = list(groups)
        sizes = [g.num_envs for g in self.groups]
        self.starts = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
        """Entry ``starts[g]`` is the first of group ``g``; ``starts[-1]`` is ``num_envs``."""
        self.group_names = [f"{g.batch.config['scenario']}:{g.n_agents}" for g in self.groups]
        self.group_of_entry = np.repeat(np.arange(len(sizes)), sizes)
        super().__init__(int(self.starts[-1]), first.observation_space, first.action_space)

    def seed(self, seed: int | None = None):
        if seed is None:
            seed = int(np.random.randint(0, np.iinfo(np.uint32).max, dtype=np.uint32))
        return [s for g, start in zip(self.groups, self.starts.tolist(), strict=False)
                for s in g.seed(seed + start)]

    def reset(self) -> np.ndarray:
        obs = np.concatenate([g.reset() for g in self.groups])
        self.reset_infos = [info for g in self.groups for info in g.reset_infos]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs, 3):
            raise ValueError(f"actions have shape {actions.shape}; expected "
                             f"({self.num_envs}, 3)")
        for g, a, b in zip(self.groups, self.starts[:-1], self.starts[1:], strict=True):
            g.step_async(actions[a:b])

    def step_wait(self):
        results = [g.step_wait() for g in self.groups]
        obs = np.concatenate([r[0] for r in results])
        rewards = np.concatenate([r[1] for r in results])
        dones = np.concatenate([r[2] for r in results])
        infos = [info for r in results for info in r[3]]
        return obs, rewards, dones, infos

    def close(self) -> None:
        for g in self.groups:
            g.close()

    def _entries(self, indices) -> list[tuple[CrowdSB3VecEnv, int]]:
        return [(self.groups[self.group_of_entry[i]], int(i - self.starts[self.group_of_entry[i]]))
                for i in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [g.get_attr(attr_name, k)[0] for g, k in self._entries(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        for g, k in self._entries(indices):
            g.set_attr(attr_name, value, k)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
        return [g.env_method(method_name, *method_args, indices=k, **method_kwargs)[0]
                for g, k in self._entries(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]
