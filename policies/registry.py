"""Policies by name, as the benchmark's ``--policies SPEC`` writes them.

Entries: ``straight``, ``level:K`` (K = 0..4), ``estimating`` (the paper's threshold estimator),
``estimating:bayes`` (the probabilistic one), the baselines ``social_force`` and ``orca``,
``ppo`` (the crowd policy the package ships, trained by ``benchmarks.train.ppo_crowd``),
``learned:PATH`` (a model saved by the training scripts) and ``module:callable`` for any user
policy: a factory called with no arguments that returns an object with the policy interface.
``paper:level:K`` and ``paper:estimating`` are the reference policies as the paper publishes
them (:data:`PAPER_LEVEL_OPTIONS`). Any entry takes options, ``NAME?key=value&key=value``
(:mod:`policies.spec`), passed to the policy's constructor.
"""

from __future__ import annotations

import functools
import importlib
from collections.abc import Callable
from typing import Any

from .base import Policy
from .levels import MAX_LEVEL
from .spec import OPTION_SEPARATOR, check_keys, split_entry

NAMED = ("straight", "social_force", "orca", "estimating", "estimating:bayes", "ppo")
PAPER_PREFIX = "paper:"

PAPER_LEVEL_OPTIONS: dict[str, Any] = {
    "candidates": 1,                    # the recognised primitive, no response check
    "commitment": 0.0,                  # no minimum time a response is kept
    "give_way_rule": False,
    "maneuver_deviation": None,         # a modelled partner always decides afresh
    "crossing_reconsider_time": None,
    "recognition_dims": "all",          # all 26 dims in recognition
    "variance_floor": 0.0,              # no scoring floor beyond the library's own
    "synthesis": "sample",              # Monte Carlo node durations
}
"""The options that make a reference policy the method as the paper publishes it (``paper:``
entries): every addition of this project switched off. Three parts stay as this project reads
them, where the paper's cannot be run as such: the partner frame stays ``reference``
(docs/method.md, section 2: a trunk-frame library gives no level pattern); the level-0
prediction stays ``constant_velocity``, which predicts a straight walker as well as the paper's
HMM synthesis in this simulation and costs no forward pass (``paper:level:K?predictor=hmm``
runs the paper's); and the walker's own path in target selection is its current plan
(docs/method.md, section 6), which no option switches back."""

PAPER_ESTIMATING_OPTIONS: dict[str, Any] = {
    **PAPER_LEVEL_OPTIONS, "estimator": "threshold", "remember_responses": False}


def _named(name: str) -> tuple[Callable[..., Policy], dict[str, Any], list, tuple[str, ...]] \
        | None:
    """What builds the named policy: the callable, the keyword arguments its name fixes, the
    chain of callables its options are checked against, and the keys its name already sets."""
    paper = name.startswith(PAPER_PREFIX)
    base = name[len(PAPER_PREFIX):] if paper else name
    if not paper and base == "straight":
        from .baselines import StraightPolicy
        return StraightPolicy, {}, [StraightPolicy], ()
    if not paper and base == "social_force":
        from .baselines import SocialForcePolicy
        return SocialForcePolicy, {}, [SocialForcePolicy], ()
    if not paper and base == "orca":
        from .baselines import OrcaPolicy
        return OrcaPolicy, {}, [OrcaPolicy], ()
    if not paper and base == "ppo":
        from .learned import shipped_ppo_policy
        return shipped_ppo_policy, {}, [shipped_ppo_policy], ()
    if base in ("estimating", "estimating:threshold", "estimating:bayes"):
        from .estimating import LevelEstimatingPolicy
        from .recursive import RecursiveLevelPolicy
        estimator = "bayes" if base == "estimating:bayes" else "threshold"
        if paper and estimator != "threshold":
            return None
        fixed = dict(PAPER_ESTIMATING_OPTIONS) if paper else {"estimator": estimator}
        return (LevelEstimatingPolicy, fixed, [LevelEstimatingPolicy, RecursiveLevelPolicy],
                ("level",))
    if base.startswith("level:"):
        try:
            level = int(base.split(":", 1)[1])
        except ValueError:
            raise ValueError(f"policy {name!r}: the level must be an integer 0..{MAX_LEVEL}")\
                from None
        if not 0 <= level <= MAX_LEVEL:
            raise ValueError(f"policy {name!r}: the level must be in 0..{MAX_LEVEL}")
        from .recursive import RecursiveLevelPolicy
        fixed = {"level": level, **(PAPER_LEVEL_OPTIONS if paper else {})}
        return RecursiveLevelPolicy, fixed, [RecursiveLevelPolicy], ("level",)
    if not paper and base.startswith("learned:"):
        path = base.split(":", 1)[1]
        from .learned import load_learned_policy
        return (functools.partial(load_learned_policy, path), {}, [load_learned_policy],
                ("path",))
    return None


def policy_factory(spec: str) -> Callable[[], Policy]:
    """A zero-argument factory for one SPEC entry; ``ValueError`` names an unknown entry, an
    option the policy does not take, or a value it refuses.

    The factory is resolved at once (so a typo fails before any work) but each call builds a
    new, independent policy object. An entry with options builds one policy here, so that a
    bad value fails here too.
    """
    spec = spec.strip()
    if not spec:
        raise ValueError("empty policy entry")
    name, options = split_entry(spec)
    named = _named(name)
    if named is not None:
        target, fixed, chain, reserved = named
        check_keys(spec, options, chain, reserved)
        factory = functools.partial(target, **{**fixed, **options})
    elif ":" in name and not name.startswith(PAPER_PREFIX):
        module_name, _, attr = name.partition(":")
        try:
            module = importlib.import_module(module_name)
        except ImportError as exc:
            raise ValueError(f"policy {spec!r}: cannot import module {module_name!r} "
                             f"({exc})") from None
        except SystemExit as exc:  # a script rather than a module: it must not end the caller
            raise ValueError(f"policy {spec!r}: importing module {module_name!r} called "
                             f"sys.exit({exc.code!r})") from None
        target = getattr(module, attr, None)
        if target is None or not callable(target):
            raise ValueError(f"policy {spec!r}: module {module_name!r} has no callable "
                             f"{attr!r}")
        if not options:
            return target
        check_keys(spec, options, [target])
        factory = functools.partial(target, **options)
    else:
        raise ValueError(
            f"unknown policy {spec!r}; expected one of {list(NAMED)}, level:0..{MAX_LEVEL}, "
            f"paper:level:0..{MAX_LEVEL}, paper:estimating, learned:PATH or module:callable, "
            "each optionally followed by ?key=value&key=value")
    if options:
        try:
            factory()
        except (TypeError, ValueError) as exc:
            raise ValueError(f"policy {spec!r}: {exc}") from None
    return factory


def entry_options(spec: str) -> dict[str, Any]:
    """The keyword arguments one SPEC entry builds its policy with: those its name fixes
    (``level``, a ``paper:`` entry's options) and those it gives after ``?``."""
    name, options = split_entry(spec)
    named = _named(name)
    fixed = named[1] if named is not None else {}
    return {**fixed, **options}


def make_policy(spec: str) -> Policy:
    """A new policy object for one SPEC entry."""
    spec = spec.strip()
    policy = policy_factory(spec)()
    for method in ("reset", "act"):
        if not callable(getattr(policy, method, None)):
            raise ValueError(f"policy {spec!r} has no {method}() method")
    if OPTION_SEPARATOR in spec or spec.startswith(PAPER_PREFIX):
        policy.name = spec  # records name the configuration, not only the class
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
