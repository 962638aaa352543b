"""A Stable-Baselines3 ``VecEnv`` over :class:`~recursive_crowd_env.vector.CrowdVectorEnv`:
one entry per walker slot, so that one policy learns from every walker (parameter sharing).

>>> from stable_baselines3 import PPO
>>> from recursive_crowd_env.vector_sb3 import CrowdSB3VecEnv
>>> venv = CrowdSB3VecEnv(num_worlds=8, scenario="six_agents", observation="extended")
>>> model = PPO("MlpPolicy", venv, n_steps=64, batch_size=256, verbose=0)  # doctest: +SKIP

Needs the ``rl`` extra (``pip install -e '.[rl]'``); the rest of the package does not import
this module.

Entry ``e * n_agents + k`` is walker ``k`` of world ``e``. A walker's episode ends (``done``,
with ``info["terminal_observation"]``, ``info["TimeLimit.truncated"]`` on truncation and
``info["episode"]`` its return and length) when it reaches its goal or truncates; its slot then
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

__all__ = ["CrowdSB3VecEnv"]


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
            goal = info["goal_reached"].ravel()
            if ended.any():
                goal = np.where(ended, info["final_info"]["goal_reached"].ravel(), goal)
            for k in np.flatnonzero(dones).tolist():
                entry = infos[k]
                if not finished[k]:
                    entry["terminal_observation"] = self.blank.copy()
                else:
                    entry["terminal_observation"] = final_obs[k] if ended[k] else obs[k].copy()
                entry["TimeLimit.truncated"] = bool(truncated[k])
                if finished[k]:
                    entry["is_success"] = bool(goal[k])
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
