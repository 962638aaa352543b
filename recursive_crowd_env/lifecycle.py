"""The order of calls an environment needs (``reset`` before anything else) and the seeds
``reset`` takes."""

from __future__ import annotations

from numbers import Integral
from typing import Any

import gymnasium


class ResetNeeded(gymnasium.error.ResetNeeded, AssertionError):
    """``step``, ``state`` or ``render`` called before the first ``reset``.

    It is both of the types the order-enforcing wrappers raise, Gymnasium's
    ``gymnasium.error.ResetNeeded`` and PettingZoo's ``AssertionError``, so that code written
    for either catches it.
    """


def require_reset(has_reset: bool, call: str) -> None:
    """Raise :class:`ResetNeeded` for ``call`` unless the environment has been reset."""
    if not has_reset:
        raise ResetNeeded(f"reset() needs to be called before {call}")


def check_seed(seed: Any) -> int | None:
    """``seed`` as ``reset`` uses it: None or an integer >= 0 (numpy's too, not bool).

    ``ValueError`` names the seed otherwise; a float such as 1.5 is not silently truncated.
    """
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, Integral) or seed < 0:
        raise ValueError(f"reset seed must be None or an integer >= 0, got {seed!r}")
    return int(seed)
