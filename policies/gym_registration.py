"""The Gymnasium id ``recursive_crowd/SingleRobot-v0``: one learner among the project's policies.

Importing this module registers it, so in a fresh process::

    import gymnasium
    env = gymnasium.make("policies.gym_registration:recursive_crowd/SingleRobot-v0")

(Gymnasium imports the module named before the colon) or, after
``import policies.gym_registration``, ``gymnasium.make("recursive_crowd/SingleRobot-v0")``.
Gymnasium 1.x loads no plugin entry points, so an import has to register the id; it is this
module rather than ``policies`` itself so that importing a policy stays light.
"""

from __future__ import annotations

from typing import Any

import gymnasium

from recursive_crowd_env import DEFAULTS, SingleRobotEnv
from recursive_crowd_env.single_robot import ENV_ID, crowd_agents

from .registry import crowd_from_spec

DEFAULT_CROWD = "estimating"
"""The crowd of the registered id: the paper's level-estimating reference agents."""


def make_single_robot_env(crowd_policies: Any = None, **kwargs: Any) -> SingleRobotEnv:
    """:class:`~recursive_crowd_env.SingleRobotEnv` with ``crowd_policies`` given as the
    environment takes them or as a SPEC string (default :data:`DEFAULT_CROWD`)."""
    if crowd_policies is None:
        crowd_policies = DEFAULT_CROWD
    if not isinstance(crowd_policies, str):
        return SingleRobotEnv(crowd_policies=crowd_policies, **kwargs)
    if "," not in crowd_policies:
        return SingleRobotEnv(crowd_policies=crowd_from_spec(crowd_policies), **kwargs)
    agents = crowd_agents(kwargs.get("robot", 0), kwargs.get("scenario", DEFAULTS["scenario"]),
                          kwargs.get("scenario_kwargs"))
    return SingleRobotEnv(crowd_policies=crowd_from_spec(crowd_policies, agents), **kwargs)


def register() -> None:
    """Register :data:`~recursive_crowd_env.single_robot.ENV_ID` (once)."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point=make_single_robot_env)


register()
