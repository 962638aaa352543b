"""Walkers driven by policy objects: the interface the environment calls and the loop that
drives them, shared by :class:`~recursive_crowd_env.SingleRobotEnv`'s crowd and any rollout
of the parallel environment."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Mapping
from typing import Any, Protocol, runtime_checkable

import numpy as np

from .infos import WalkerInfo


@runtime_checkable
class CrowdPolicy(Protocol):
    """What drives a walker: reset once per episode, then asked for an action every step."""

    def reset(self, seed: int | None = None) -> None:
        """Start a new episode; ``seed`` fixes the policy's own randomness."""

    def act(self, observation: np.ndarray, info: WalkerInfo) -> np.ndarray:
        """The walker's command ``(forward m/s, lateral m/s, yaw rate rad/s)``."""


CrowdPolicies = Callable[[], CrowdPolicy] | Mapping[str, CrowdPolicy | Callable[[], CrowdPolicy]]
"""A zero-argument factory called once per crowd walker, or a mapping from every crowd walker's
name to its policy object or a zero-argument factory of one."""


def _is_policy(obj: Any) -> bool:
    return not isinstance(obj, type) and callable(getattr(obj, "act", None)) \
        and callable(getattr(obj, "reset", None))


def check_crowd(crowd_policies: Any, crowd: list[str]) -> None:
    """``ValueError`` unless ``crowd_policies`` is a :data:`CrowdPolicies` for the walkers
    ``crowd``; what can be told before any policy is built."""
    if isinstance(crowd_policies, str):
        raise ValueError(
            f"crowd_policies={crowd_policies!r}: the environment takes policy objects, not "
            "SPEC strings; use policies.crowd_from_spec(spec) (or gymnasium.make("
            "'policies.gym_registration:recursive_crowd/SingleRobot-v0', "
            "crowd_policies=spec), which resolves them)")
    if isinstance(crowd_policies, Mapping):
        missing = [a for a in crowd if a not in crowd_policies]
        extra = [a for a in crowd_policies if a not in crowd]
        if missing or extra:
            raise ValueError(f"crowd_policies must cover exactly the crowd {crowd}; "
                             f"missing {missing}, unexpected {extra}")
        for agent, entry in crowd_policies.items():
            if isinstance(entry, str):
                raise ValueError(f"crowd_policies[{agent!r}]={entry!r}: a policy object or a "
                                 "factory, not a SPEC string; use "
                                 "policies.crowd_from_spec(spec, agents)")
            if not (_is_policy(entry) or callable(entry)):
                raise ValueError(f"crowd_policies[{agent!r}] is neither a policy (reset() and "
                                 f"act()) nor a factory of one: {entry!r}")
        return
    if crowd_policies is not None and callable(crowd_policies):
        return
    raise ValueError("crowd_policies must be a zero-argument factory of policies or a mapping "
                     "agent -> policy or factory; got "
                     f"{type(crowd_policies).__name__}")


def build_crowd(crowd_policies: CrowdPolicies, crowd: list[str]) -> dict[str, CrowdPolicy]:
    """One policy object per walker of ``crowd``, built from a checked :data:`CrowdPolicies`."""
    check_crowd(crowd_policies, crowd)
    if isinstance(crowd_policies, Mapping):
        entries = dict(crowd_policies)
    else:
        entries = dict.fromkeys(crowd, crowd_policies)
    built = {}
    for agent in crowd:
        entry = entries[agent]
        policy = entry if _is_policy(entry) else entry()
        if not _is_policy(policy):
            raise ValueError(f"crowd policy for {agent!r} has no reset()/act() methods: "
                             f"{policy!r}")
        built[agent] = policy
    return built


def reset_policies(policies: Mapping[str, CrowdPolicy],
                   seeds: Mapping[str, int | None]) -> None:
    """Reset the policy of every agent of ``seeds`` with its seed."""
    for agent, seed in seeds.items():
        policies[agent].reset(seed)


def act_in_turn(policies: Mapping[str, CrowdPolicy], agents: Iterable[str],
                observations: Mapping[str, np.ndarray], infos: Mapping[str, WalkerInfo],
                dims: slice | None = None) -> Iterator[tuple[str, np.ndarray]]:
    """``(agent, action)`` for each of ``agents`` in turn, asking its policy with its
    observation (only ``dims`` of it, when given) and its info.

    A generator, so a caller can time each policy or stop at the first that fails."""
    for agent in agents:
        observation = observations[agent]
        if dims is not None:
            observation = observation[dims]
        yield agent, policies[agent].act(observation, infos[agent])
