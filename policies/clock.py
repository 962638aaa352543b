"""A walker's own time: when it decides and how long it takes to act on what it has seen.

With one global clock every walker decides at the same steps and, sensing being symmetric, two
walkers that come in sight of each other decide about each other at the same moment, on the
same evidence. A walker with its own clock draws a decision phase and a reaction time from its
episode seed.
"""

from __future__ import annotations

import numpy as np

from recursive_crowd_env.constants import DT

CLOCKS = ("global", "own")

CLOCK_STREAM = 104729
"""Spawn key, under a policy's episode seed, of the generator of its own clock (a stream of
its own, so that drawing the clock changes no other random number)."""

REACTION_TIME_RANGE = (0.1, 0.5)
"""s: the default range of reaction times of ``clock="own"``, of the order of human visual
reaction times."""


class WalkerClock:
    """Decision phase and reaction time of one walker.

    Args:
        clock: ``"global"`` (phase 0, no reaction time) or ``"own"`` (drawn at each reset).
        decision_period: steps between decisions.
        reaction_time_range: ``(low, high)`` s of ``"own"``'s uniform reaction time.
    """

    def __init__(self, clock: str, decision_period: int,
                 reaction_time_range: tuple[float, float] = REACTION_TIME_RANGE):
        if clock not in CLOCKS:
            raise ValueError(f"clock must be one of {CLOCKS}, got {clock!r}")
        low, high = (float(v) for v in reaction_time_range)
        if not 0 <= low <= high < np.inf:
            raise ValueError(f"reaction times must satisfy 0 <= reaction_time_min <= "
                             f"reaction_time_max < inf, got {low!r}, {high!r}")
        self.clock = clock
        self.decision_period = int(decision_period)
        self.reaction_time_range = (low, high)
        self.reset(None)

    def reset(self, seed: int | None) -> None:
        """Draw the episode's phase and reaction time (``"own"``) from ``seed``."""
        self.phase, self.reaction_steps = 0, 0
        if self.clock == "own":
            rng = np.random.default_rng(None if seed is None else np.random.SeedSequence(
                seed, spawn_key=(CLOCK_STREAM,)))
            self.phase = int(rng.integers(self.decision_period))
            self.reaction_steps = int(round(rng.uniform(*self.reaction_time_range) / DT))

    def decides(self, step: int) -> bool:
        """Whether the walker decides at ``step``."""
        return step % self.decision_period == self.phase
