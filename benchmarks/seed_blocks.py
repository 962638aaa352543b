"""The two seed blocks: every choice is tuned on one, every reported figure comes from the other.

A run's base seed (``--seed S``) gives episode ``i`` the environment seed
``SeedSequence(S, spawn_key=(i,))``; the tuning block is base seed :data:`TUNING_SEED` (the
default), the reporting block :data:`REPORTING_SEED`. The two blocks share no episode seed over
the first :data:`CHECKED_EPISODES` episodes (a test checks it), so a rule chosen by looking at
one block is measured on episodes it has never seen.
"""

from __future__ import annotations

TUNING_SEED = 0
REPORTING_SEED = 1000003
CHECKED_EPISODES = 10_000  # episode seeds are 32-bit: far larger blocks would meet by chance

BLOCKS = {"tuning": TUNING_SEED, "reporting": REPORTING_SEED}


def block_of(seed: int) -> str:
    """``"tuning"``, ``"reporting"`` or ``"other"`` for a run's base seed."""
    for name, base in BLOCKS.items():
        if seed == base:
            return name
    return "other"
