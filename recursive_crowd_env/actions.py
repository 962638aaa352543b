"""Checking the actions handed to ``step``."""

from __future__ import annotations

import math

import numpy as np

NUMERIC_KINDS = "fiu"
"""numpy dtype kinds an action may have: floating, signed and unsigned integers."""


def commands_from_actions(actions, agents: list[str], index: dict[str, int],
                          live: np.ndarray) -> np.ndarray:
    """The (n, 3) commands of every possible walker (zeros for finished ones) from ``actions``,
    a dict agent -> (forward m/s, lateral m/s, yaw rate rad/s) covering the live ``agents``
    (indices ``live`` among the ``index`` of possible ones).

    ``ValueError`` names the first problem: not a dict, an unknown or missing agent, a value
    that is not numeric (of a dtype other than integer or floating: strings, booleans, objects,
    complex numbers), of the wrong shape, NaN or infinite. Finite values, however large, are
    valid: the kinematics clip them to the action bounds."""
    if not isinstance(actions, dict):
        raise ValueError(f"actions must be a dict agent -> array, got {type(actions).__name__}")
    n = len(index)
    if actions.keys() <= index.keys():
        try:
            values = [actions[a] for a in agents]
            arr = np.array(values, dtype=float) if all(map(_numeric, values)) else None
        except (KeyError, TypeError, ValueError):
            arr = None
        # The largest magnitude is finite exactly when every entry is, and unlike a sum it
        # cannot overflow on large finite actions.
        if arr is not None and arr.shape == (len(agents), 3) and math.isfinite(
                np.maximum.reduce(np.abs(arr), axis=None)):
            if arr.shape[0] == n:
                return arr
            commands = np.zeros((n, 3))
            commands[live] = arr
            return commands
    commands = np.zeros((n, 3))
    # Something is wrong (or there is no live agent): find the first problem, one by one.
    for name in actions:
        if name not in index:
            raise ValueError(
                f"action for unknown agent {name!r}; possible agents: {list(index)}")
    for agent in agents:
        if agent not in actions:
            raise ValueError(f"missing action for live agent {agent!r}")
        try:
            arr = np.asarray(actions[agent])
        except (TypeError, ValueError) as exc:
            raise ValueError(f"action for agent {agent!r} is not numeric: {exc}") from None
        if arr.dtype.kind not in NUMERIC_KINDS:
            raise ValueError(f"action for agent {agent!r} is not numeric: an array of dtype "
                             f"{arr.dtype} (expected integers or floats)")
        arr = arr.astype(float)
        if arr.shape != (3,):
            raise ValueError(f"action for agent {agent!r} has shape {arr.shape}; "
                             "expected (3,) = (forward m/s, lateral m/s, yaw rate rad/s)")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"action for agent {agent!r} contains NaN or infinity: "
                             f"{arr.tolist()}")
        commands[index[agent]] = arr
    return commands


def _numeric(value) -> bool:
    """Whether an action is of a numeric dtype (``float("1")`` and ``float(True)`` would
    convert, but neither is a number)."""
    dtype = value.dtype if isinstance(value, np.ndarray) else np.asarray(value).dtype
    return dtype.kind in NUMERIC_KINDS
