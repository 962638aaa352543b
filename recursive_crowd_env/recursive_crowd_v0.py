"""Version 0 of the crowd environment, named as PettingZoo names its environments.

>>> from recursive_crowd_env import recursive_crowd_v0
>>> env = recursive_crowd_v0.parallel_env(scenario="head_on")
>>> observations, infos = env.reset(seed=0)

``parallel_env`` is the native form; ``raw_env`` the AEC form converted by PettingZoo and
``env`` the AEC form with PettingZoo's order-enforcing checks. All take the keyword arguments
of :class:`~recursive_crowd_env.crowd_env.CrowdParallelEnv`.
"""

from __future__ import annotations

from typing import Any

from pettingzoo.utils import wrappers
from pettingzoo.utils.conversions import parallel_to_aec

from .crowd_env import CrowdParallelEnv

__all__ = ["CrowdParallelEnv", "env", "parallel_env", "raw_env"]


def parallel_env(**kwargs: Any) -> CrowdParallelEnv:
    """The native parallel environment; see :class:`CrowdParallelEnv` for the arguments."""
    return CrowdParallelEnv(**kwargs)


def raw_env(**kwargs: Any):
    """The AEC form, converted from the parallel environment by PettingZoo."""
    return parallel_to_aec(parallel_env(**kwargs))


def env(**kwargs: Any):
    """The AEC form with PettingZoo's order-enforcing checks."""
    return wrappers.OrderEnforcingWrapper(raw_env(**kwargs))
