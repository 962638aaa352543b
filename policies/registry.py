"""Policies by name, as the benchmark's ``--policies SPEC`` writes them.

Entries: ``straight``, ``level:K`` (K = 0..4), ``estimating`` (the paper's threshold estimator),
``estimating:bayes`` (the probabilistic one), the baselines ``social_force`` and ``orca``,
``learned:PATH`` (a model saved by the training scripts) and ``module:callable`` for any user
policy: a factory called with no arguments that returns an object with the policy interface.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable

from .base import Policy

NAMED = ("straight", "social_force", "orca", "estimating", "estimating:bayes")
MAX_LEVEL = 4


def _named_factory(spec: str) -> Callable[[], Policy] | None:
    if spec == "straight":
        from .baselines import StraightPolicy
        return StraightPolicy
    if spec == "social_force":
        from .baselines import SocialForcePolicy
        return SocialForcePolicy
    if spec == "orca":
        from .baselines import OrcaPolicy
        return OrcaPolicy
    if spec in ("estimating", "estimating:threshold"):
        from .estimating import LevelEstimatingPolicy
        return lambda: LevelEstimatingPolicy(estimator="threshold")
    if spec == "estimating:bayes":
        from .estimating import LevelEstimatingPolicy
        return lambda: LevelEstimatingPolicy(estimator="bayes")
    if spec.startswith("level:"):
        try:
            level = int(spec.split(":", 1)[1])
        except ValueError:
            raise ValueError(f"policy {spec!r}: the level must be an integer 0..{MAX_LEVEL}")\
                from None
        if not 0 <= level <= MAX_LEVEL:
            raise ValueError(f"policy {spec!r}: the level must be in 0..{MAX_LEVEL}")
        from .recursive import RecursiveLevelPolicy
        return lambda: RecursiveLevelPolicy(level=level)
    if spec.startswith("learned:"):
        path = spec.split(":", 1)[1]
        from .learned import load_learned_policy
        return lambda: load_learned_policy(path)
    return None


def policy_factory(spec: str) -> Callable[[], Policy]:
    """A zero-argument factory for one SPEC entry; ``ValueError`` names an unknown entry.

    The factory is resolved at once (so a typo fails before any work) but each call builds a
    new, independent policy object.
    """
    spec = spec.strip()
    if not spec:
        raise ValueError("empty policy entry")
    factory = _named_factory(spec)
    if factory is not None:
        return factory
    if ":" in spec:
        module_name, _, attr = spec.partition(":")
        try:
            module = importlib.import_module(module_name)
        except ImportError as exc:
            raise ValueError(f"policy {spec!r}: cannot import module {module_name!r} "
                             f"({exc})") from None
        target = getattr(module, attr, None)
        if target is None or not callable(target):
            raise ValueError(f"policy {spec!r}: module {module_name!r} has no callable "
                             f"{attr!r}")
        return target
    raise ValueError(
        f"unknown policy {spec!r}; expected one of {list(NAMED)}, level:0..{MAX_LEVEL}, "
        "learned:PATH or module:callable")


def make_policy(spec: str) -> Policy:
    """A new policy object for one SPEC entry."""
    policy = policy_factory(spec)()
    for method in ("reset", "act"):
        if not callable(getattr(policy, method, None)):
            raise ValueError(f"policy {spec!r} has no {method}() method")
    return policy


def parse_spec(spec: str, n_agents: int) -> list[str]:
    """Split a comma-separated SPEC into one entry per agent (one entry means all agents)."""
    entries = [e.strip() for e in spec.split(",")]
    if len(entries) == 1:
        entries = entries * n_agents
    if len(entries) != n_agents:
        raise ValueError(f"policy SPEC {spec!r} has {len(entries)} entries for {n_agents} "
                         "agents; give one entry per agent or one for all")
    for entry in dict.fromkeys(entries):
        policy_factory(entry)
    return entries


def crowd_from_spec(spec: str, agents: list[str] | None = None):
    """The crowd of a SPEC, as :class:`recursive_crowd_env.SingleRobotEnv` takes it.

    A one-entry SPEC (``"estimating"``, ``"orca"``, ...) gives a zero-argument factory of
    new policy objects, one per crowd walker. A SPEC of one entry per crowd walker
    (``"straight,orca"``) needs the crowd's ``agents`` (in order; ``SingleRobotEnv.crowd``) and
    gives a mapping agent -> factory. Unknown entries raise ``ValueError`` at once.
    """
    entries = [e.strip() for e in spec.split(",")]
    if agents is None:
        if len(entries) != 1:
            raise ValueError(f"policy SPEC {spec!r} has {len(entries)} entries: pass the crowd's "
                             "agents to give each its own")
        entry = entries[0]
        policy_factory(entry)
        return lambda: make_policy(entry)
    entries = parse_spec(spec, len(agents))
    return {agent: (lambda entry=entry: make_policy(entry))
            for agent, entry in zip(agents, entries, strict=True)}
