"""Who yielded in an episode, by geometry alone, so that it applies to every policy alike.

A walker *yielded* if, between the start and its closest approach to any other walker (or its
first collision, if earlier), it moved more than :data:`YIELD_LATERAL_M` sideways off the
straight line from its start to its goal (``swerve_left`` / ``swerve_right``, sides as seen by
the walker) or its speed fell below ``1 - YIELD_SPEED_DROP`` of its preferred speed (``slow``);
otherwise it kept ``straight``.

The paper's role sequence (section 5.3, "A yields, B sees it and keeps straight") is counted per
episode: some walker yielded, and the walker whose closest approach it was kept straight after
deciding, before that approach, about it at an even level >= 2 on an estimate of level >= 1
(``saw_partner_respond``; only a walker that publishes level estimates can show it).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

YIELD_LATERAL_M = 0.2
YIELD_SPEED_DROP = 0.3

YIELD_DEFINITION = (
    "A walker yielded if, before its closest approach to any other walker (or its first "
    f"collision, if earlier), it moved more than {YIELD_LATERAL_M} m sideways off the straight "
    "line from its start to its goal (swerve_left / swerve_right, as seen by the walker) or its "
    f"speed fell below {1 - YIELD_SPEED_DROP:.0%} of its preferred speed (slow); otherwise it "
    "kept straight.")
SEQUENCE_DEFINITION = (
    "One walker yielded, and the walker it came closest to kept straight "
    "having decided about it, before that approach, at an even level >= 2 on an estimate of "
    "level >= 1 (it saw its partner respond and went on).")


def yield_analysis(record, lateral: float = YIELD_LATERAL_M,
                   speed_drop: float = YIELD_SPEED_DROP) -> dict[str, dict[str, Any]]:
    """Per agent: did it yield before its closest approach, and how (see module docstring)."""
    positions = np.asarray(record.positions, dtype=float)
    velocities = np.asarray(record.velocities, dtype=float)
    active = np.asarray(record.active, dtype=bool)
    agents = list(record.agents)
    rows, n = active.shape
    index = {a: i for i, a in enumerate(agents)}
    # Row ``step`` is the state just before the step in which the contact began; anything
    # after it (a push, a stop) is the collision's doing, not the walker's.
    first_contact = np.full(n, rows, dtype=int)
    for step, a, b in record.collisions:
        for k in (index[a], index[b]):
            first_contact[k] = min(first_contact[k], int(step))
    starts = np.asarray(record.starts, dtype=float)
    goals = np.asarray(record.goals, dtype=float)
    speeds = np.asarray(record.preferred_speeds, dtype=float)
    out: dict[str, dict[str, Any]] = {}
    for i, agent in enumerate(agents):
        best, best_row, partner = math.inf, None, None
        for j in range(n):
            both = active[:, i] & active[:, j]
            if j == i or not both.any():
                continue
            d = np.where(both, np.linalg.norm(positions[:, i] - positions[:, j], axis=-1),
                         np.inf)
            r = int(np.argmin(d))
            if d[r] < best:
                best, best_row, partner = float(d[r]), r, agents[j]
        end = rows - 1 if best_row is None else best_row
        end = min(end, int(first_contact[i]))
        estimated = [int(d["step"]) for d in record.decisions.get(agent, ())
                     if d.get("target") == partner and d.get("estimated_level") is not None]
        saw = any(d.get("target") == partner and (d.get("estimated_level") or 0) >= 1
                  and (d.get("level") or 0) >= 2 and d["level"] % 2 == 0
                  and int(d["step"]) <= end
                  for d in record.decisions.get(agent, ()))
        window = active[:, i] & (np.arange(rows) <= end)
        window[0] = True
        line = goals[i] - starts[i]
        length = float(np.linalg.norm(line))
        rel = positions[window, i] - starts[i]
        if length > 1e-9:
            u = line / length
            offset = u[0] * rel[:, 1] - u[1] * rel[:, 0]  # > 0: left of the start-goal line
        else:
            offset = np.zeros(len(rel))
        k = int(np.argmax(np.abs(offset)))
        deviation = float(abs(offset[k]))
        speed = np.linalg.norm(velocities[window, i], axis=-1)
        ratio = float(speed.min() / speeds[i]) if speeds[i] > 0 else math.nan
        if deviation > lateral:
            maneuver = "swerve_left" if offset[k] > 0 else "swerve_right"
        elif ratio < 1.0 - speed_drop:
            maneuver = "slow"
        else:
            maneuver = "straight"
        out[agent] = {
            "yielded": maneuver != "straight",
            "maneuver": maneuver,
            "max_lateral_deviation": round(deviation, 4),
            "min_speed_ratio": round(ratio, 4),
            "closest_approach": None if best_row is None else {
                "distance": round(best, 4), "time": round(best_row * float(record.dt), 3),
                "partner": partner},
            "collided": bool(first_contact[i] < rows),
            "reached_goal": record.goal_steps.get(agent) is not None,
            "saw_partner_respond": bool(saw),
            # s from the first published estimate of the partner to the closest approach
            # (negative: after it); None when the walker published none
            "estimate_lead_s": None if best_row is None or not estimated else
            round((best_row - 1 - min(estimated)) * float(record.dt), 3),
        }
    return out


def yield_pattern(ep: dict[str, Any]) -> str:
    """Who yielded in an episode: ``walker_0+walker_1``, ``walker_1``, or ``none``."""
    yielders = [a for a, row in ep["agents"].items() if row.get("yielded")]
    return "+".join(yielders) if yielders else "none"


def paper_sequence(ep: dict[str, Any]) -> bool:
    """Whether some walker yielded and the walker it came closest to, seeing it respond, kept
    straight (see :data:`SEQUENCE_DEFINITION`)."""
    rows = ep["agents"]
    for agent, row in rows.items():
        partner = (row.get("closest_approach") or {}).get("partner")
        other = rows.get(partner)
        if row.get("yielded") and other is not None and not other.get("yielded") \
                and other.get("saw_partner_respond") \
                and (other.get("closest_approach") or {}).get("partner") == agent:
            return True
    return False


def estimate_leads(episodes) -> dict[str, Any]:
    """The distribution, over the encounters of walkers that estimate levels (those that
    published any estimate in any episode), of the lead time of the first estimate of the
    partner of their closest approach before that approach: values (s), the share of
    encounters with an estimate before the approach, and quantiles."""
    estimating = {a for ep in episodes for a, row in (ep.get("agents") or {}).items()
                  if row.get("estimate_lead_s") is not None}
    leads, missing = [], 0
    for ep in episodes:
        for agent, row in (ep.get("agents") or {}).items():
            if agent not in estimating or row.get("closest_approach") is None:
                continue
            if row.get("estimate_lead_s") is None:
                missing += 1
            else:
                leads.append(float(row["estimate_lead_s"]))
    n = len(leads) + missing
    out: dict[str, Any] = {"encounters": n, "without_estimate": missing,
                           "before_approach": None if not n else
                           round(sum(v > 0 for v in leads) / n, 4)}
    if leads:
        q = np.quantile(leads, [0.05, 0.25, 0.5, 0.75, 0.95])
        out["quantiles_s"] = dict(zip(("p05", "p25", "p50", "p75", "p95"),
                                      [round(float(x), 3) for x in q], strict=True))
    return out
