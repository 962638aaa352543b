"""Benchmark metrics: per-episode numbers from an ``EpisodeRecord`` and their summaries.

``episode_metrics`` turns one recorded episode into a flat dict; ``aggregate`` summarises many
episodes as means with 95 % intervals (Wilson score for the metrics that are 0 or 1 per
episode, :data:`BINARY_METRICS`; the seeded percentile bootstrap for the others, whose
per-episode values are fractions, counts or lengths; :mod:`benchmarks.intervals`);
:mod:`benchmarks.tables` prints the summaries. Everything ``aggregate`` returns is
JSON-serialisable (missing values are ``None``, never NaN).
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Sequence
from typing import Any

import numpy as np

from .intervals import binary_summary, bootstrap_summary

# Scalar per-episode metrics that ``aggregate`` summarises as mean and 95 % interval.
SCALAR_METRICS: tuple[str, ...] = (
    "collision",
    "collisions_per_agent",
    "success",
    "timeout",
    "time_to_goal",
    "path_length_ratio",
    "min_distance",
    "personal_space_intrusion",
    "level_estimation_unscored",
    "error",
    "obstacle_collision",
    "throughput",
)

# The scalar metrics that are, by definition, 0 or 1 in each episode (did it collide, did it
# fail): Wilson intervals. Success and timeout are fractions of walkers, so not among them.
BINARY_METRICS: tuple[str, ...] = ("collision", "error", "obstacle_collision")

OBSTACLE_METRICS: tuple[str, ...] = ("obstacle_collision", "throughput")
"""The metrics that only worlds with obstacles (or door lines) give a value."""


def interval_kind(metric: str) -> str:
    """``"wilson"`` or ``"bootstrap"``: the interval :func:`aggregate` gives ``metric``."""
    return "wilson" if metric in BINARY_METRICS else "bootstrap"

METRIC_DEFINITIONS: dict[str, str] = {
    "collision": "Fraction of episodes with at least one collision between walkers (0-1).",
    "collisions_per_agent": "Number of collision events in an episode divided by the number of "
                            "walkers (collisions per walker).",
    "success": "Fraction of walkers that reached their goal within the episode without being "
               "in any collision (0-1).",
    "timeout": "Fraction of walkers still walking when the episode hit its time limit (0-1).",
    "time_to_goal": "Mean time from the start to reaching the goal over walkers that reached it "
                    "(s).",
    "path_length_ratio": "Mean over walkers that reached their goal of the path length walked "
                         "divided by the straight-line distance from the start to the edge of "
                         "the goal region (1 = straight; dimensionless).",
    "min_distance": "Smallest centre-to-centre distance between any two walking walkers at any "
                    "time in the episode (m).",
    "personal_space_intrusion": "Fraction of time steps at which some pair of walking walkers "
                                "is closer than 0.2 m disc edge to disc edge, as CrowdNav counts "
                                "discomfort (0-1).",
    "level_estimation_unscored": "Number of level estimates per episode that could not be "
                                 "scored because the target never published its level "
                                 "(estimates).",
    "error": "Fraction of episodes ended early by an exception in a policy (0-1).",
    "obstacle_collision": "Fraction of episodes in which some walker came into contact with a "
                          "static obstacle (0-1; walls of the world's square do not count; "
                          "only for worlds with obstacles).",
    "throughput": "Walkers through the scenario's door or exit lines per second: (k - 1) / "
                  "(t_k - t_1) over the first crossings t_1 <= ... <= t_k of the k walkers "
                  "that crossed (k >= 2; only for scenarios with door lines) (walkers/s).",
    "level_estimation_accuracy": "Fraction of level estimates equal to the level the target "
                                 "acted at over the window the estimate looked at (the level in "
                                 "effect for most of its steps), pooled over all estimates "
                                 "(0-1).",
    "level_confusion": "Counts of level estimates by true level (rows) and estimated level "
                       "(columns) (estimates).",
    "decision_latency_ms": "Wall-clock time of a policy's act call at which it made a decision, "
                           "median and 95th percentile over all decisions (ms).",
}

_CHUNK_ELEMENTS = 2_000_000  # bounds the (time x pairs) distance block held in memory at once


def episode_metrics(record, collision_distance: float = 0.5,
                    intrusion_gap: float = 0.2) -> dict[str, Any]:
    """Metrics of one episode; see ``METRIC_DEFINITIONS`` for what each scalar means.

    ``collision_distance`` is the centre distance at which two discs touch (twice the walker
    radius); ``intrusion_gap`` the disc-edge gap below which personal space counts as intruded.
    Scalars that have no value (no walker reached its goal, fewer than two walkers) are NaN.
    """
    agents = list(record.agents)
    n = len(agents)
    index = {a: i for i, a in enumerate(agents)}
    positions = np.asarray(record.positions, dtype=float)
    active = np.asarray(record.active, dtype=bool)
    steps = positions.shape[0] - 1
    dt = float(record.dt)

    goal_row = np.array([_goal_row(record.goal_steps.get(a), steps) for a in agents], dtype=int)
    reached = goal_row >= 0

    involved = np.zeros(n, dtype=int)
    pair_a = np.array([index[a] for _, a, _ in record.collisions], dtype=int)
    pair_b = np.array([index[b] for _, _, b in record.collisions], dtype=int)
    np.add.at(involved, pair_a, 1)
    np.add.at(involved, pair_b, 1)
    succeeded = reached & (involved == 0)

    # An episode stopped by the runner's max_steps is as much a time limit as env truncation;
    # one stopped by an exception is not.
    time_limited = record.error is None and (bool(record.truncated) or bool(active[-1].any()))
    if not time_limited:
        still_walking = np.zeros(n, dtype=bool)
    elif record.truncated and len(active) >= 2:
        # Truncation removes every walker, so the last row has none active: the walkers
        # the limit stopped are those active before the last step that had not arrived.
        still_walking = active[-2] & ~reached
    else:
        still_walking = active[-1]

    out: dict[str, Any] = {
        "collision": 1.0 if record.collisions else 0.0,
        "collisions_per_agent": len(record.collisions) / n if n else math.nan,
        "success": float(succeeded.mean()) if n else math.nan,
        "timeout": float(still_walking.mean()) if n else math.nan,
        "time_to_goal": float(goal_row[reached].mean() * dt) if reached.any() else math.nan,
        "path_length_ratio": _path_length_ratio(record, positions, goal_row, reached),
        "error": 0.0 if record.error is None else 1.0,
    }
    has_obstacles = bool(getattr(record, "obstacles", None))
    out["obstacle_collision"] = (1.0 if record.obstacle_contacts else 0.0) if has_obstacles \
        else math.nan
    out["throughput"] = door_throughput(positions, active, getattr(record, "doors", ()), dt)
    out["min_distance"], out["personal_space_intrusion"] = _proximity(
        positions, active, collision_distance + intrusion_gap)

    pairs, unscored = _level_pairs(record)
    out["level_estimation"] = pairs
    out["level_estimation_unscored"] = float(unscored)

    names = [record.policy_names.get(a, "unknown") for a in agents]
    latency: dict[str, list[float]] = {}
    for a, name in zip(agents, names, strict=True):
        latency.setdefault(name, []).extend(float(x) for x in record.latencies_ms.get(a, ()))
    out["latency_ms"] = latency

    per_policy: dict[str, dict[str, Any]] = {}
    for name in dict.fromkeys(names):
        members = np.array([nm == name for nm in names])
        # A collision counts once for a policy if any of its walkers took part, so a crowd of
        # one policy reports the same collisions_per_agent as the whole episode.
        hits = members[pair_a] | members[pair_b]
        per_policy[name] = {
            "success": float(succeeded[members].mean()),
            "collisions_per_agent": float(hits.sum() / members.sum()),
            "n_agents": int(members.sum()),
        }
    out["per_policy"] = per_policy
    return out


def door_throughput(positions: np.ndarray, active: np.ndarray, doors, dt: float) -> float:
    """Walkers per second through the ``doors`` (see ``METRIC_DEFINITIONS["throughput"]``)
    from the (T+1, N, 2) ``positions`` (m) of walkers ``active`` (T+1, N); NaN when fewer than
    two crossed or there is no door."""
    if not doors or positions.shape[0] < 2:
        return math.nan
    a, b = positions[:-1], positions[1:]  # (T, N, 2): each walker's move on each step
    moved = active[:-1] & active[1:]
    crossed = np.zeros(moved.shape, dtype=bool)
    for door in doors:
        p, q = np.asarray(door, dtype=float)
        d = q - p

        m = b - a
        # The move and the door cross when each one's ends lie on opposite sides of the other.
        # (a walker exactly on the line counts on its left side, so it crosses once)
        s1 = d[0] * (a[..., 1] - p[1]) - d[1] * (a[..., 0] - p[0]) >= 0
        s2 = d[0] * (b[..., 1] - p[1]) - d[1] * (b[..., 0] - p[0]) >= 0
        s3 = np.sign(m[..., 0] * (p[1] - a[..., 1]) - m[..., 1] * (p[0] - a[..., 0]))
        s4 = np.sign(m[..., 0] * (q[1] - a[..., 1]) - m[..., 1] * (q[0] - a[..., 0]))
        crossed |= (s1 != s2) & (s3 * s4 <= 0)
    crossed &= moved
    first = np.where(crossed.any(axis=0), crossed.argmax(axis=0), -1)
    times = np.sort((first[first >= 0] + 1) * dt)
    if times.size < 2 or times[-1] <= times[0]:
        return math.nan
    return float((times.size - 1) / (times[-1] - times[0]))


def _goal_row(goal_step, steps: int) -> int:
    if goal_step is None:
        return -1
    goal_step = int(goal_step)
    return goal_step if 0 <= goal_step <= steps else -1


def _path_length_ratio(record, positions, goal_row, reached) -> float:
    if not reached.any():
        return math.nan
    steps = positions.shape[0] - 1
    segments = np.linalg.norm(np.diff(positions, axis=0), axis=-1)  # (T, N)
    end_row = np.where(reached, goal_row, steps)
    walked = np.where(np.arange(steps)[:, None] < end_row[None, :], segments, 0.0).sum(axis=0)
    # Reaching the goal means entering its region, so the shortest walk stops at its edge.
    straight = (np.linalg.norm(np.asarray(record.goals, float) - np.asarray(record.starts, float),
                               axis=-1) - float(record.goal_radius))
    valid = reached & (straight > 1e-9)
    if not valid.any():
        return math.nan
    return float((walked[valid] / straight[valid]).mean())


def _proximity(positions, active, intrusion_distance: float) -> tuple[float, float]:
    """Minimum active-pair distance over all rows, fraction of steps with an intrusion."""
    rows, n = active.shape
    if n < 2:
        return math.nan, math.nan
    i, j = np.triu_indices(n, 1)
    chunk = max(1, _CHUNK_ELEMENTS // len(i))
    best = math.inf
    intruded = np.zeros(rows, dtype=bool)
    for start in range(0, rows, chunk):
        p = positions[start:start + chunk]
        both = active[start:start + chunk, i] & active[start:start + chunk, j]
        d = np.linalg.norm(p[:, i] - p[:, j], axis=-1)
        if both.any():
            best = min(best, float(d[both].min()))
        intruded[start:start + chunk] = (both & (d < intrusion_distance)).any(axis=1)
    steps = rows - 1
    # Row 0 is the state after reset, not the result of a step.
    fraction = float(intruded[1:].mean()) if steps > 0 else math.nan
    return (best if math.isfinite(best) else math.nan), fraction


def _level_over(timeline, start: int, end: int) -> int | None:
    """The level a walker acted at over the steps ``start`` ... ``end - 1``: the one in effect
    for most of them (a level chosen at step k holds from k to the next decision; a tie goes to
    the later level), or None if it had published no level by ``end - 1``."""
    steps, levels = timeline
    k = max(bisect_right(steps, start) - 1, 0)
    held: dict[int, int] = {}
    latest: dict[int, int] = {}
    while k < len(steps) and steps[k] < end:
        lo = max(steps[k], start)
        hi = min(steps[k + 1], end) if k + 1 < len(steps) else end
        if hi > lo:
            held[levels[k]] = held.get(levels[k], 0) + hi - lo
            latest[levels[k]] = lo
        k += 1
    if not held:
        return None
    return max(held, key=lambda level: (held[level], latest[level]))


def _level_pairs(record) -> tuple[list[tuple[int, int]], int]:
    """(estimated, true) level pairs of every distinct estimate, and how many went unscored.

    The true level is the one the target acted at over the window the estimate looked at
    (``estimate_window``, steps ``[start, end)``; a decision taken at the window's last step
    moved nothing the estimate saw), or, for an estimate without a window, the one it had
    published by the estimate's step."""
    published: dict[str, tuple[list[int], list[int]]] = {}
    for agent, decisions in record.decisions.items():
        timeline = sorted((int(d["step"]), int(d["level"])) for d in decisions
                          if d.get("level") is not None)
        if timeline:
            published[agent] = ([s for s, _ in timeline], [lv for _, lv in timeline])

    pairs: list[tuple[int, int]] = []
    unscored = 0
    for agent in record.agents:
        seen = set()
        for d in record.decisions.get(agent, ()):
            estimate, target = d.get("estimated_level"), d.get("target")
            if estimate is None or target is None:
                continue
            window = d.get("estimate_window")
            start, end = (int(window[0]), int(window[1])) if window is not None \
                else (int(d["step"]), int(d["step"]) + 1)
            # A decision that changes only e.g. the chosen maneuver republishes the estimate it
            # already made; score each estimate once.
            key = (target, start, end, int(estimate))
            if key in seen:
                continue
            seen.add(key)
            timeline = published.get(target)
            true = _level_over(timeline, start, end) if timeline else None
            if true is None:
                unscored += 1
                continue
            pairs.append((int(estimate), true))
    return pairs, unscored


def aggregate(per_episode: Sequence[dict[str, Any]], seed: int = 0,
              n_boot: int = 1000) -> dict[str, Any]:
    """Summarise ``episode_metrics`` dicts over episodes.

    Every scalar metric becomes ``{"mean", "ci95": [lo, hi], "n", "interval"}``, ignoring
    episodes without a value (``None`` if none has one): ``interval`` is ``"wilson"`` for
    :data:`BINARY_METRICS`, ``"bootstrap"`` (percentile, over episodes) for the others. Level
    estimates are pooled over episodes (the bootstrap resamples whole episodes); latencies are
    pooled over all decisions of a policy.
    """
    out: dict[str, Any] = {"n_episodes": len(per_episode)}
    for name in SCALAR_METRICS:
        values = [ep.get(name) for ep in per_episode]
        out[name] = binary_summary(values) if name in BINARY_METRICS \
            else bootstrap_summary(values, seed, n_boot)

    correct, total, pooled = [], [], []
    for ep in per_episode:
        pairs = [(int(e), int(t)) for e, t in ep.get("level_estimation") or ()]
        if pairs:
            correct.append(sum(e == t for e, t in pairs))
            total.append(len(pairs))
            pooled.extend(pairs)
    out["level_estimation_accuracy"] = _ratio_summary(correct, total, seed, n_boot)
    out["level_confusion"] = _confusion(pooled) if pooled else None

    latencies: dict[str, list[float]] = {}
    for ep in per_episode:
        for name, values in (ep.get("latency_ms") or {}).items():
            latencies.setdefault(name, []).extend(v for v in values if v is not None)
    out["decision_latency_ms"] = {}
    for name, values in latencies.items():
        v = np.asarray(values, dtype=float)
        out["decision_latency_ms"][name] = {
            "median": float(np.median(v)) if v.size else None,
            "p95": float(np.percentile(v, 95)) if v.size else None,
            "n": int(v.size),
        }

    per_policy: dict[str, dict[str, Any]] = {}
    names = dict.fromkeys(name for ep in per_episode for name in ep.get("per_policy") or {})
    for name in names:
        present = [ep["per_policy"][name] for ep in per_episode
                   if name in (ep.get("per_policy") or {})]
        per_policy[name] = {
            "success": bootstrap_summary([p.get("success") for p in present], seed, n_boot),
            "collisions_per_agent": bootstrap_summary(
                [p.get("collisions_per_agent") for p in present], seed, n_boot),
            "n_agents": int(sum(p.get("n_agents", 0) for p in present)),
            "n_episodes": len(present),
        }
    out["per_policy"] = per_policy
    return out


def _ratio_summary(numerators, denominators, seed: int, n_boot: int) -> dict[str, Any] | None:
    num = np.asarray(numerators, dtype=float)
    den = np.asarray(denominators, dtype=float)
    if den.sum() <= 0:
        return None
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, den.size, size=(n_boot, den.size))
    ratios = num[idx].sum(axis=1) / den[idx].sum(axis=1)
    lo, hi = np.percentile(ratios, [2.5, 97.5])
    return {"mean": float(num.sum() / den.sum()), "ci95": [float(lo), float(hi)],
            "n": int(den.sum()), "n_episodes": int(den.size), "interval": "bootstrap"}


def _confusion(pairs: list[tuple[int, int]]) -> dict[str, Any]:
    labels = sorted({lv for pair in pairs for lv in pair})
    position = {lv: k for k, lv in enumerate(labels)}
    matrix = np.zeros((len(labels), len(labels)), dtype=int)
    estimated = np.array([position[e] for e, _ in pairs])
    true = np.array([position[t] for _, t in pairs])
    np.add.at(matrix, (true, estimated), 1)
    return {"labels": labels, "rows": "true level", "columns": "estimated level",
            "matrix": matrix.tolist()}
