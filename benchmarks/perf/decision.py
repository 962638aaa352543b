"""The ``decision`` section: the decisions of level-2 agents in ``six_agents`` that ran the
recursion, timed inside ``decide``; a sample of them recomputed with :class:`HmmlearnScoring`
on the same state, timed the same way, and checked to give the same plan."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ..provenance import load_average
from .hmmlearn_scoring import HmmlearnScoring, scoring_with
from .timing import median_ms, p95_ms, window

_STATE = ("target", "anchors", "committed_until", "plan", "plan_step", "explanation",
          "acting_level")


def _snapshot(policy) -> dict[str, Any]:
    snap = {k: getattr(policy, k) for k in _STATE}
    snap["anchors"] = dict(snap["anchors"])
    snap["recognitions"] = policy.reasoner.recognitions if policy.reasoner else 0
    snap["rng"] = policy.rng.bit_generator.state
    return snap


def _restore(policy, snap: dict[str, Any]) -> None:
    for k in _STATE:
        setattr(policy, k, snap[k])
    policy.anchors = dict(snap["anchors"])
    if policy.reasoner:
        policy.reasoner.recognitions = snap["recognitions"]
    policy.rng.bit_generator.state = snap["rng"]


class DecisionProbe:
    """Wraps ``policy.decide``: times every call, keeps the times of those that ran the
    recursion (``responded``), and recomputes up to ``compare`` of them with ``scoring`` on the
    same state, timed the same way, recording whether the plan and primitives agree. The
    episode goes on with the fast result."""

    def __init__(self, policy, scoring: HmmlearnScoring | None = None, compare: int = 0,
                 log: dict[str, list] | None = None):
        self.policy = policy
        self.scoring = scoring
        self.compare = compare
        self.log = log if log is not None else {"responded": [], "all": [], "hmmlearn": [],
                                                 "paired_fast": [], "agree": []}
        self._decide = policy.decide
        policy.decide = self
        if getattr(policy, "level", None) == 0:  # level 0 never decides: time its act()
            self.log.setdefault("level0_acts", [])
            self._act = policy.act
            policy.act = self._timed_act

    def _timed_act(self, observation, info):
        if int(info["step"]) % self.policy.decision_period:
            return self._act(observation, info)
        t0 = time.perf_counter()
        out = self._act(observation, info)
        self.log["level0_acts"].append(time.perf_counter() - t0)
        return out

    def __call__(self, info, step):
        policy = self.policy
        comparing = self.scoring is not None and len(self.log["hmmlearn"]) < self.compare
        before = _snapshot(policy) if comparing else None
        n0 = policy.reasoner.recognitions if policy.reasoner else 0
        t0 = time.perf_counter()
        self._decide(info, step)
        elapsed = time.perf_counter() - t0
        self.log["all"].append(elapsed)
        responded = bool(policy.reasoner and policy.reasoner.recognitions > n0)
        if not responded:
            return
        self.log["responded"].append(elapsed)
        # 2 for a level-2 decision that models its partner deciding, 1 where the partner is
        # seen in the middle of a maneuver and modelled as keeping it
        self.log.setdefault("recognitions", []).append(policy.reasoner.recognitions - n0)
        if before is None:
            return
        fast = _snapshot(policy)
        _restore(policy, before)
        with scoring_with(policy, self.scoring):
            t0 = time.perf_counter()
            self._decide(info, step)
            slow_elapsed = time.perf_counter() - t0
        slow = _snapshot(policy)
        _restore(policy, fast)
        self.log["hmmlearn"].append(slow_elapsed)
        self.log["paired_fast"].append(elapsed)
        self.log["agree"].append(_same_decision(fast, slow))


def _same_decision(a: dict[str, Any], b: dict[str, Any]) -> bool:
    ea, eb = a["explanation"] or {}, b["explanation"] or {}
    keys = ("level", "target", "primitive", "predicted_primitive")
    if any(ea.get(k) != eb.get(k) for k in keys):
        return False
    if (a["plan"] is None) != (b["plan"] is None):
        return False
    return a["plan"] is None or bool(np.allclose(a["plan"], b["plan"], rtol=1e-9, atol=1e-12))


def run_decisions(make_policies: Callable[[list[str]], dict[str, Any]], scenario: str,
                  seeds: Sequence[int], max_steps: int, scoring=None, compare: int = 0,
                  scenario_kwargs: dict | None = None) -> dict[str, list]:
    """Play episodes with every policy's ``decide`` wrapped by a :class:`DecisionProbe`."""
    import recursive_crowd_env
    from policies.rollout import run_episode

    log: dict[str, list] = {"responded": [], "all": [], "hmmlearn": [], "paired_fast": [],
                            "agree": [], "level0_acts": []}
    for seed in seeds:
        env = recursive_crowd_env.parallel_env(scenario=scenario,
                                               scenario_kwargs=scenario_kwargs,
                                               max_cycles=max_steps)
        policies = make_policies(list(env.possible_agents))
        probes = [DecisionProbe(p, scoring, compare, log) for p in policies.values()]
        run_episode(env, policies, seed=seed, max_steps=max_steps, record_decisions=False)
        del probes
        env.close()
    return log


def warm_kernels(library=None) -> float:
    """Run every kernel once on the floored library the reasoners score with (or ``library``),
    so that a JIT backend has compiled (or loaded from its cache) what the decisions call;
    returns the seconds it took."""
    from policies.primitives import kernels
    from policies.recursive import RecursiveLevelPolicy

    t0 = time.perf_counter()
    if library is None:
        probe = RecursiveLevelPolicy(level=1)
        probe.reset(0)
        library = probe.reasoner.library
    rng = np.random.default_rng(0)
    x = window(library, 40, rng, 0)
    mask = np.zeros(x.shape, dtype=bool)
    mask[:20, [0, 1, 2, 23, 24, 25]] = True
    mask[20:, 23:26] = True
    kernels.recognise(library, x, mask=mask)
    kernels.forward_loglik(library, x, mask=mask)
    kernels.viterbi_all(library, x, mask=mask)
    kernels.viterbi(library, 0, x, mask=mask)
    return time.perf_counter() - t0


def level_policies(level: int, library=None, **kwargs):
    """A factory of one ``RecursiveLevelPolicy(level, library, **kwargs)`` per agent, for
    :func:`run_decisions`."""
    from policies.recursive import RecursiveLevelPolicy

    def make(agents):
        return {a: RecursiveLevelPolicy(level=level, library=library, **kwargs) for a in agents}
    return make


def bench_decision(quick: bool) -> dict[str, Any]:
    from policies.recursive import RecursiveLevelPolicy

    scoring = HmmlearnScoring()
    warm_s = warm_kernels()
    probe = RecursiveLevelPolicy(level=2)
    probe.reset(0)
    scoring.models(probe.reasoner.library)  # the floored library; built outside any timing
    seeds = [0] if quick else [0, 1, 2]
    log = run_decisions(level_policies(2), "six_agents", seeds, 700 if quick else 2000,
                        scoring=scoring, compare=1 if quick else 8)
    resp = log["responded"]
    out: dict[str, Any] = {"episodes": len(seeds), "decisions": len(log["all"]),
                           "warm_up_s": warm_s,
                           "responding_decisions": len(resp), "load_average": load_average()}
    if resp:
        out.update(median_ms=median_ms(resp), p95_ms=p95_ms(resp), max_ms=1e3 * max(resp),
                   all_decisions_median_ms=median_ms(log["all"]))
        by_count: dict[int, list[float]] = {}
        for elapsed, n in zip(resp, log.get("recognitions", []), strict=True):
            by_count.setdefault(n, []).append(elapsed)
        out["by_recognitions"] = {str(n): {"decisions": len(ts), "median_ms": median_ms(ts)}
                                  for n, ts in sorted(by_count.items())}
    if log["hmmlearn"]:
        ratios = [s / f for s, f in zip(log["hmmlearn"], log["paired_fast"], strict=True)]
        out.update(hmmlearn_median_ms=median_ms(log["hmmlearn"]),
                   paired_fast_median_ms=median_ms(log["paired_fast"]),
                   hmmlearn_over_fast=statistics.median(ratios),
                   compared=len(ratios), same_decision=all(log["agree"]))
    return out
