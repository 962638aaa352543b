"""``SingleRobotEnv``: one learner among walkers driven by policy objects, as in CrowdNav.

>>> import numpy as np
>>> from recursive_crowd_env import SingleRobotEnv
>>> class Still:
...     def reset(self, seed=None): pass
...     def act(self, observation, info): return np.zeros(3, np.float32)
>>> env = SingleRobotEnv(crowd_policies=Still, scenario="head_on", observation="extended")
>>> observation, info = env.reset(seed=0)

The crowd is given as ``crowd_policies`` (:data:`~recursive_crowd_env.crowd.CrowdPolicies`):

- a zero-argument factory returning a :class:`~recursive_crowd_env.CrowdPolicy` (an object
  with ``reset(seed)`` and ``act(observation, info)``), called once per crowd walker;
- a mapping ``{agent name: policy object or zero-argument factory}`` covering every crowd
  walker.

The project's own policies by name (the benchmark's SPEC strings) come from
``policies.crowd_from_spec(spec)``;
``gymnasium.make("policies.gym_registration:recursive_crowd/SingleRobot-v0")`` builds this
environment with the ``"estimating"`` crowd unless given ``crowd_policies`` (a SPEC string
too).
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np

from .config import DEFAULTS
from .constants import OBS_DIM
from .crowd import (
    CrowdPolicies,
    CrowdPolicy,
    act_in_turn,
    build_crowd,
    check_crowd,
    reset_policies,
)
from .crowd_env import CrowdParallelEnv, agent_names
from .scenarios import make_scenario

ENV_ID = "recursive_crowd/SingleRobot-v0"
"""The Gymnasium id ``policies.gym_registration`` registers this environment under."""


class SingleRobotEnv(gymnasium.Env):
    """A Gymnasium environment in which one walker (the robot) is the learner.

    ## Description
    The walkers of :class:`~recursive_crowd_env.crowd_env.CrowdParallelEnv`; one of them
    takes the learner's actions, the others (the crowd) are driven by ``crowd_policies``.

    ## Spaces
    The robot's action and observation spaces are those of the parallel environment:
    ``Box(3)`` trunk-velocity commands, and the paper's 26-dim observation
    (``observation="paper"``, the default) or the extended one (``"extended"``: plus the goal in
    the trunk frame and the ``n_neighbours`` nearest walkers), which a learner needs to find its
    goal. Crowd walkers always see the paper's 26 dims and their ``info``, as in the benchmark.

    ## Rewards
    The robot's reward from the parallel environment (progress, collisions, personal space,
    arrival), summed over the ``action_repeat`` steps one action is held for.

    ## Episode End
    The episode terminates when the robot reaches its goal (or collides, with
    ``terminate_on_collision``) and truncates at the parallel environment's ``max_cycles``;
    crowd walkers that finish first simply leave. ``info`` is the robot's
    :class:`~recursive_crowd_env.infos.WalkerInfo`, plus ``is_success`` (goal reached) on the
    last step.

    ## Arguments
    ``crowd_policies`` (required, see the module docstring), ``robot`` (an agent name or index,
    default ``walker_0``), ``observation``, ``action_repeat`` (physics steps of 0.01 s per
    action, default 1), ``render_mode``, and any keyword argument of
    :class:`~recursive_crowd_env.crowd_env.CrowdParallelEnv` (``scenario``, ``max_cycles``,
    reward weights, ...).

    ## Version History
    - v0: initial release.
    """

    metadata = {"render_modes": ["human", "rgb_array"],
                "render_fps": CrowdParallelEnv.metadata["render_fps"]}

    def __init__(self, crowd_policies: CrowdPolicies | None = None, robot: str | int = 0,
                 observation: str = "paper", action_repeat: int = 1,
                 render_mode: str | None = None, **env_kwargs: Any):
        if crowd_policies is None:
            raise ValueError(
                "SingleRobotEnv needs crowd_policies (a factory of policy objects or a mapping "
                "agent -> policy); for the project's reference crowd pass "
                "crowd_policies=policies.crowd_from_spec(\"estimating\"), or use "
                f"gymnasium.make(\"policies.gym_registration:{ENV_ID}\"), whose default crowd "
                "it is")
        if isinstance(action_repeat, bool) or not isinstance(action_repeat, (int, np.integer)) \
                or action_repeat < 1:
            raise ValueError(f"action_repeat={action_repeat!r} must be a positive integer")
        self.parallel_env = CrowdParallelEnv(observation=observation, render_mode=render_mode,
                                             **env_kwargs)
        agents = self.parallel_env.possible_agents
        self.robot = robot = _robot_name(robot, agents)
        self.crowd = [a for a in agents if a != robot]
        self.action_repeat = int(action_repeat)
        self.render_mode = render_mode
        self.observation_space = self.parallel_env.observation_space(robot)
        self.action_space = self.parallel_env.action_space(robot)
        check_crowd(crowd_policies, self.crowd)
        self._crowd_spec = crowd_policies
        self.crowd_policies: dict[str, CrowdPolicy] | None = None
        self._observations: dict[str, np.ndarray] = {}
        self._infos: dict[str, dict[str, Any]] = {}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if self.crowd_policies is None:
            self.crowd_policies = build_crowd(self._crowd_spec, self.crowd)
        # Everything below comes from np_random, so a seeded reset fixes the layout and the
        # crowd's randomness, and unseeded resets after it still repeat as a sequence.
        seeds = self.np_random.integers(0, 2**31 - 1, size=1 + len(self.crowd)).tolist()
        observations, infos = self.parallel_env.reset(seed=seeds[0], options=options)
        reset_policies(self.crowd_policies, dict(zip(self.crowd, seeds[1:], strict=True)))
        self._observations, self._infos = observations, infos
        return observations[self.robot], infos[self.robot]

    def step(self, action):
        env = self.parallel_env
        if not self._observations:
            raise RuntimeError("step() called before reset()")
        if self.robot not in env.agents:
            raise RuntimeError("step() called after the episode ended; call reset()")
        total = 0.0
        paper = slice(0, OBS_DIM)
        for _ in range(self.action_repeat):
            actions = {self.robot: action}
            actions.update(act_in_turn(self.crowd_policies,
                                       [a for a in env.agents if a != self.robot],
                                       self._observations, self._infos, paper))
            observations, rewards, terminations, truncations, infos = env.step(actions)
            self._observations, self._infos = observations, infos
            total += rewards[self.robot]
            terminated = bool(terminations[self.robot])
            truncated = bool(truncations[self.robot])
            if terminated or truncated:
                break
        info = infos[self.robot]
        if terminated or truncated:
            info["is_success"] = bool(info["goal_reached"])
        return observations[self.robot], float(total), terminated, truncated, info

    def render(self):
        return self.parallel_env.render()

    def close(self):
        self.parallel_env.close()


def _robot_name(robot: str | int, agents: list[str]) -> str:
    if isinstance(robot, (int, np.integer)) and not isinstance(robot, bool):
        if not 0 <= robot < len(agents):
            raise ValueError(f"robot={robot} is not an agent index 0..{len(agents) - 1}")
        robot = agents[robot]
    if robot not in agents:
        raise ValueError(f"robot={robot!r} is not one of {agents}")
    return robot


def crowd_agents(robot: str | int = 0, scenario: str = DEFAULTS["scenario"],
                 scenario_kwargs: dict | None = None) -> list[str]:
    """The crowd walkers' names of ``SingleRobotEnv(robot=robot, scenario=scenario,
    scenario_kwargs=scenario_kwargs)``, in order, without building the environment: what a
    mapping ``crowd_policies`` must cover."""
    names = agent_names(make_scenario(scenario, scenario_kwargs).n_agents())
    robot = _robot_name(robot, names)
    return [a for a in names if a != robot]
