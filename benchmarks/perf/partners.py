"""The ``partners`` section: decision time of ``attention="all"`` walkers against the number of
partners a decision weighs (docs/method.md, section 6; ``policies/partners.py``).

A ``circle`` of k + 1 walkers, all heading for the centre, puts up to k partners in front of
every walker at once; with a radius of :data:`RADIUS` every walker sees all the others from the
start (the sensing radius is 2.5 m), so circles of 2, 3, 5 and 9 walkers give decisions with
1, 2, 4 and 8 partners. Every walker runs ``level:2`` with ``attention="all"`` (each partner
is predicted at level 1 from its own point of view, the costliest case the six-walker target
speaks of); the decisions that ran the planner are timed inside ``decide`` and grouped by the
number of partners their explanation lists.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

from ..provenance import load_average
from .decision import warm_kernels
from .timing import median_ms, p95_ms

PARTNER_COUNTS = (1, 2, 4, 8)
RADIUS = 1.2
"""m, the circle's radius: its diameter is inside the sensing radius."""


class PartnerProbe:
    """Wraps ``policy.decide``; keeps ``(partners, seconds)`` of every call that ran the
    planner (the reasoner recognised something)."""

    def __init__(self, policy, log: list[tuple[int, float]]):
        self.policy = policy
        self.log = log
        self._decide = policy.decide
        policy.decide = self

    def __call__(self, info, step):
        policy = self.policy
        n0 = policy.reasoner.recognitions
        t0 = time.perf_counter()
        self._decide(info, step)
        elapsed = time.perf_counter() - t0
        explanation = policy.explanation or {}
        if policy.reasoner.recognitions > n0 and explanation.get("n_partners"):
            self.log.append((int(explanation["n_partners"]), elapsed))


def partner_decisions(n_walkers: int, seeds: Sequence[int], max_steps: int,
                      level: int = 2) -> list[tuple[int, float]]:
    """``(partners, seconds)`` of the planner decisions of every walker of a ``circle`` of
    ``n_walkers``, all ``level`` with ``attention="all"``, over episodes ``seeds``."""
    import recursive_crowd_env
    from policies.recursive import RecursiveLevelPolicy
    from policies.rollout import run_episode

    log: list[tuple[int, float]] = []
    for seed in seeds:
        env = recursive_crowd_env.parallel_env(scenario="circle",
                                               scenario_kwargs={"n_agents": n_walkers,
                                                                "radius": RADIUS},
                                               max_cycles=max_steps)
        policies = {a: RecursiveLevelPolicy(level=level, attention="all")
                    for a in env.possible_agents}
        probes = [PartnerProbe(p, log) for p in policies.values()]
        run_episode(env, policies, seed=seed, max_steps=max_steps, record_decisions=False)
        del probes
        env.close()
    return log


def bench_partners(quick: bool) -> dict[str, Any]:
    counts = PARTNER_COUNTS[:3] if quick else PARTNER_COUNTS
    seeds = [0] if quick else [0, 1, 2]
    steps = 500 if quick else 1500
    warm_kernels()
    by_circle, pooled = [], {}
    for k in counts:
        log = partner_decisions(k + 1, seeds, steps)
        for n, elapsed in log:
            pooled.setdefault(n, []).append(elapsed)
        times = [e for n, e in log if n == k]
        by_circle.append({"walkers": k + 1, "planner_decisions": len(log),
                          f"decisions_with_{k}_partners": len(times),
                          "median_ms": median_ms(times) if times else None,
                          "p95_ms": p95_ms(times) if times else None})
    by_partners = [{"partners": n, "decisions": len(ts), "median_ms": median_ms(ts),
                    "p95_ms": p95_ms(ts)} for n, ts in sorted(pooled.items())]
    return {"policy": "level:2?attention=all", "scenario": "circle", "radius_m": RADIUS,
            "seeds": seeds, "steps_per_episode": steps, "by_circle": by_circle,
            "by_partners": by_partners, "load_average": load_average()}
