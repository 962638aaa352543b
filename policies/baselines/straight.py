"""Straight walker: heads for its goal at its preferred speed and ignores everyone else."""

from __future__ import annotations

import numpy as np

from recursive_crowd_env.infos import WalkerInfo

from ..base import BasePolicy, goal_velocity


class StraightPolicy(BasePolicy):
    """Walks straight at the goal (``policies.base.goal_velocity``), blind to other walkers.

    Takano, Jodan & Nakamura (2015) count such a walker as level 0 of the recursive hierarchy,
    so the first ``act`` after each reset publishes ``{"level": 0}`` and keeps that same dict,
    which the rollout records as a single decision.
    """

    name = "straight"

    def act(self, observation: np.ndarray, info: WalkerInfo) -> np.ndarray:
        if self.explanation is None:
            self.explanation = {"level": 0}
        return goal_velocity(info)
