"""The per-step reward: progress towards the goal, contacts, personal space and arrival."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import constants as C


@dataclass(frozen=True)
class RewardWeights:
    """The reward's weights (see :class:`~recursive_crowd_env.crowd_env.CrowdParallelEnv`)."""

    progress: float
    """Per metre of progress towards the goal."""
    collision: float
    """Per new contact."""
    personal_space: float
    """Per second spent with a gap under ``personal_space_gap``."""
    personal_space_gap: float
    """Gap between two discs under which the personal-space penalty applies, m."""
    arrival: float
    """On reaching the goal."""

    @classmethod
    def from_config(cls, cfg: dict[str, Any]) -> RewardWeights:
        return cls(float(cfg["progress_reward"]), float(cfg["collision_penalty"]),
                   float(cfg["personal_space_penalty"]), float(cfg["personal_space"]),
                   float(cfg["arrival_reward"]))

    @property
    def zero_terms_vanish(self) -> bool:
        """Whether a penalty term that is all zeros can be left out: subtracting +0.0 changes no
        float, subtracting -0.0 turns -0.0 into +0.0."""
        return all(math.copysign(1.0, w) > 0 for w in (self.collision, self.personal_space))


def step_rewards(weights: RewardWeights, physics, contacts: list[tuple[int, int]],
                 previous_distance: np.ndarray, distance: np.ndarray, reached: np.ndarray,
                 sel, dt: float) -> tuple[np.ndarray, np.ndarray | None]:
    """The rewards of the live walkers ``sel`` (a slice or indices into the possible ones) for
    one step of ``dt`` s, and their new contacts (None when there were none and the term was
    left out).

    ``previous_distance`` and ``distance`` are the live walkers' distances to their goals (m)
    before and after the step, ``reached`` whether they arrived, ``contacts`` the pairs that
    came into contact on the step."""
    n = physics.alive.shape[0]
    reward = weights.progress * (previous_distance - distance)
    vanish = weights.zero_terms_vanish
    if contacts or not vanish:
        hits = np.zeros(n, dtype=int)
        if contacts:
            hits = np.bincount(np.array(contacts).ravel(), minlength=n)
        hits = hits[sel]
        reward = reward - weights.collision * hits
    else:
        hits = None
    pi, pj, dist = physics.pairs
    # min over neighbours of (distance - contact) < gap iff some pair is: rounding is monotonic,
    # so the pair list answers it without the nearest-neighbour matrix.
    close = (dist - C.COLLISION_DISTANCE) < weights.personal_space_gap if pi.size else None
    if (close is not None and close.any()) or not vanish:
        crowded = np.zeros(n, dtype=bool)
        if close is not None:
            crowded[pi[close]] = True
            crowded[pj[close]] = True
        reward = reward - weights.personal_space * dt * crowded[sel]
    reward = reward + weights.arrival * reached
    return reward, hits
