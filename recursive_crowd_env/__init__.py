"""recursive_crowd_env: a PettingZoo crowd of pymunk walkers with the paper's 26-dim state.

>>> from recursive_crowd_env import recursive_crowd_v0
>>> env = recursive_crowd_v0.parallel_env(scenario="head_on")
>>> observations, infos = env.reset(seed=0)

``recursive_crowd_env.parallel_env``, ``env`` and ``raw_env`` are those of the latest version.
"""

from __future__ import annotations

from . import constants, gait, kinematics, recursive_crowd_v0, state_vector
from .config import DEFAULTS
from .crowd import CrowdPolicy
from .crowd_env import CrowdParallelEnv, ResetNeeded
from .infos import NeighbourInfo, WalkerInfo
from .observations import extended_observation
from .recursive_crowd_v0 import env, parallel_env, raw_env
from .scenarios import SCENARIOS, make_scenario
from .single_robot import SingleRobotEnv

__version__ = "0.1.0"

__all__ = [
    "DEFAULTS", "SCENARIOS", "CrowdParallelEnv", "CrowdPolicy", "NeighbourInfo", "ResetNeeded",
    "SingleRobotEnv", "WalkerInfo", "constants", "env", "extended_observation", "gait",
    "kinematics", "make_scenario", "parallel_env", "raw_env", "recursive_crowd_v0",
    "state_vector",
]
