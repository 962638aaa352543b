"""The one interface every policy of the project implements: reference, baseline or learned.

A policy drives one walker. It sees only what the environment publishes for that walker (its
observation and its ``info`` dict, see ``docs/ARCHITECTURE.md``), never the environment's private
attributes, so the same object works on a copy of the environment in another process.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

from recursive_crowd_env.infos import WalkerInfo


@runtime_checkable
class Policy(Protocol):
    """What the rollout helper and the benchmark call.

    ``act`` is called once per environment step with the walker's 26-dim observation and its
    ``info``; it returns the desired trunk velocity ``(forward m/s, lateral m/s, yaw rate rad/s)``
    as a float32 array of shape (3,). ``explanation`` is ``None`` or a JSON-serialisable dict
    saying what the policy decided at its latest decision and why (target, level, estimated level
    of the target, recognised primitive, predicted path of the target, ...).
    """

    name: str
    explanation: dict[str, Any] | None

    def reset(self, seed: int | None = None) -> None: ...

    def act(self, observation: np.ndarray, info: WalkerInfo) -> np.ndarray: ...


class BasePolicy:
    """Convenience base class: stores a name, a seeded RNG and the latest explanation."""

    name = "policy"

    def __init__(self) -> None:
        self.explanation: dict[str, Any] | None = None
        self.rng = np.random.default_rng()

    def reset(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)
        self.explanation = None

    def act(self, observation: np.ndarray, info: WalkerInfo) -> np.ndarray:
        raise NotImplementedError


def goal_velocity(info: WalkerInfo, speed: float | None = None) -> np.ndarray:
    """Trunk-frame command that walks straight at the goal at ``speed`` (default: preferred).

    Turning is asked for as a yaw rate proportional to the bearing error (gain 2 /s), clipped by
    the environment to its yaw-rate bound; forward speed drops while the goal is behind.
    """
    position = np.asarray(info["position"], dtype=float)
    goal = np.asarray(info["goal"], dtype=float)
    heading = float(info["heading"])
    speed = float(info["preferred_speed"] if speed is None else speed)
    delta = goal - position
    bearing = np.arctan2(delta[1], delta[0]) - heading
    bearing = (bearing + np.pi) % (2 * np.pi) - np.pi
    forward = speed * max(np.cos(bearing), 0.0)
    return np.array([forward, 0.0, 2.0 * bearing], dtype=np.float32)
