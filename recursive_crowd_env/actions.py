"""Checking the actions handed to ``step``."""

from __future__ import annotations

import math

import numpy as np


def commands_from_actions(actions, agents: list[str], index: dict[str, int],
                          live: np.ndarray) -> np.ndarray:
    """The (n, 3) commands of every possible walker (zeros for finished ones) from ``actions``,
    a dict agent -> (forward m/s, lateral m/s, yaw rate rad/s) covering the live ``agents``
    (indices ``live`` among the ``index`` of possible ones).

    ``ValueError`` names the first problem: not a dict, an unknown or missing agent, a value
    that is not numeric, of the wrong shape, NaN or infinite."""
    if not isinstance(actions, dict):
        raise ValueError(f"actions must be a dict agent -> array, got {type(actions).__name__}")
    n = len(index)
    if actions.keys() <= index.keys():
        try:
            arr = np.array([actions[a] for a in agents], dtype=float)
        except (KeyError, TypeError, ValueError):
            arr = None
        # A finite sum means finite entries (a false alarm on overflow only takes the slow
        # path below, which finds the same), at a fraction of the cost of isfinite().all().
        if arr is not None and arr.shape == (len(agents), 3) and math.isfinite(
                np.add.reduce(arr, axis=None)):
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
            arr = np.asarray(actions[agent], dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"action for agent {agent!r} is not numeric: {exc}") from None
        if arr.shape != (3,):
            raise ValueError(f"action for agent {agent!r} has shape {arr.shape}; "
                             "expected (3,) = (forward m/s, lateral m/s, yaw rate rad/s)")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"action for agent {agent!r} contains NaN or infinity: "
                             f"{arr.tolist()}")
        commands[index[agent]] = arr
    return commands

