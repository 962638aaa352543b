"""``CrowdLearnerVectorEnv``: a Gymnasium ``VectorEnv`` of :class:`~.SingleRobotEnv`-style
worlds, one learner per world among walkers driven by policy objects, stepped as one batch.

>>> import numpy as np
>>> from recursive_crowd_env.vector_learner import CrowdLearnerVectorEnv
>>> class Still:
...     def reset(self, seed=None): pass
...     def act(self, observation, info): return np.zeros(3, np.float32)
>>> env = CrowdLearnerVectorEnv(8, crowd_policies=Still, scenario="six_agents")
>>> observations, infos = env.reset(seed=0)
>>> observations.shape
(8, 26)
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from .constants import OBS_DIM
from .crowd import CrowdPolicies, act_in_turn, build_crowd, check_crowd, reset_policies
from .single_robot import _robot_name
from .vector import CrowdVectorEnv

__all__ = ["CrowdLearnerVectorEnv"]


class CrowdLearnerVectorEnv(gymnasium.vector.VectorEnv):
    """``num_envs`` worlds in each of which walker ``robot`` takes the learner's actions and the
    others (the crowd) act through ``crowd_policies``, as in
    :class:`~recursive_crowd_env.SingleRobotEnv`.

    ## Spaces
    ``single_action_space`` ``Box(3)``, ``single_observation_space`` the robot's observation
    (``observation="paper"`` or ``"extended"``); the crowd sees the paper's 26 dims and its
    ``WalkerInfo``. The batched spaces have a leading ``num_envs`` axis.

    ## Episode End
    A world's episode ends when the robot reaches its goal (terminated) or at ``max_cycles``
    (truncated); the world is then reset in the same step (``AutoresetMode.SAME_STEP``):
    ``infos["final_obs"]`` (an object array, as Gymnasium's ``SyncVectorEnv`` gives it) holds
    the robot's last observation, ``infos["final_info"]["is_success"]`` whether it arrived.

    ## Arguments
    ``num_envs``, ``crowd_policies`` (a :data:`~recursive_crowd_env.crowd.CrowdPolicies`:
    one set of policy objects is built per world), ``robot`` (an agent name or index, default
    0), ``observation``, and the parallel environment's keyword arguments.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int, crowd_policies: CrowdPolicies, robot: str | int = 0,
                 observation: str = "paper", **env_kwargs: Any):
        if env_kwargs.get("action_repeat", 1) != 1:
            # SingleRobotEnv holds only the robot's action while the crowd decides every
            # physics step, and stops the repeat where the robot's episode ends: a batch can
            # do neither for one world without the others.
            raise ValueError("CrowdLearnerVectorEnv takes no action_repeat: the crowd decides "
                             "at every physics step")
        probe = CrowdVectorEnv(1, observation=observation, **env_kwargs)
        self.robot = _robot_name(robot, probe.possible_agents)
        self._robot = probe.possible_agents.index(self.robot)
        self.batch = CrowdVectorEnv(num_envs, ends_with=self._robot, walker_infos=True,
                                    observation=observation, **env_kwargs)
        self.possible_agents = self.batch.possible_agents
        self.crowd = [a for a in self.possible_agents if a != self.robot]
        self._crowd_index = [self.possible_agents.index(a) for a in self.crowd]
        check_crowd(crowd_policies, self.crowd)
        self._policies = [build_crowd(crowd_policies, self.crowd) for _ in range(num_envs)]
        self.num_envs = int(num_envs)
        self.single_observation_space = self.batch.single_observation_space
        self.single_action_space = self.batch.single_action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None
        self._rngs = [np.random.default_rng() for _ in range(self.num_envs)]
        self._obs: np.ndarray | None = None
        self._infos: dict[str, Any] = {}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Reset every world; ``seed`` (int ``s``) seeds world ``e``'s layouts and crowd with
        ``s + e``."""
        if seed is not None:
            self._rngs = [np.random.default_rng(int(seed) + e) for e in range(self.num_envs)]
        layout_seeds = [int(rng.integers(0, 2**31 - 1)) for rng in self._rngs]
        obs, infos = self.batch.reset(seed=layout_seeds)
        for e in range(self.num_envs):
            self._reset_crowd(e)
        self._obs, self._infos = obs, infos
        return obs[:, self._robot].copy(), {}

    def _reset_crowd(self, e: int) -> None:
        seeds = self._rngs[e].integers(0, 2**31 - 1, size=len(self.crowd)).tolist()
        reset_policies(self._policies[e], dict(zip(self.crowd, seeds, strict=True)))

    def step(self, actions):
        if self._obs is None:
            raise RuntimeError("step() called before reset()")
        actions = np.asarray(actions, dtype=float)
        if actions.shape != (self.num_envs, 3):
            raise ValueError(f"actions have shape {actions.shape}; expected ({self.num_envs}, 3)")
        full = np.zeros((self.num_envs, len(self.possible_agents), 3))
        full[:, self._robot] = actions
        live, walkers = self._infos["live"], self._infos["walkers"]
        paper = slice(0, OBS_DIM)
        for e in range(self.num_envs):
            agents = [a for a, k in zip(self.crowd, self._crowd_index, strict=True)
                      if live[e, k]]
            observations = {a: self._obs[e, self.possible_agents.index(a)] for a in agents}
            for agent, action in act_in_turn(self._policies[e], agents, observations,
                                             walkers[e], paper):
                full[e, self.possible_agents.index(agent)] = action
        obs, rewards, terminated, truncated, infos = self.batch.step(full)
        self._obs, self._infos = obs, infos
        r = self._robot
        out: dict[str, Any] = {}
        ended = infos.get("_final_obs")
        if ended is not None:
            final_obs = np.full(self.num_envs, None, dtype=object)
            success = np.zeros(self.num_envs, dtype=bool)
            for e in np.flatnonzero(ended).tolist():
                final_obs[e] = infos["final_obs"][e, r]
                success[e] = infos["final_info"]["goal_reached"][e, r]
                self._reset_crowd(e)
            out = {"final_obs": final_obs, "_final_obs": ended.copy(),
                   "final_info": {"is_success": success, "_is_success": ended.copy()},
                   "_final_info": ended.copy()}
        return (obs[:, r].copy(), rewards[:, r].copy(), terminated[:, r].copy(),
                truncated[:, r].copy(), out)

    def close(self, **kwargs: Any) -> None:
        batch = getattr(self, "batch", None)  # absent when __init__ raised
        if batch is not None:
            batch.close()
